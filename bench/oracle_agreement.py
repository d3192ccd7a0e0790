#!/usr/bin/env python3
"""Agreement of the fast simulator with the 12-coordinate oracle, as numbers.

The same plan set as test/test_agreement.py (two impacts, one push, six random plans from
the paper's sampling ranges) plus the paper-reproduction best plans of results/ when they
exist. Each is simulated by ``simulate()`` at its default tolerances (rtol 1e-9, atol 1e-11)
and by ``oracle_simulate()`` (rtol 1e-11, atol 1e-13); prints the relative differences of
take-off time and take-off velocity per plan and the largest of each.

    .venv/bin/python bench/oracle_agreement.py
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from conftest import IMPACT_PLANS, PUSH_PLANS, random_plans  # noqa: E402

from kick_ros.core.oracle import oracle_simulate  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402


def main() -> int:
    plans = [(f"impact {i}", p) for i, p in enumerate(IMPACT_PLANS[:2])]
    plans += [("push 0", PUSH_PLANS[0])]
    plans += [(f"random {i}", p) for i, p in enumerate(random_plans(6, seed=11))]
    for name in ("paper_case1_best.yaml", "paper_case2_best.yaml"):
        path = ROOT / "results" / name
        if path.exists():
            plans.append((name, load_plan(path)))
    worst_t = worst_v = 0.0
    print(f"{'plan':24s} {'takeoff_time s':>15s} {'rel diff':>9s} {'velocity m/s':>13s} {'rel diff':>9s}")
    for name, plan in plans:
        fast, ref = simulate(plan), oracle_simulate(plan)
        if not (fast.takeoff and ref.takeoff):
            print(f"{name:24s} take-off fast {fast.takeoff}, oracle {ref.takeoff}")
            continue
        dt = abs(fast.takeoff_time - ref.takeoff_time) / ref.takeoff_time
        dv = abs(fast.takeoff_velocity - ref.takeoff_velocity) / abs(ref.takeoff_velocity)
        worst_t, worst_v = max(worst_t, dt), max(worst_v, dv)
        print(f"{name:24s} {ref.takeoff_time:15.9f} {dt:9.1e} {ref.takeoff_velocity:13.9f} {dv:9.1e}")
    print(f"largest relative difference: take-off time {worst_t:.1e}, velocity {worst_v:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
