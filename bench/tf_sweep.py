#!/usr/bin/env python3
"""Best velocity of each case against the upper bound of t_f (the bound decides the optimum).

For each upper bound, the DE runs with the given preset (default quick: N 40, L 100, C 0.5,
J == alpha exactly) over a few seeds, t_f drawn in [0.02, bound] s; the best of each run is
re-checked at tight tolerance. Horizon 0.2 s throughout.

    .venv/bin/python bench/tf_sweep.py [--bounds 0.06,0.08,0.1,0.12,0.15] [--seeds 1-3]
        [--cases impact,push] [--preset quick] [--csv results/tf_sweep.csv] [--png results/tf_sweep.png]

    # the table and the plot again from a saved CSV, without running anything:
    .venv/bin/python bench/tf_sweep.py --from-csv results/tf_sweep.csv [--png results/tf_sweep.png]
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
from rows_csv import write_rows  # noqa: E402  (bench/, the script's folder)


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
    ap.add_argument("--png", type=Path, default=None, help="plot best and median v against the bound")
    ap.add_argument("--from-csv", type=Path, default=None, help="table (and --png) from a saved CSV")
    args = ap.parse_args()
    if args.from_csv:
        rows = read_csv(args.from_csv)
        print_table(rows, sorted({r["case"] for r in rows}, key=["impact", "push"].index))
        if args.png:
            plot(rows, args.png)
        return 0
    base = load_preset(args.preset, find_config_file())
    rows = []
    for case in args.cases.split(","):
        for bound in [float(b) for b in args.bounds.split(",")]:
            s = base.replace(t_f_range_s=(0.02, bound))
            for seed in args.seeds:
                o = run_optimize(case, s, seed=seed, workers=args.workers)
                turns = o.summary.get("motion", {}).get("ankle_turns")
                rows.append(dict(case=case, t_f_max=bound, seed=seed, velocity=o.velocity, J=o.J,
                                 t_f=o.summary["t_f"], takeoff_time=o.summary["takeoff_time"],
                                 recheck=o.summary["recheck_passed"], wall_s=o.wall_time_s,
                                 ankle_turns=turns))
                print(f"{case:6s} t_f <= {bound:.3f} s seed {seed}: v {o.velocity:.4f} m/s  J {o.J:.4f}  "
                      f"t_f {o.summary['t_f']:.4f}  take-off {o.summary['takeoff_time']:.4f} s  "
                      f"turns {turns if turns is None else format(turns, '+.2f')}  "
                      f"{o.wall_time_s:.1f} s", flush=True)
    print(f"\npreset {args.preset} (N {base.population_size}, L {base.generations}, C {base.crossover_rate}, "
          f"exact budget {base.exact_budget}), seeds {args.seeds[0]}-{args.seeds[-1]}")
    print_table(rows, args.cases.split(","))
    if args.csv:
        write_rows(args.csv, rows)
    if args.png:
        plot(rows, args.png)
    return 0


def read_csv(path: Path) -> list[dict]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in ("t_f_max", "velocity", "J", "t_f", "takeoff_time", "wall_s"):
            r[k] = float(r[k])
        r["seed"] = int(r["seed"])
    return rows


def groups(rows: list[dict], case: str):
    for bound in sorted({r["t_f_max"] for r in rows}):
        rs = [r for r in rows if r["case"] == case and r["t_f_max"] == bound]
        if rs:
            yield bound, rs


def print_table(rows: list[dict], cases: list[str]) -> None:
    print("| case | t_f upper bound (s) | best v (m/s) | median v | min v | t_f of the best (s) | "
          "take-off t of the best (s) | seeds |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for case in cases:
        for bound, rs in groups(rows, case):
            b = max(rs, key=lambda r: r["velocity"])
            vs = [r["velocity"] for r in rs]
            print(f"| {case} | {bound:.3f} | {b['velocity']:.4f} | {statistics.median(vs):.4f} | "
                  f"{min(vs):.4f} | {b['t_f']:.4f} | {b['takeoff_time']:.4f} | {len(rs)} |")


def plot(rows: list[dict], png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in rows}, key=["impact", "push"].index)
    fig, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases):
        g = list(groups(rows, case))
        b = [x for x, _ in g]
        ax.plot(b, [max(r["velocity"] for r in rs) for _, rs in g], "o-", label="best of the seeds")
        ax.plot(b, [statistics.median(r["velocity"] for r in rs) for _, rs in g], "s--", label="median")
        for _, rs in g:
            ax.plot([r["t_f_max"] for r in rs], [r["velocity"] for r in rs], "k.", ms=3)
        ax.axvline(0.1, color="grey", lw=0.8, ls=":", label="paper preset bound 0.1 s")
        ax.set_title(f"{'Case 1 (impact)' if case == 'impact' else 'Case 2 (push)'}, J = alpha")
        ax.set_xlabel("upper bound of t_f (s)")
        ax.set_ylabel("take-off velocity (m/s)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


if __name__ == "__main__":
    raise SystemExit(main())
