"""Reading optimiser convergence histories (``history.csv`` of ``kick optimize`` / ``kick run``).

The CSV has a header row; the columns ``generation``, ``best_velocity`` and
``feasible_fraction`` are required, ``beta`` and any others are kept when present
(:data:`kick_ros.core.de_history.HISTORY_COLUMNS` is the optimiser's layout). ``nan`` marks a
generation with no feasible individual.
"""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

from .data import History
from .errors import HistoryError

__all__ = ["REQUIRED_COLUMNS", "load_history", "history_label"]

REQUIRED_COLUMNS = ("generation", "best_velocity", "feasible_fraction")


def history_label(path: Path) -> str:
    """Legend text of a history: its folder's name (one folder per seed), else the file stem."""
    return path.parent.name if path.name == "history.csv" and path.parent.name else path.stem


def load_history(path: str | os.PathLike[str], *, label: str | None = None) -> History:
    """Read one history CSV.

    Raises:
        HistoryError: unreadable file, missing column, non-numeric value or no rows.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in REQUIRED_COLUMNS if c not in header]
            if missing:
                raise HistoryError(f"{path}: history CSV lacks column(s) {', '.join(missing)} "
                                   f"(header: {', '.join(header) or 'empty'})")
            columns: dict[str, list[float]] = {h: [] for h in header}
            for row_no, row in enumerate(reader, start=2):
                for key, text in row.items():
                    if key is None:
                        raise HistoryError(f"{path}: line {row_no} has more fields than the header")
                    key = key.strip()
                    if text is None:
                        raise HistoryError(f"{path}: line {row_no} lacks column {key}")
                    try:
                        value = float(text) if text.strip() != "" else math.nan
                    except ValueError:
                        if key in REQUIRED_COLUMNS or key == "beta":
                            raise HistoryError(f"{path}: line {row_no}, column {key}: not a "
                                               f"number: {text!r}") from None
                        value = math.nan
                    columns[key].append(value)
    except OSError as exc:
        raise HistoryError(f"{path}: cannot read history ({exc.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise HistoryError(f"{path}: not a CSV file ({exc})") from None
    arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    if arrays["generation"].size == 0:
        raise HistoryError(f"{path}: history CSV has no rows")
    n = arrays["generation"].size
    return History(label=label or history_label(path), path=path,
                   generation=arrays["generation"], best_velocity=arrays["best_velocity"],
                   feasible_fraction=arrays["feasible_fraction"],
                   beta=arrays.get("beta", np.full(n, math.nan)), columns=arrays)
