"""Numbers as the run files store them (JSON and YAML have no nan or inf)."""
from __future__ import annotations

import math
from typing import Any

__all__ = ["finite_or_none"]


def finite_or_none(v: Any) -> float | None:
    """A float for JSON/YAML, None for nan/inf/None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None
