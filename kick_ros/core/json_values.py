"""Numbers as the run files store them (JSON and YAML have no nan or inf), and reading a
JSON file with a one-line error."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["finite_or_none", "read_json"]


def finite_or_none(v: Any) -> float | None:
    """A float for JSON/YAML, None for nan/inf/None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def read_json(path: Path, error: type[Exception], what: str) -> Any:
    """The JSON document at ``path``; ``error`` (one line naming the file and ``what`` it
    is) when it cannot be read or is not JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    except ValueError as exc:
        raise error(f"{path}: {what} is not valid JSON ({exc})") from None
