"""``kick sweep SPEC --out DIR``: a grid of ``kick optimize`` runs on a Dask cluster.

SPEC (YAML) names a grid over case, seed, preset, optimiser settings and robot parameters
(:mod:`kick_ros.sweep.spec`). Each cell is one ``kick optimize`` run folder under
DIR/runs/ and one row of DIR/results.csv. Without --scheduler an embedded LocalCluster
(one worker process per core, or --workers) runs the cells and is shut down after. A rerun
skips the cells already in DIR; Ctrl-C keeps every finished cell (exit code 130).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Callable

from .optimize import _non_negative_int, _positive_int

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="a grid of optimiser runs on Dask (resumable)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", type=Path, metavar="SPEC", help="sweep SPEC (YAML: grid, fixed)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="sweep folder: runs/, results.csv, sweep.yaml (a rerun resumes)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://host:8786 (default: an embedded "
                        "LocalCluster)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--retries", type=_non_negative_int, default=2, metavar="R",
                   help="re-runs of a cell that raised (a dead worker's cell is always moved "
                        "to another; default 2)")
    p.add_argument("--progress", choices=("auto", "bar", "lines", "none"), default="auto",
                   help="a bar on a terminal, a line per cell otherwise (default auto)")
    p.add_argument("--dry-run", action="store_true",
                   help="check the SPEC and list the cells still to run; run nothing")
    p.add_argument("--table-only", action="store_true",
                   help="write DIR/sweep.yaml and rebuild DIR/results.csv from the cells of "
                        "SPEC already finished in DIR; run nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..sweep.cluster import open_client, require_distributed
    from ..sweep.runner import run_sweep
    from ..sweep.spec import load_spec
    from ..sweep.store import SweepStore

    spec = load_spec(args.spec)
    if args.workers is not None and args.scheduler not in (None, "local"):
        from ..sweep.spec import SweepSpecError

        raise SweepSpecError("--workers: only for the embedded LocalCluster (no --scheduler)")
    if args.dry_run:
        store = SweepStore(args.out)
        todo = [c for c in spec.cells if store.finished(c) is None]
        for c in todo:
            print(f"{c.index:4d}  {c.name}")
        print(f"kick sweep: {len(spec.cells)} cells, {len(spec.cells) - len(todo)} finished in "
              f"{args.out}, {len(todo)} to run")
        return 0
    if args.table_only:
        store = SweepStore(args.out)
        store.prepare(spec)
        path, rows = store.write_table(spec)
        print(f"kick sweep: {rows} of {len(spec.cells)} cells finished; wrote {path}")
        return 0
    require_distributed()
    on_start, on_event, close = _progress(args.progress, spec)
    with open_client(args.scheduler, workers=args.workers) as client:
        where = args.scheduler or f"LocalCluster of {len(client.scheduler_info()['workers'])} workers"
        print(f"kick sweep: {len(spec.cells)} cells ({' x '.join(spec.grid_keys)}) on {where}, "
              f"out {args.out}", flush=True)
        try:
            report = run_sweep(spec, args.out, client=client, retries=args.retries,
                               on_event=on_event, on_start=on_start)
        finally:
            close()
    print(f"kick sweep: {report.done} run, {report.skipped} already finished, "
          f"{len(report.failed)} failed{', interrupted' if report.interrupted else ''}; "
          f"{report.rows} of {report.total} cells in {report.table} ({report.wall_s:.1f} s)",
          flush=True)
    for cell, err in report.failed:
        print(f"kick sweep: failed {cell.name}: {err}", file=sys.stderr)
    if report.interrupted:
        return 130
    return 1 if report.failed else 0


def _progress(mode: str, spec: Any) -> tuple[Callable[[int, int], None], Callable[[Any], None],
                                              Callable[[], None]]:
    if mode == "auto":
        mode = "bar" if sys.stderr.isatty() else "lines"
    if mode == "none":
        return (lambda todo, skipped: None), (lambda ev: None), (lambda: None)
    if mode == "bar":
        from tqdm import tqdm

        holder: dict[str, Any] = {}

        def start_bar(todo: int, skipped: int) -> None:
            holder["bar"] = tqdm(total=todo, unit="cell", file=sys.stderr, dynamic_ncols=True)
            holder["bar"].set_postfix_str(f"running - failed 0 skipped {skipped}")

        def on_bar(ev: Any) -> None:
            bar = holder["bar"]
            bar.update(ev.done + ev.failed - bar.n)
            best = "-" if math.isnan(ev.best) else f"{ev.best:.4f} m/s"
            bar.set_postfix_str(f"running {ev.running} failed {ev.failed} best {best}")

        return start_bar, on_bar, (lambda: holder["bar"].close() if "bar" in holder else None)

    def start_lines(todo: int, skipped: int) -> None:
        print(f"kick sweep: {todo} cells to run, {skipped} already finished", flush=True)

    def on_line(ev: Any) -> None:
        best = "-" if math.isnan(ev.best) else f"{ev.best:.6f}"
        if ev.kind == "done":
            v = "-" if ev.velocity is None else f"{ev.velocity:.6f}"
            what = f"v {v} m/s  {ev.wall_s:6.1f} s  {ev.worker}"
        else:
            what = f"FAILED {ev.error}"
        print(f"cell {ev.done + ev.failed:4d}/{ev.total}  {ev.cell.name}  {what}  "
              f"(running {ev.running}, failed {ev.failed}, best {best})", flush=True)
    return start_lines, on_line, (lambda: None)
