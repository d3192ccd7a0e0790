#!/usr/bin/env python3
"""A sweep folder's numbers for the README, and the physics check of a budget sweep.

1. Per grid value and case: the best and median take-off velocity over the seeds (m/s), the
   local exponent of the best, d ln v / d ln x, between neighbouring grid values, and the
   hit / push ratios. A push (Case 2) is classified from its run folder's motion
   (result.json): **pressed** when the toe stays on the wall from t = 0 to take-off
   (``contact_throughout``), **strike** otherwise. Case 2's constraint, dphi1/dt < 0 until
   take-off, does not forbid a strike: the foot may leave the wall, turn clockwise through
   almost a full turn and hit it (the clockwise Case 1 motion). The table gives the pressed
   pushes apart.
2. With an ``alpha`` grid: the optimum cannot fall as the budget grows. At fixed t_f and torque
   shape, scaling the coefficients by s scales J by s^2, so the best plan found at one alpha,
   rescaled to the next alpha, is a feasible plan there: its velocity (simulated here,
   default tolerances) is a lower bound of the optimum at the next alpha. Printed per case
   and alpha: the sweep's best, the bound from the previous alpha's best, and whether the
   best reaches it (if not, the DE missed the optimum). A rescaled push must also keep
   dphi1/dt < 0 (checked). The same again for the pressed pushes alone, each against the
   rescaled best pressed push (a rescaled pressed push that breaks contact is reported).

    .venv/bin/python bench/sweep_check.py results/sweep_alpha
    .venv/bin/python bench/sweep_check.py results/sweep_K
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kick_ros.core.kick_motion import kick_motion  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.sweep.store import grid_keys_of, read_table  # noqa: E402


def _motion(root: Path, row: dict) -> dict:
    return json.loads((root / row["run_dir"] / "result.json").read_text()).get("motion") or {}


def _pressed(root: Path, row: dict) -> bool:
    return bool(_motion(root, row).get("contact_throughout"))


def _x_key(rows: list[dict], keys: list[str]) -> str:
    for k in keys:
        if k in ("seed", "case"):
            continue
        try:
            [float(r[k]) for r in rows]
        except ValueError:
            continue
        return k
    raise SystemExit("sweep_check: the sweep has no numeric grid key besides seed")


def summary_table(root: Path, rows: list[dict], x_key: str) -> None:
    by: dict[tuple[str, float], list[dict]] = {}
    for r in rows:
        by.setdefault((r["case"], float(r[x_key])), []).append(r)
    xs = sorted({x for _, x in by})
    print(f"| {x_key} | hit: best / median (n) | exponent | push: best / median (n) | "
          f"strikes | pressed push: best / median (n) | exponent | hit / push best | "
          f"hit / push median | hit / pressed push best |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    prev: dict[str, float] = {}
    prev_x = None
    for x in xs:
        cells = [f"{x:g}"]
        stats: dict[str, tuple[float, float]] = {}
        for label, pick in (("impact", None), ("push", None), ("pressed", True)):
            case = "impact" if label == "impact" else "push"
            group = by.get((case, x), [])
            if pick:
                group = [r for r in group if _pressed(root, r)]
            v = [float(r["velocity"]) for r in group]
            if not v:
                cells += ["", ""] if label != "push" else ["", ""]
                continue
            best, med = max(v), statistics.median(v)
            stats[label] = (best, med)
            cells.append(f"{best:.4f} / {med:.4f} ({len(v)})")
            if label == "push":
                strikes = sum(not _pressed(root, r) for r in group)
                cells.append(str(strikes))
            else:
                if label in prev and prev_x is not None and x != prev_x:
                    cells.append(f"{math.log(best / prev[label]) / math.log(x / prev_x):.3f}")
                else:
                    cells.append("")
                prev[label] = best
        for a, b, i in (("impact", "push", 0), ("impact", "push", 1), ("impact", "pressed", 0)):
            if a in stats and b in stats:
                cells.append(f"{stats[a][i] / stats[b][i]:.2f}")
            else:
                cells.append("")
        prev_x = x
        print("| " + " | ".join(cells) + " |")


def rescale_check(root: Path, rows: list[dict], *, pressed_only: bool) -> None:
    title = "pressed pushes only" if pressed_only else "every cell"
    print(f"\nbudget rescaling check ({title}):")
    print("| case | alpha | sweep best (m/s) | previous best rescaled (m/s) | sweep >= bound |")
    print("|---|---:|---:|---:|---|")
    cases = ["push"] if pressed_only else sorted({r["case"] for r in rows})
    for case in cases:
        best: dict[float, dict] = {}
        for r in rows:
            if r["case"] != case or (pressed_only and not _pressed(root, r)):
                continue
            a = float(r["alpha"])
            if a not in best or float(r["velocity"]) > float(best[a]["velocity"]):
                best[a] = r
        prev = None
        for a in sorted(best):
            v = float(best[a]["velocity"])
            bound, ok = "", ""
            if prev is not None:
                plan = load_plan(root / prev["run_dir"] / "plan.yaml").scaled_to_budget(a)
                m = kick_motion(plan)
                valid = m["takeoff"] and (case != "push" or m["max_dphi1"] < 0.0)
                if not valid:
                    bound, ok = "(not a valid kick)", "-"
                else:
                    note = ""
                    if pressed_only and not m["contact_throughout"]:
                        note = " (breaks contact)"
                    bound = f"{m['takeoff_velocity']:.4f}{note}"
                    ok = "yes" if v >= m["takeoff_velocity"] else "**no**"
            print(f"| {case} | {a:g} | {v:.4f} | {bound} | {ok} |")
            prev = best[a]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", type=Path, help="a kick sweep folder")
    args = p.parse_args(argv)
    keys = grid_keys_of(args.sweep)
    if keys is None:
        raise SystemExit(f"sweep_check: {args.sweep}: not a kick sweep folder")
    rows = [r for r in read_table(args.sweep / "results.csv") if r["velocity"]]
    if not rows:
        raise SystemExit(f"sweep_check: {args.sweep}: no finished cell")
    x_key = _x_key(rows, list(keys))
    summary_table(args.sweep, rows, x_key)
    if x_key == "alpha":
        rescale_check(args.sweep, rows, pressed_only=False)
        if any(r["case"] == "push" for r in rows):
            rescale_check(args.sweep, rows, pressed_only=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
