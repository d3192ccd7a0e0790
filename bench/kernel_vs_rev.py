#!/usr/bin/env python3
"""The kick kernel of the working tree against the same kernel at a git revision, side by side
in one process: a change to the kernel's code layout (helpers, inlining) checked for speed.

``kick_ros/core`` at ``--rev`` is extracted (``git archive``) into ``--cache-dir`` and imported
as a package of its own, next to the working tree's ``kick_ros.core`` (or ``--tree REV``'s,
extracted the same way; ``--tree R --rev R`` times one kernel against itself: the noise). Both run
``_batch`` (the DE's path, one thread) on the same rows, in interleaved rounds:

* ``random``: ``--n`` DE-like impact kicks (bench_kernel.random_population), horizon 0.15 s;
* ``push``: ``--n`` trials of the Case 2 DE (bench/data/push_trials.npz), horizon 0.2 s, the
  DE's early stop at dphi_1/dt > 0 on;
* ``impact``: ``--n`` trials of the Case 1 DE with every trial simulated
  (bench/data/impact_trials.npz), horizon 0.2 s;
* ``push-run``: ``--n`` trials of the Case 2 DE with every trial simulated (exact budget,
  C 0.5: the whole-run benchmark's conditions; bench/data/push_trials_exact_budget.npz),
  horizon 0.2 s, the early stop on.

``--method dop853`` times the 8(5,3) kernel (``_batch_dop853``) instead of the 5(4) one.

Prints, per population, the CPU time per kick of each (median of the rounds), the steps per
kick (accepted and rejected), the ratio time(rev) / time(tree) on the CPU clock and on the
wall clock (medians over rounds: above 1 the tree is faster), and whether the two give the
same statistics bit for bit. The machine is shared: the load is printed with them (the
CPU-time ratio is the steadier one under load).

    .venv/bin/python bench/kernel_vs_rev.py [--rev HEAD] [--tree REV] [--n 200] [--rounds 7]
        [--rtol 1e-8] [--populations random,push,impact,push-run] [--method dopri5|dop853]
        [--cache-dir DIR] [--out FILE.json]
"""
from __future__ import annotations

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_kernel import H, POPULATIONS, load  # noqa: E402


class RevisionError(Exception):
    """``--rev`` names nothing git can archive."""


