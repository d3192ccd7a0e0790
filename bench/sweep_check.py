#!/usr/bin/env python3
"""Physics check of a budget sweep: the optimum cannot fall as the budget grows.

At fixed t_f and torque shape, scaling the coefficients by s scales J by s^2, so the best
plan found at one alpha, rescaled to the next alpha, is a feasible plan there: its velocity
(simulated here, default tolerances) is a lower bound of the optimum at the next alpha. The
script prints, per case and alpha, the sweep's best, the lower bound from the previous
alpha's best, and whether the sweep's best reaches it (if not, the DE missed the optimum).
For the push the rescaled plan must also keep dphi1/dt < 0 (it is checked).

    .venv/bin/python bench/sweep_check.py results/sweep_alpha
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402
from kick_ros.sweep.store import read_table  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", type=Path, help="a kick sweep folder with an alpha grid")
    args = p.parse_args(argv)
    rows = [r for r in read_table(args.sweep / "results.csv") if r["velocity"]]
    print("| case | alpha | sweep best (m/s) | previous best rescaled (m/s) | sweep >= bound |")
    print("|---|---:|---:|---:|---|")
    for case in sorted({r["case"] for r in rows}):
        best = {}
        for r in rows:
            if r["case"] == case:
                a = float(r["alpha"])
                if a not in best or float(r["velocity"]) > float(best[a]["velocity"]):
                    best[a] = r
        prev = None
        for a in sorted(best):
            v = float(best[a]["velocity"])
            bound = ""
            ok = ""
            if prev is not None:
                plan = load_plan(args.sweep / prev["run_dir"] / "plan.yaml").scaled_to_budget(a)
                res = simulate(plan)
                valid = res.takeoff and (case != "push" or res.max_dphi1 < 0.0)
                if valid:
                    bound = f"{res.takeoff_velocity:.4f}"
                    ok = "yes" if v >= res.takeoff_velocity else "**no**"
                else:
                    bound, ok = "(not a valid kick)", "-"
            print(f"| {case} | {a:g} | {v:.4f} | {bound} | {ok} |")
            prev = best[a]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
