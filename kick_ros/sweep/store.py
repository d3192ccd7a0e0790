"""A sweep folder on disk: one finished run folder per cell, and the table rebuilt from them.

Layout of DIR::

    sweep.yaml            the SPEC as read (written at the start)
    runs/<cell name>/     plan.yaml, history.csv, result.json (``kick optimize``'s files)
                          and cell.json (the cell's grid values, key, worker, wall time)
    results.csv           one row per finished cell of the SPEC, in grid order

A cell folder appears under its final name only complete: its files are written into a
hidden temporary folder that is then renamed (atomic on one file system). So a kill at any
moment leaves either nothing or a whole folder, and ``results.csv`` (also written to a
temporary file and renamed) is rebuilt from the finished folders: a partial or duplicate row
cannot exist.
"""
from __future__ import annotations

import csv
import io
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from ..core.errors import OptimizeOutputError
from ..core.run_folder import RESULT_FILE
from .spec import Cell, SweepSpec

__all__ = ["CELL_FILE", "RESULTS_FILE", "SPEC_FILE", "RUNS_DIR", "TABLE_COLUMNS", "SweepStore"]

CELL_FILE = "cell.json"
RESULTS_FILE = "results.csv"
SPEC_FILE = "sweep.yaml"
RUNS_DIR = "runs"
_TMP_PREFIX = ".tmp-"
#: Columns after the grid keys (units: m/s, N^2 m^2 s, s, s).
TABLE_COLUMNS = ("velocity", "velocity_tight", "J", "takeoff_time", "contact_start",
                 "contact_throughout", "recheck_passed", "generations", "simulations", "wall_s",
                 "worker", "cell_key", "run_dir")


class SweepStore:
    """Reads and writes one sweep folder (atomic writes only)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs = self.root / RUNS_DIR

    def prepare(self, spec: SweepSpec) -> None:
        """Create DIR, record the SPEC, clear temporary folders a killed sweep left."""
        try:
            self.runs.mkdir(parents=True, exist_ok=True)
            for tmp in self.runs.glob(_TMP_PREFIX + "*"):
                shutil.rmtree(tmp, ignore_errors=True)
            self._write_text(self.root / SPEC_FILE, yaml.safe_dump(spec.document, sort_keys=False))
        except OSError as exc:
            raise OptimizeOutputError(f"--out {self.root}: cannot write there "
                                      f"({exc.strerror or exc})") from None

    def folder(self, cell: Cell) -> Path:
        return self.runs / cell.name

    def finished(self, cell: Cell) -> dict[str, Any] | None:
        """The cell's record if its folder is complete and belongs to this cell, else None."""
        d = self.folder(cell)
        try:
            rec = json.loads((d / CELL_FILE).read_text())
            result = json.loads((d / RESULT_FILE).read_text())
        except (OSError, ValueError):
            return None
        if rec.get("key") != cell.key or result.get("interrupted"):
            return None
        return {"cell": rec, "result": result}

    def write_cell(self, cell: Cell, files: Mapping[str, bytes], record: Mapping[str, Any]) -> Path:
        """Write a finished cell's files as one folder (temp folder, then rename)."""
        final = self.folder(cell)
        tmp = self.runs / f"{_TMP_PREFIX}{cell.name}-{uuid.uuid4().hex[:8]}"
        try:
            tmp.mkdir(parents=True)
            for name, data in files.items():
                (tmp / name).write_bytes(data)
            # cell.json last: a folder with it is complete even before the rename
            (tmp / CELL_FILE).write_text(json.dumps(dict(record), indent=2) + "\n")
            if final.exists():  # a stale or foreign folder under this name: replace it
                old = self.runs / f"{_TMP_PREFIX}old-{cell.name}-{uuid.uuid4().hex[:8]}"
                final.replace(old)
                tmp.replace(final)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.replace(final)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise OptimizeOutputError(f"--out {self.root}: cannot write cell {cell.name} "
                                      f"({exc.strerror or exc})") from None
        return final

    def rows(self, spec: SweepSpec) -> list[dict[str, Any]]:
        """One row per finished cell of ``spec``, in grid order."""
        out = []
        for cell in spec.cells:
            got = self.finished(cell)
            if got is not None:
                out.append(table_row(spec, cell, got["cell"], got["result"],
                                     self.folder(cell).relative_to(self.root)))
        return out

    def write_table(self, spec: SweepSpec) -> tuple[Path, int]:
        """Rebuild DIR/results.csv from the finished folders; returns (path, rows)."""
        rows = self.rows(spec)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(spec.grid_keys) + list(TABLE_COLUMNS),
                           lineterminator="\n")
        w.writeheader()
        for row in rows:
            w.writerow({k: _csv_value(v) for k, v in row.items()})
        path = self.root / RESULTS_FILE
        try:
            self._write_text(path, buf.getvalue())
        except OSError as exc:
            raise OptimizeOutputError(f"{path}: cannot write the table ({exc.strerror or exc})") from None
        return path, len(rows)

    @staticmethod
    def _write_text(path: Path, text: str) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)


def table_row(spec: SweepSpec, cell: Cell, record: Mapping[str, Any], result: Mapping[str, Any],
              run_dir: Path) -> dict[str, Any]:
    """The results.csv row of one finished cell."""
    row: dict[str, Any] = {k: cell.values[k] for k in spec.grid_keys}
    motion = result.get("motion") or {}
    row.update(velocity=result.get("velocity"), velocity_tight=result.get("velocity_tight"),
               J=result.get("J"), takeoff_time=result.get("takeoff_time"),
               contact_start=motion.get("contact_start"),
               contact_throughout=motion.get("contact_throughout"),
               recheck_passed=result.get("recheck_passed"),
               generations=result.get("generations_completed"),
               simulations=result.get("n_simulations"), wall_s=result.get("wall_time_s"),
               worker=record.get("worker"), cell_key=cell.key, run_dir=str(run_dir))
    return row


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return v


def read_table(path: str | Path) -> list[dict[str, str]]:
    """The rows of a results.csv (strings, as written)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def grid_keys_of(root: str | Path) -> Sequence[str] | None:
    """The grid keys recorded in DIR/sweep.yaml, or None when DIR is not a sweep folder."""
    try:
        doc = yaml.safe_load((Path(root) / SPEC_FILE).read_text())
    except (OSError, yaml.YAMLError):
        return None
    grid = doc.get("grid") if isinstance(doc, dict) else None
    return list(grid) if isinstance(grid, dict) else None
