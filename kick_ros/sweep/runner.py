"""Run a sweep's cells on a Dask cluster and keep every finished one.

A cell runs on a worker as one :func:`kick_ros.core.optimize_run.run_optimize` call and
comes back as the bytes of its run folder (plan.yaml, history.csv, result.json): the client
alone writes DIR, so workers need no shared file system. Each finished cell is written as a
whole folder and the table rebuilt at once (:class:`.store.SweepStore`), so an interrupted
sweep keeps every cell that finished and a rerun runs only the rest. A worker that dies
mid-cell is Dask's business: the scheduler gives the cell to another worker (and
``retries`` covers a cell that raised).
"""
from __future__ import annotations

import math
import os
import shutil
import socket
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..core.errors import KickError
from .spec import Cell, SweepSpec
from .store import SweepStore

__all__ = ["CellInterrupted", "CellOutput", "SweepEvent", "SweepReport", "run_cell", "run_sweep"]


class CellInterrupted(KickError, RuntimeError):
    """A cell's run was interrupted on its worker: it is not a result."""


@dataclass(frozen=True)
class CellOutput:
    """What a worker sends back: the run folder's files and where and how long it ran."""

    files: dict[str, bytes]
    worker: str
    wall_s: float
    velocity: float | None


def run_cell(cell: Cell, *, threads: int = 1) -> CellOutput:
    """Run one cell (on a worker): ``kick optimize`` with the cell's settings, files as bytes."""
    from ..core.optimize_run import run_optimize
    from ..core.run_folder import write_run

    t0 = time.perf_counter()
    outcome = run_optimize(cell.case, cell.settings, seed=cell.seed, workers=threads,
                           params=cell.params, command=_command(cell))
    if outcome.result.interrupted or outcome.recheck.skipped == "interrupted":
        raise CellInterrupted(f"cell {cell.name}: interrupted on its worker")
    tmp = Path(tempfile.mkdtemp(prefix="kick_cell_"))
    try:
        paths = write_run(outcome, tmp)
        files = {p.name: p.read_bytes() for p in paths.values()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return CellOutput(files=files, worker=_worker_name(), wall_s=time.perf_counter() - t0,
                      velocity=outcome.summary.get("velocity"))


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return f"{get_worker().address} pid {os.getpid()}"
    except (ImportError, ValueError):
        return f"{socket.gethostname()} pid {os.getpid()}"


def _command(cell: Cell) -> str:
    return (f"kick sweep cell {cell.name} (case {cell.case}, seed {cell.seed}, preset "
            f"{cell.settings.name}, key {cell.key})")


@dataclass(frozen=True)
class SweepEvent:
    """Progress of a sweep, after each finished or failed cell.

    ``kind`` is ``"done"`` or ``"failed"``; ``running`` the cells being computed now
    (as far as the scheduler knows); ``best`` the best velocity so far in m/s (nan: none).
    """

    kind: str
    cell: Cell
    done: int
    failed: int
    running: int
    total: int
    best: float
    velocity: float | None = None
    wall_s: float | None = None
    worker: str = ""
    error: str = ""


@dataclass
class SweepReport:
    """How a sweep ended. ``skipped``: cells already finished in DIR before it started."""

    total: int
    skipped: int
    done: int
    failed: list[tuple[Cell, str]] = field(default_factory=list)
    interrupted: bool = False
    table: Path | None = None
    rows: int = 0
    wall_s: float = 0.0


def run_sweep(spec: SweepSpec, out: str | Path, *, client: Any, retries: int = 2,
              threads_per_cell: int = 1,
              on_event: Callable[[SweepEvent], None] | None = None,
              on_start: Callable[[int, int], None] | None = None) -> SweepReport:
    """Run the cells of ``spec`` not yet finished in ``out`` on ``client``'s cluster.

    ``on_start(todo, skipped)`` is called once before the first cell, ``on_event`` after
    every finished or failed cell. A KeyboardInterrupt cancels the cells in flight and
    returns with ``interrupted``; every finished cell is on disk and in the table.
    """
    from distributed import as_completed

    t0 = time.perf_counter()
    store = SweepStore(out)
    store.prepare(spec)
    todo = [c for c in spec.cells if store.finished(c) is None]
    report = SweepReport(total=len(spec.cells), skipped=len(spec.cells) - len(todo), done=0)
    best = _best_so_far(store, spec)
    if on_start is not None:
        on_start(len(todo), report.skipped)
    tag = uuid.uuid4().hex[:8]
    futures = {}
    try:
        for cell in todo:
            fut = client.submit(run_cell, cell, threads=threads_per_cell, pure=False,
                                retries=retries, key=f"kick-cell-{cell.key}-{tag}")
            futures[fut] = cell
        store.write_table(spec)
        for fut in as_completed(list(futures)):
            cell = futures[fut]
            if fut.status == "finished":
                got: CellOutput = fut.result()
                record = {"key": cell.key, "index": cell.index, "values": cell.values,
                          "case": cell.case, "seed": cell.seed, "worker": got.worker,
                          "cell_wall_s": got.wall_s}
                store.write_cell(cell, got.files, record)
                store.write_table(spec)
                report.done += 1
                if got.velocity is not None and not (got.velocity <= best):
                    best = got.velocity
                ev = SweepEvent("done", cell, report.done, len(report.failed),
                                _running(client, tag), len(todo), best, got.velocity,
                                got.wall_s, got.worker)
            else:
                err = _error_text(fut)
                report.failed.append((cell, err))
                ev = SweepEvent("failed", cell, report.done, len(report.failed),
                                _running(client, tag), len(todo), best, error=err)
            fut.release()
            if on_event is not None:
                on_event(ev)
    except KeyboardInterrupt:
        report.interrupted = True
        try:
            client.cancel(list(futures))
        except Exception:  # the cluster may be going down with the Ctrl-C: nothing to keep there
            pass
    finally:
        report.table, report.rows = store.write_table(spec)
        report.wall_s = time.perf_counter() - t0
    return report


def _running(client: Any, tag: str) -> int:
    """Cells on a worker now: the scheduler also assigns a few ahead, so at most one per
    worker thread."""
    try:
        processing = client.processing()
        threads = {w: int(i.get("nthreads", 1))
                   for w, i in client.scheduler_info().get("workers", {}).items()}
    except Exception:  # progress only: a busy scheduler must not stop the sweep
        return 0
    return sum(min(threads.get(w, 1), sum(1 for k in keys if str(k).endswith(tag)))
               for w, keys in processing.items())


def _error_text(fut: Any) -> str:
    try:
        exc = fut.exception()
    except Exception as e:  # cancelled futures raise here
        return type(e).__name__
    return f"{type(exc).__name__}: {exc}"


def _best_so_far(store: SweepStore, spec: SweepSpec) -> float:
    vals = [r["velocity"] for r in store.rows(spec) if r["velocity"] is not None]
    return max(vals) if vals else math.nan
