#!/usr/bin/env python3
"""The paper's DE against standard optimisers at equal J and equal number of simulations.

Every method meets the budget exactly (J == alpha by rescaling, bench/other_optimizers.py) and is
stopped after the same number of kick simulations. Methods:

* ``de-paper``    the paper's DE (best/1/bin, F 0.6, C 0.9) in exact-budget mode;
* ``de-c05``      the same with C = 0.5 (the quick preset's choice);
* ``cma``         CMA-ES with IPOP restarts (the ``cma`` package);
* ``scipy-de``    scipy.optimize.differential_evolution (its defaults, no polishing);
* ``de-paper-tol`` reference row, not at equal J: the paper's DE with its tolerance scheme
  (J up to alpha + beta), N and L as de-paper; it simulates only the individuals within
  the tolerance, so fewer kicks.

    .venv/bin/python bench/compare_optimizers.py --cases impact,push --seeds 1-5 \\
        --budget 9060 --population 60 [--alpha 0.12] [--csv results/compare.csv]

Prints one line per run and a table per case (median, min, max of the best velocity; a run
whose best fails the tight re-check counts as 0). The tables again from a saved CSV:

    .venv/bin/python bench/compare_optimizers.py --from-csv results/compare_9060.csv
"""
from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from other_optimizers import run_method  # noqa: E402  (bench/)
from kick_ros.core.de import optimize  # noqa: E402
from kick_ros.core.design import find_config_file, load_preset  # noqa: E402
from kick_ros.core.evaluator import KickEvaluator  # noqa: E402
from kick_ros.core.recheck import recheck_candidates  # noqa: E402
from rows_csv import write_rows  # noqa: E402  (bench/, the script's folder)

ALL = ("de-paper", "de-c05", "cma", "scipy-de", "de-paper-tol")


def seeds_arg(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def run_one(method: str, case: str, seed: int, budget: int, N: int, alpha: float, workers: int):
    s = load_preset("paper", find_config_file()).replace(alpha=alpha)
    ev = KickEvaluator(h=s.harmonics, horizon=s.horizon_s, workers=workers,
                       stop_when_dphi1_positive=case == "push")
    t0 = time.perf_counter()
    if method == "de-paper-tol":
        L = budget // N - 1
        r = optimize(ev, s.replace(population_size=N, generations=L), case=case, seed=seed)
        return dict(x=r.x, velocity=r.velocity if r.valid else math.nan, J=r.J, takeoff_time=r.takeoff_time,
                    n=r.n_simulations, wall=time.perf_counter() - t0)
    m = {"de-paper": "de", "de-c05": "de"}.get(method, method)
    if method == "de-c05":
        s = s.replace(crossover_rate=0.5)
    r = run_method(m, ev, s, case=case, seed=seed, max_simulations=budget, population_size=N if m != "cma" else None)
    return dict(x=r.x, velocity=r.velocity, J=r.J, takeoff_time=r.takeoff_time, n=r.n_simulations,
                wall=r.wall_time_s)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="impact,push")
    ap.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1-5"))
    ap.add_argument("--budget", type=int, default=9060, help="kick simulations per run")
    ap.add_argument("--population", type=int, default=60, help="N of the DE variants and scipy")
    ap.add_argument("--alpha", type=float, default=0.12, help="J of every candidate (N^2 m^2 s)")
    ap.add_argument("--methods", default=",".join(ALL))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--from-csv", type=Path, default=None, help="print the tables of a saved CSV")
    args = ap.parse_args()
    if args.from_csv:
        with args.from_csv.open() as fh:
            rows = list(csv.DictReader(fh))
        for r in rows:
            r.update(seed=int(r["seed"]), velocity=float(r["velocity"]), J=float(r["J"]),
                     simulations=int(r["simulations"]), wall_s=float(r["wall_s"]), recheck=r["recheck"] == "True")
        cases = list(dict.fromkeys(r["case"] for r in rows))
        methods = list(dict.fromkeys(r["method"] for r in rows))
        seeds = sorted({r["seed"] for r in rows})
        sims = max(r["simulations"] for r in rows)
        J = min(r["J"] for r in rows)
        tables(rows, cases, methods, seeds, sims, J)
        return 0
    rows = []
    for case in args.cases.split(","):
        for method in args.methods.split(","):
            for seed in args.seeds:
                r = run_one(method, case, seed, args.budget, args.population, args.alpha, args.workers)
                # the best must survive the tight re-check
                chk = recheck_candidates(r["x"][None, :], [r["velocity"]], [r["takeoff_time"]],
                                         case=case, h=10)[0] if math.isfinite(r["velocity"]) else None
                ok = chk is not None and chk.survived
                rows.append(dict(case=case, method=method, seed=seed, velocity=r["velocity"], J=r["J"],
                                 t_f=float(r["x"][30]), takeoff_time=r["takeoff_time"],
                                 simulations=r["n"], wall_s=r["wall"], recheck=ok))
                print(f"{case:6s} {method:12s} seed {seed:2d}: v {r['velocity']:.4f} m/s  J {r['J']:.4f}  "
                      f"t_f {r['x'][30]:.4f}  sims {r['n']:6d}  {r['wall']:6.1f} s  recheck "
                      f"{'ok' if ok else 'FAILED'}", flush=True)
    print()
    tables(rows, args.cases.split(","), args.methods.split(","), args.seeds, args.budget, args.alpha)
    if args.csv:
        write_rows(args.csv, rows)
    return 0


def tables(rows: list[dict], cases: list[str], methods: list[str], seeds: list[int], budget: int,
           alpha: float) -> None:
    for case in cases:
        print(f"\n{case}: budget {budget} simulations, J = {alpha:g} (de-paper-tol: J <= alpha + beta), "
              f"seeds {seeds[0]}-{seeds[-1]}")
        print("| method | median v (m/s) | min | max | J | simulations | median wall (s) |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for method in methods:
            rs = [r for r in rows if r["case"] == case and r["method"] == method]
            if not rs:
                continue
            v = [r["velocity"] if r["recheck"] else 0.0 for r in rs]
            J = [r["J"] for r in rs]
            print(f"| {method} | {statistics.median(v):.4f} | {min(v):.4f} | {max(v):.4f} | "
                  f"{min(J):.4f}-{max(J):.4f} | {int(statistics.median(r['simulations'] for r in rs))} | "
                  f"{statistics.median(r['wall_s'] for r in rs):.1f} |")


if __name__ == "__main__":
    raise SystemExit(main())
