#!/usr/bin/env python3
"""Best velocity of each case against the upper bound of t_f (the bound decides the optimum).

For each upper bound, the DE runs with the given preset (default quick: N 40, L 100, C 0.5,
J == alpha exactly) over a few seeds, t_f drawn in [0.02, bound] s; the best of each run is
re-checked at tight tolerance. Horizon 0.2 s throughout.

    .venv/bin/python bench/tf_sweep.py [--bounds 0.06,0.08,0.1,0.12,0.15] [--seeds 1-3]
        [--cases impact,push] [--preset quick] [--csv results/tf_sweep.csv]
"""
from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kick_ros.core.design import find_config_file, load_preset  # noqa: E402
from kick_ros.core.optimize_run import run_optimize  # noqa: E402


def seeds_arg(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bounds", default="0.06,0.08,0.1,0.12,0.15")
    ap.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1-3"))
    ap.add_argument("--cases", default="impact,push")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--csv", type=Path, default=None)
    args = ap.parse_args()
    base = load_preset(args.preset, find_config_file())
    rows = []
    for case in args.cases.split(","):
        for bound in [float(b) for b in args.bounds.split(",")]:
            s = base.replace(t_f_range_s=(0.02, bound))
            for seed in args.seeds:
                o = run_optimize(case, s, seed=seed, workers=args.workers)
                rows.append(dict(case=case, t_f_max=bound, seed=seed, velocity=o.velocity, J=o.J,
                                 t_f=o.summary["t_f"], takeoff_time=o.summary["takeoff_time"],
                                 recheck=o.summary["recheck_passed"], wall_s=o.wall_time_s))
                print(f"{case:6s} t_f <= {bound:.3f} s seed {seed}: v {o.velocity:.4f} m/s  J {o.J:.4f}  "
                      f"t_f {o.summary['t_f']:.4f}  take-off {o.summary['takeoff_time']:.4f} s  "
                      f"{o.wall_time_s:.1f} s", flush=True)
    print(f"\npreset {args.preset} (N {base.population_size}, L {base.generations}, C {base.crossover_rate}, "
          f"exact budget {base.exact_budget}), seeds {args.seeds[0]}-{args.seeds[-1]}")
    print("| case | t_f upper bound (s) | best v (m/s) | median v | t_f of the best (s) | take-off t (s) |")
    print("|---|---:|---:|---:|---:|---:|")
    for case in args.cases.split(","):
        for bound in sorted({r["t_f_max"] for r in rows}):
            rs = [r for r in rows if r["case"] == case and r["t_f_max"] == bound]
            if not rs:
                continue
            b = max(rs, key=lambda r: r["velocity"])
            print(f"| {case} | {bound:.3f} | {b['velocity']:.4f} | "
                  f"{statistics.median(r['velocity'] for r in rs):.4f} | {b['t_f']:.4f} | {b['takeoff_time']:.4f} |")
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with args.csv.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"\nwrote {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
