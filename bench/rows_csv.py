"""CSV files of result rows (one dict per run) for the optimiser benches."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence


def write_rows(path: Path, rows: Sequence[dict]) -> None:
    """Write ``rows`` (same keys, in order) to ``path`` with a header; say so."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {path}")
