"""``kick plot SOURCE... [--out DIR]``: the paper's figures (and a run's) as PNG files.

A SOURCE is a plan file (simulated offline), a run folder of ``kick run`` or
``kick optimize``, a recorded MCAP bag, an optimiser history CSV
(:mod:`kick_ros.plots.sources`), or a ``kick sweep`` folder (velocity against its grid key,
per case: :mod:`kick_ros.plots.sweep`), or a study record ``.json`` of the joint-load or
posture studies (:mod:`kick_ros.plots.study_figures`). Figures that the data cannot give are skipped with a
warning on stderr naming what is missing; a SOURCE that gives no figure at all, or that
cannot be read, is an error (one line, exit 2).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["register", "run", "default_out_dir"]


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def default_out_dir(source: Path) -> Path:
    """``RUN_DIR/figures`` for a run folder, else ``<source without suffix>_figures``."""
    from kick_ros.plots.sources import is_bag

    if source.is_dir() and not is_bag(source):
        return source / "figures"
    base = source.with_suffix("") if source.is_file() else source
    return base.parent / f"{base.name}_figures"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot", help="figures of a kick (plan, run folder, bag or history CSV) as PNG files",
        description="Draw the paper's Fig. 6 (posture), Fig. 7 (torques) and Fig. 8 (normal "
                    "force, impact zoomed) of a kick, and for a bag the planned vs realised "
                    "torques and angles and the budget used (faults marked), and for an "
                    "optimiser run its convergence. Several SOURCEs: one folder each under "
                    "--out, plus the postures side by side and the spread over seeds.")
    p.add_argument("sources", nargs="+", type=Path, metavar="SOURCE",
                   help="plan .yaml/.json, run folder, bag folder or .mcap, history .csv, sweep "
                        "folder, or a joint-load or posture study record .json")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: RUN_DIR/figures, or <SOURCE>_figures next to "
                        "a file or bag; ./figures for several SOURCEs)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="robot parameter file (config/robot.yaml format)")
    p.add_argument("--horizon", type=_positive_seconds, default=0.2, metavar="S",
                   help="simulated time of a plan in s (default 0.2)")
    p.add_argument("--gif", action="store_true", help="also write animation.gif of the kick")
    p.set_defaults(func=run)


def _output_folder(path: Path) -> Path:
    """``path``, created if needed; OutputError (one line) when it cannot be, or cannot be
    written."""
    import os

    from kick_ros.plots.errors import OutputError

    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out {path}: cannot create the folder ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"--out {path}: the folder is not writable")
    return path


def _unique(name: str, used: set[str]) -> str:
    out, k = name, 2
    while out in used:
        out, k = f"{name}_{k}", k + 1
    used.add(out)
    return out


def run(args: argparse.Namespace) -> int:
    from kick_ros.core.errors import KickError

    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise KickError(f"plot support is not installed ({exc}); pip install "
                        "'kick_ros[plot]'") from None
    from kick_ros.plots.errors import PlotError

    try:
        return _render(args)
    except OSError as exc:  # a file that fails after the checks (disk full, a race)
        if isinstance(exc, KickError):
            raise
        raise PlotError(f"{exc.filename or args.out}: {exc.strerror or exc}") from None


def _render(args: argparse.Namespace) -> int:
    from kick_ros.core.params import load_params
    from kick_ros.plots import load_source, render_comparison, render_figures
    from kick_ros.plots.animation import write_animation
    from kick_ros.plots.errors import MissingDataError
    from kick_ros.plots.render import posture_choice
    from kick_ros.core.study_records import record_kind
    from kick_ros.plots.study_figures import render_study
    from kick_ros.plots.sweep import is_sweep_folder, render_sweep

    sweeps = [src for src in args.sources if is_sweep_folder(src)]
    for src in sweeps:  # a sweep folder: velocity vs its grid key
        for path in render_sweep(src, _output_folder(args.out or src / "figures")):
            print(path)
    studies = [src for src in args.sources if record_kind(src) is not None]
    for src in studies:  # a study record: its figure next to it (or in --out)
        for path in render_study(src, _output_folder(args.out or src.parent)):
            print(path)
    sweeps += studies
    if len(sweeps) == len(args.sources):
        return 0
    params = load_params(args.params)
    kicks = [load_source(src, params=params, horizon=args.horizon) for src in args.sources
             if src not in sweeps]
    several = len(kicks) > 1
    root = _output_folder(args.out or (Path("figures") if several
                                       else default_out_dir(args.sources[0])))
    used: set[str] = set()
    written = 0
    for kick in kicks:
        out = root / _unique(kick.name, used) if several else root
        for line in kick.warnings:
            print(f"kick plot: warning: {line}", file=sys.stderr)
        result = render_figures(kick, out)
        for line in result.skipped:
            print(f"kick plot: warning: skipped {line}", file=sys.stderr)
        if not result.written:
            raise MissingDataError(f"{kick.source}: no figure can be drawn from it ("
                                   + "; ".join(result.skipped) + ")")
        if args.gif:
            main, _ = posture_choice(kick)
            if main is not None:
                result.written.append(write_animation(main, params, out / "animation.gif",
                                                      title=f"{kick.name} ({main.label})"))
            else:
                print(f"kick plot: warning: skipped animation.gif: {kick.source} has no posture",
                      file=sys.stderr)
        for path in result.written:
            print(path)
        written += len(result.written)
    if several:
        for path in render_comparison(kicks, root).written:
            print(path)
            written += 1
    return 0
