"""``kick optimize``: the paper's DE on Case 1 (impact) or Case 2 (push), written to a folder.

DIR/plan.yaml is the best plan that survives a tight re-check (model.md format plus case,
score, J, seed and settings); DIR/history.csv the convergence per generation; DIR/result.json
the run's summary. Progress: a bar on a terminal, one line per generation otherwise. Ctrl-C
stops after the current batch and writes the best plan so far (exit code 130).
"""
from __future__ import annotations

import argparse
import math
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ..core.errors import OptimizeOutputError, OptimizerSettingsError

DEFAULT_PRESET = "quick"


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _assignment(text: str) -> tuple[str, Any]:
    import yaml

    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f"{key}: cannot parse value {raw!r}") from None
    if isinstance(value, list):
        value = tuple(value)
    return key.strip(), value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("optimize", help="optimise a kick with the paper's differential evolution",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", required=True, choices=("impact", "push"),
                   help="impact = Case 1 (no constraint), push = Case 2 (dphi1/dt < 0 until take-off)")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="optimizer preset of config/optimizer.yaml: paper (N = L = 200) or quick "
                        "(default: the file's 'preset', else quick)")
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="optimizer parameter file (default: the package's config/optimizer.yaml)")
    p.add_argument("--seed", type=_non_negative_int, default=None, metavar="S",
                   help="random seed (default: drawn and recorded in plan.yaml)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="simulator threads (default: all cores); the result does not depend on it")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: ./optimize_<case>)")
    p.add_argument("--exact-budget", action="store_true",
                   help="rescale every individual to J == alpha exactly (no budget tolerance)")
    p.add_argument("--set", dest="overrides", type=_assignment, action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override one preset setting, e.g. --set generations=50 "
                        "--set t_f_range_s=[0.02,0.12] (repeatable)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="robot parameter file (config/robot.yaml format)")
    p.add_argument("--recheck-top", type=_positive_int, default=5, metavar="K",
                   help="re-simulate the final K best at tight tolerance (default 5)")
    p.add_argument("--progress", choices=("auto", "bar", "lines", "none"), default="auto",
                   help="progress display: a bar on a terminal, lines otherwise (default auto)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="evaluate each generation's population on a Dask cluster: a scheduler "
                        "address, or 'local' for an embedded LocalCluster of --workers processes "
                        "(same result bit for bit; needs kick_ros[dist])")
    p.add_argument("--chunk", type=_positive_int, default=None, metavar="ROWS",
                   help="with --scheduler: kicks per task (default: from the measured task "
                        "overhead, see docs/optimizer.md)")
    p.set_defaults(func=run)


def settings_for(args: argparse.Namespace):
    """The optimiser settings the arguments ask for (preset, file, overrides, exact budget)."""
    from ..core.design import find_config_file, load_presets

    path = args.config if args.config is not None else find_config_file()
    presets = load_presets(path)
    name = args.preset or _file_default_preset(path) or DEFAULT_PRESET
    if name not in presets:
        raise OptimizerSettingsError(f"--preset: unknown preset {name!r} (available: {', '.join(presets)})")
    settings = presets[name]
    changes = dict(args.overrides)
    if "name" in changes:
        raise OptimizerSettingsError("--set name: the preset name cannot be overridden")
    if args.exact_budget:
        changes["exact_budget"] = True
    if changes:
        try:
            settings = settings.replace(**changes)
        except TypeError as exc:
            raise OptimizerSettingsError(f"--set: {exc}") from None
        except OptimizerSettingsError as exc:
            raise OptimizerSettingsError(f"--set {exc}") from None
    return settings


def _file_default_preset(path: Path | None) -> str | None:
    import yaml

    if path is None:
        return None
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return None  # load_presets has already reported an unreadable file
    if isinstance(doc, dict):
        for block in doc.values():
            if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
                value = block["ros__parameters"].get("preset")
                return str(value) if value is not None else None
        if "preset" in doc:
            return str(doc["preset"])
    return None


def _check_out_dir(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".kick_optimize_probe"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OptimizeOutputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None


def _progress(mode: str, generations: int) -> tuple[Callable[[Any], None], Callable[[], None]]:
    t0 = time.perf_counter()
    if mode == "auto":
        mode = "bar" if sys.stderr.isatty() else "lines"
    if mode == "none":
        return (lambda info: None), (lambda: None)
    if mode == "bar":
        from tqdm import tqdm

        bar = tqdm(total=generations, unit="gen", file=sys.stderr, dynamic_ncols=True)

        def on_bar(info: Any) -> None:
            bar.update(info.generation - bar.n)
            v = "-" if math.isnan(info.best_velocity) else f"{info.best_velocity:.4f}"
            bar.set_postfix_str(f"v={v} m/s J={info.best_J:.4f} feas={info.feasible_fraction:.0%} "
                                f"sims={info.n_simulated}", refresh=False)
        return on_bar, bar.close

    def on_line(info: Any) -> None:
        v = "-" if math.isnan(info.best_velocity) else f"{info.best_velocity:.6f}"
        print(f"gen {info.generation:4d}/{info.generations}  best {v} m/s  J {info.best_J:.5f}  "
              f"feasible {info.feasible_fraction:6.1%}  beta {info.beta:.5f}  "
              f"sims {info.n_simulated:6d}  {time.perf_counter() - t0:7.1f} s", flush=True)
    return on_line, (lambda: None)


def run(args: argparse.Namespace) -> int:
    from ..core.params import load_params

    settings = settings_for(args)
    params = load_params(args.params)
    if args.chunk is not None and args.scheduler is None:
        raise OptimizerSettingsError("--chunk: only with --scheduler")
    if args.scheduler is not None:
        from ..sweep.cluster import require_distributed

        require_distributed()
    out = args.out if args.out is not None else Path(f"optimize_{args.case}")
    _check_out_dir(out)
    seed = args.seed
    if seed is None:
        import numpy as np

        seed = int(np.random.SeedSequence().entropy) % (2**63)
    command = _command(args, settings.name, seed)
    print(f"kick optimize: case {args.case}, preset {settings.name} (N = {settings.population_size}, "
          f"L = {settings.generations}, h = {settings.harmonics}, t_f in "
          f"[{settings.t_f_range_s[0]:g}, {settings.t_f_range_s[1]:g}] s"
          f"{', exact budget' if settings.exact_budget else ''}), seed {seed}", flush=True)
    if args.scheduler is None:
        outcome = _optimize(args, settings, seed, params, command, evaluator=None)
    else:
        from ..sweep.cluster import open_client
        from ..sweep.population import DaskKickEvaluator

        local = args.scheduler == "local"
        with open_client(args.scheduler, workers=args.workers if local else None) as client:
            ev = DaskKickEvaluator(client, h=settings.harmonics, params=params,
                                   horizon=settings.horizon_s, chunk=args.chunk,
                                   stop_when_dphi1_positive=args.case == "push",
                                   last_contact=settings.last_contact, method=settings.kernel)
            print(f"population on {'a LocalCluster' if local else args.scheduler}: "
                  f"{ev.threads} worker threads", flush=True)
            outcome = _optimize(args, settings, seed, params, command, evaluator=ev)
    # writing the files must not be cut by a second Ctrl-C
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from ..core.run_folder import write_run

        paths = write_run(outcome, out)
    finally:
        signal.signal(signal.SIGINT, old)
    _report(outcome, paths)
    return 130 if outcome.result.interrupted else 0


def _optimize(args: argparse.Namespace, settings: Any, seed: int, params: Any, command: str, *,
              evaluator: Any) -> Any:
    from ..core.optimize_run import run_optimize

    on_gen, close = _progress(args.progress, settings.generations)
    try:
        return run_optimize(args.case, settings, seed=seed, workers=args.workers, params=params,
                            progress=on_gen, out_dir=None, recheck_top=args.recheck_top,
                            command=command, evaluator=evaluator)
    finally:
        close()


def _command(args: argparse.Namespace, preset: str, seed: int) -> str:
    """The command line that repeats this run (with the seed it used)."""
    parts = ["kick", "optimize", "--case", args.case, "--preset", preset, "--seed", str(seed)]
    if args.config is not None:
        parts += ["--config", str(args.config)]
    if args.exact_budget:
        parts.append("--exact-budget")
    for key, value in args.overrides:
        text = "[" + ",".join(repr(v) for v in value) + "]" if isinstance(value, tuple) else str(value)
        parts += ["--set", f"{key}={text}"]
    if args.params is not None:
        parts += ["--params", str(args.params)]
    if args.recheck_top != 5:
        parts += ["--recheck-top", str(args.recheck_top)]
    return " ".join(shlex.quote(p) for p in parts)


def _report(outcome: Any, paths: dict[str, Path]) -> None:
    r, s, rep = outcome.result, outcome.summary, outcome.recheck
    if r.interrupted:
        print(f"interrupted after {r.generations_completed} of {r.settings.generations} generations: "
              f"best so far kept", flush=True)
    for c in rep.dropped:
        print(f"re-check: dropped rank {c.rank} (v = {c.loose_velocity:.6f} m/s): {c.reason}")
    if rep.skipped:
        print(f"re-check: skipped ({rep.skipped})")
    elif rep.chosen is None:
        print("re-check: no candidate survived; plan.yaml holds the DE's best, recheck_passed: false")
    if s["velocity"] is None:
        print("best      no valid kick (no individual within the budget tolerance took off)")
    else:
        print(f"best      dG_y/dt = {s['velocity']:.6f} m/s at take-off t = {s['takeoff_time']:.6f} s"
              + (f" (tight re-check {s['velocity_tight']:.6f})" if s["velocity_tight"] is not None else ""))
    gy = s["G_y_at_0_2"]
    print(f"budget    J = {s['J']:.6f} N^2 m^2 s (alpha = {s['alpha']:g}, J - alpha = {s['J_minus_alpha']:+.2e})"
          + (f"; G_y(0.2 s) = {gy:.4f} m" if gy is not None else ""))
    con = s.get("constraints")
    if con is not None:
        parts = []
        if con.get("joint_force_limit_n") is not None:
            parts.append(f"largest joint force {con.get('largest_joint_force_tight_n', float('nan')):.1f} N "
                         f"(bound {con['joint_force_limit_n']:g} N, {con['n_force_checks']} force checks, "
                         f"{con['force_check_seconds']:.1f} s)")
        if con.get("knee_bend_min_rad") is not None:
            parts.append(f"knee bend at t = 0 {con['knee_bend_rad']:.4f} rad (bound {con['knee_bend_min_rad']:g})")
        print(f"bounds    {'; '.join(parts)}: {'kept' if con['kept'] else 'NOT KEPT'} at tight tolerance")
    kps = s["kicks_per_second"]
    print(f"work      {s['n_simulations']} kick simulations, {s['wall_time_s']:.1f} s wall"
          + (f", {kps:.0f} kicks/s" if kps is not None else ""))
    print(f"wrote     {paths['plan']}, {paths['history'].name}, {paths['result'].name}", flush=True)
