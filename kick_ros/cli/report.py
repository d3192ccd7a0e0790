"""``kick report RUN_DIR``: one self-contained ``report.html`` of a run.

The page holds the summary table (take-off velocity predicted and realised, J, t_f,
take-off time, peak f_N, peak joint reaction forces, seed, settings), every figure of
``kick plot`` (PNG, embedded as base64) and an animated GIF of the kick.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["register", "run", "default_report_path"]


def _positive_ms(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected milliseconds, got {text!r}") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number of ms, got {text!r}")
    return value


def default_report_path(source: Path) -> Path:
    """``RUN_DIR/report.html`` for a folder, ``<stem>_report.html`` next to a file."""
    if source.is_dir():
        return source / "report.html"
    return source.with_name(f"{source.stem}_report.html")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write RUN_DIR/report.html (figures, table, animation)",
                       description="Write one self-contained HTML page about a run: summary "
                                   "table, figures and an animation of the kick.")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="run folder of `kick run` (also: a bag, a plan file)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="where to write the page (default RUN_DIR/report.html)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="robot parameter file (config/robot.yaml format)")
    p.add_argument("--no-animation", action="store_true", help="leave the GIF out (faster)")
    p.add_argument("--frame-ms", type=_positive_ms, default=2.0, metavar="MS",
                   help="kick time between two frames of the GIF in ms (default 2)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from kick_ros.core.errors import KickError
    from kick_ros.core.params import load_params

    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise KickError(f"plot support is not installed ({exc}); pip install "
                        "'kick_ros[plot]'") from None
    from kick_ros.plots import load_source, write_report
    from kick_ros.plots.errors import MissingDataError
    from kick_ros.plots.render import figure_specs

    params = load_params(args.params)
    kick = load_source(args.run_dir, params=params)
    specs, skipped = figure_specs(kick)
    for line in kick.warnings:
        print(f"kick report: warning: {line}", file=sys.stderr)
    for line in skipped:
        print(f"kick report: warning: skipped {line}", file=sys.stderr)
    if not specs:
        raise MissingDataError(f"{kick.source}: no figure can be drawn from it ("
                               + "; ".join(skipped) + ")")
    path = write_report(kick, args.out or default_report_path(args.run_dir),
                        animation=not args.no_animation, frame_dt=args.frame_ms * 1e-3)
    print(path)
    return 0
