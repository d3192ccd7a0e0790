#!/usr/bin/env python3
"""Simulator speed: kicks per second of the compiled core against the plain scipy baseline.

One impact plan and one push plan (by default the paper-reproduction plans of results/ if
they exist, else the shipped default kick and a hand-made push), each simulated by

* the fast core, single thread: ``simulate()`` per call (Python overhead included) and
  ``evaluate_batch(workers=1)`` on a batch of copies (the optimiser's per-kick cost);
  measured in interleaved rounds so that all three see the same machine load;
* ``reference_simulate`` (numpy right-hand side, scipy ``solve_ivp`` RK45, rtol 1e-8,
  contact events), in the same process,

and prints kicks/s, the ratio, and the take-off velocities of both against a tight run of
the fast core (rtol 1e-11, atol 1e-13, hmax 1e-4). A benchmark, not a test: numbers depend
on the machine and its load.

    .venv/bin/python bench/bench_simulate.py [--impact PLAN] [--push PLAN] [--seconds S]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kick_ros.core.plan import KickPlan, load_plan  # noqa: E402
from reference import reference_simulate  # noqa: E402  (bench/)
from kick_ros.core.simulate import design_vector, evaluate_batch, simulate  # noqa: E402


def default_plans() -> dict[str, tuple[str, KickPlan]]:
    out = {}
    p1 = ROOT / "results" / "paper_case1_best.yaml"
    p2 = ROOT / "results" / "paper_case2_best.yaml"
    out["impact"] = (str(p1), load_plan(p1)) if p1.exists() else \
        ("kick_ros/data/default_plan.yaml", load_plan(ROOT / "kick_ros" / "data" / "default_plan.yaml"))
    if p2.exists():
        out["push"] = (str(p2), load_plan(p2))
    else:
        a = np.zeros((10, 3))
        a[0] = [-1.6, -0.3, -0.3]
        out["push"] = ("hand-made push (phi0 1.2, -0.6, 0.6; a_1 = -1.6, -0.3, -0.3)",
                       KickPlan(0.08, np.array([1.2, -0.6, 0.6]), a).scaled_to_budget(0.12))
    return out


def rates(fns: dict, seconds: float, min_runs: dict, rounds: int = 4) -> dict:
    """(calls per second, calls) of each fn, measured in interleaved rounds (``seconds`` in
    all per fn, at least ``min_runs`` calls each), so that every method sees the same load."""
    for fn in fns.values():
        fn()  # warm-up (compilation / caches)
    n = dict.fromkeys(fns, 0)
    busy = dict.fromkeys(fns, 0.0)
    for _ in range(rounds):
        for key, fn in fns.items():
            calls, t0 = 0, time.perf_counter()
            while calls < -(-min_runs[key] // rounds) or time.perf_counter() - t0 < seconds / rounds:
                fn()
                calls += 1
            busy[key] += time.perf_counter() - t0
            n[key] += calls
    return {key: (n[key] / busy[key], n[key]) for key in fns}


def bench(name: str, label: str, plan: KickPlan, seconds: float) -> dict[str, float]:
    tight = simulate(plan, rtol=1e-11, atol=1e-13, hmax=1e-4)
    fast = simulate(plan)
    ref = reference_simulate(plan, rtol=1e-8)
    batch = np.repeat(design_vector(plan)[None, :], 50, axis=0)
    r = rates({"sim": lambda: simulate(plan),
               "batch": lambda: evaluate_batch(batch, h=plan.h, workers=1),
               "ref": lambda: reference_simulate(plan, rtol=1e-8)},
              seconds, {"sim": 20, "batch": 4, "ref": 4})
    (r_sim, _), (r_batch, _), (r_ref, n_ref) = r["sim"], r["batch"], r["ref"]
    r_batch *= batch.shape[0]
    v_t = tight.takeoff_velocity
    print(f"\n{name}: {label}")
    print(f"  take-off t = {fast.takeoff_time:.6f} s, v = {fast.takeoff_velocity:.9f} m/s "
          f"(contact from {fast.contact_start:.6f} s, {fast.n_steps} steps)")
    print(f"  tight core (rtol 1e-11)      v = {v_t:.12f} m/s")
    print(f"  fast core  (default rtol)    v = {fast.takeoff_velocity:.12f}   rel. diff {abs(fast.takeoff_velocity - v_t) / v_t:.1e}")
    print(f"  scipy RK45 (rtol 1e-8)       v = {ref.takeoff_velocity:.12f}   rel. diff {abs(ref.takeoff_velocity - v_t) / v_t:.1e}")
    print(f"  fast vs scipy                rel. diff {abs(fast.takeoff_velocity - ref.takeoff_velocity) / abs(ref.takeoff_velocity):.1e}")
    print(f"  kicks/s, one thread: simulate() {r_sim:9.0f}   evaluate_batch {r_batch:9.0f}   "
          f"scipy {r_ref:7.2f} ({n_ref} runs)")
    print(f"  ratio fast / scipy:  simulate() {r_sim / r_ref:7.0f} x    evaluate_batch {r_batch / r_ref:7.0f} x")
    return {"sim": r_sim, "batch": r_batch, "ref": r_ref}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--impact", type=Path, help="impact plan file")
    ap.add_argument("--push", type=Path, help="push plan file")
    ap.add_argument("--seconds", type=float, default=2.0, help="minimum timing per measurement")
    args = ap.parse_args()
    plans = default_plans()
    if args.impact:
        plans["impact"] = (str(args.impact), load_plan(args.impact))
    if args.push:
        plans["push"] = (str(args.push), load_plan(args.push))
    import numba
    numba.set_num_threads(1)
    print("single thread; fast core = compiled Dormand-Prince with contact events (kick_ros.core.simulate)")
    for name, (label, plan) in plans.items():
        bench(name, label, plan, args.seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