def core_at(rev: str, cache: Path, side: str) -> Any:
    """``kick_ros/core`` at ``rev`` as package ``kick_<side>_<commit>.core`` extracted under
    ``cache`` (kept, so that numba's cache of it serves the next run); returns its
    ``simulate`` module."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet",
                          f"{rev}^{{commit}}"], capture_output=True, text=True).stdout.strip()
    if not sha:
        raise RevisionError(f"--rev/--tree {rev}: not a commit of {ROOT}")
    name = f"kick_{side}_{sha[:12]}"
    if not (cache / name / "core" / "simulate.py").exists():
        proc = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", sha,
                               "kick_ros/core"], capture_output=True)
        if proc.returncode != 0:
            raise RevisionError(f"{rev}: {proc.stderr.decode().strip()}")
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            with tarfile.open(fileobj=BytesIO(proc.stdout)) as tar:
                tar.extractall(tmp, filter="data")
            (Path(tmp) / "kick_ros").rename(cache / name)
    if str(cache) not in sys.path:
        sys.path.insert(0, str(cache))
    return importlib.import_module(f"{name}.core.simulate")


def runner(sim: Any, X: np.ndarray, horizon: float, stop: bool, rtol: float,
           method: str) -> Callable[[], np.ndarray]:
    pre = sim.precompute(sim.RobotParams())
    batch = sim._batch_dop853 if method == "dop853" else sim._batch

    def run() -> np.ndarray:
        out = np.zeros((X.shape[0], sim.N_STATS))
        batch(X, H, pre, horizon, rtol, rtol * 1e-2, sim.DEFAULT_HMAX_S, 2_000_000, stop, out)
        return out
    return run


def side_by_side(name: str, X: np.ndarray, horizon: float, stop: bool, rounds: int, rtol: float,
                 tree: Any, rev: Any, method: str = "dopri5") -> dict[str, Any]:
    methods = {"tree": runner(tree, X, horizon, stop, rtol, method),
               "rev": runner(rev, X, horizon, stop, rtol, method)}
    outs = {k: f() for k, f in methods.items()}  # compiles, and the results compared below
    same = bool(np.array_equal(outs["tree"], outs["rev"], equal_nan=True))
    wall: dict[str, list[float]] = {k: [] for k in methods}
    cpu: dict[str, list[float]] = {k: [] for k in methods}
    for rd in range(rounds):
        order = list(methods) if rd % 2 == 0 else list(reversed(methods))
        for k in order:
            t0, c0 = time.perf_counter(), time.process_time()
            methods[k]()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
        print(f"  {name}: round {rd + 1}/{rounds} (load {load()})", flush=True)

    def ratio(clock: dict[str, list[float]]) -> float:  # median over rounds of rev / tree
        return statistics.median(r / t for t, r in zip(clock["tree"], clock["rev"]))

    us = {k: 1e6 * statistics.median(v) / X.shape[0] for k, v in cpu.items()}
    print(f"{name}: {X.shape[0]} kicks, horizon {horizon} s: CPU time tree {us['tree']:.1f} "
          f"us/kick, rev {us['rev']:.1f} us/kick; rev/tree {ratio(cpu):.3f} CPU time, "
          f"{ratio(wall):.3f} wall clock (medians of {rounds} rounds); same statistics bit for "
          f"bit: {same}")
    # steps per kick, accepted and rejected (the statistics both kernels fill alike)
    steps = {k: {"accepted": float(np.mean(o[:, tree.STAT["n_accepted"]])),
                 "rejected": float(np.mean(o[:, tree.STAT["n_rejected"]]))} for k, o in outs.items()}
    print(f"{name}: steps per kick, accepted + rejected: tree {steps['tree']['accepted']:.1f} + "
          f"{steps['tree']['rejected']:.1f}, rev {steps['rev']['accepted']:.1f} + "
          f"{steps['rev']['rejected']:.1f}")
    return {"n": int(X.shape[0]), "cpu_us_per_kick": us, "rev_over_tree_cpu": ratio(cpu),
            "rev_over_tree_wall": ratio(wall), "bit_identical": same, "steps_per_kick": steps,
            "wall_s": wall, "cpu_s": cpu}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rev", default="HEAD", help="git revision of the baseline kernel")
    ap.add_argument("--tree", default="", help="git revision to compare instead of the "
                    "working tree (--tree REV --rev REV: the same kernel twice, the noise)")
    ap.add_argument("--cache-dir", type=Path, default=Path(tempfile.gettempdir()) / "kernel_vs_rev",
                    help="where the revisions' kick_ros/core and numba's cache of them are kept")
    ap.add_argument("--n", type=int, default=200, help="kicks per population")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved timing rounds")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--populations", default="random,push")
    ap.add_argument("--method", choices=("dopri5", "dop853"), default="dopri5",
                    help="the kernel timed: the 5(4) or the 8(5,3) one")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args()
    pops = [p for p in args.populations.split(",") if p]
    if args.n < 1 or args.rounds < 1 or not set(pops) <= set(POPULATIONS) or not pops:
        print("kernel_vs_rev: --n and --rounds must be >= 1, --populations from " + ",".join(POPULATIONS),
              file=sys.stderr)
        return 2
    import numba
    numba.set_num_threads(1)
    args.cache_dir.mkdir(parents=True, exist_ok=True)
    try:
        rev = core_at(args.rev, args.cache_dir, "rev")
        if args.tree:
            tree = core_at(args.tree, args.cache_dir, "tree")
        else:
            from kick_ros.core import simulate as tree
    except (RevisionError, OSError) as exc:
        print(f"kernel_vs_rev: {exc}", file=sys.stderr)
        return 2
    print(f"load average {load()} (shared machine); one thread; the {args.method} kernel; baseline "
          f"kick_ros/core at {args.rev}, against {args.tree or 'the working tree'}")
    res: dict[str, Any] = {"rev": args.rev, "tree": args.tree or "working tree",
                           "load_before": load()}
    res["method"] = args.method
    for p in pops:
        make, horizon, stop = POPULATIONS[p]
        res[p] = side_by_side(p, make(args.n, args.seed), horizon, stop, args.rounds, args.rtol,
                              tree, rev, args.method)
    res["load_after"] = load()
    print(f"load average {load()}")
    if args.out:
        args.out.write_text(json.dumps(res, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
