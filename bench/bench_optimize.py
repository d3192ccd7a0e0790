#!/usr/bin/env python3
"""Optimiser benchmarks and the paper-reproduction table.

``table``: collect ``kick optimize`` run folders (bench/run_paper.sh writes them) into the
reproduction table of docs/optimizer.md, beside the paper's numbers; ``--save`` copies the
best plan of each case to results/paper_case{1,2}_best.yaml.

    .venv/bin/python bench/bench_optimize.py table results/paper [--save]

``seeds``: one preset (with --set overrides) over many seeds, the spread of the best velocity
(how the quick preset was chosen).

    .venv/bin/python bench/bench_optimize.py seeds --case impact --preset quick --seeds 1-48
        [--set crossover_rate=0.9 ...] [--threshold 1.2]

``plot``: convergence of every run (best velocity and feasible fraction per generation) of
each case, to results/paper_convergence.png.

    .venv/bin/python bench/bench_optimize.py plot results/paper [--png results/paper_convergence.png]

``speed``: one paper-scale run per case (kick optimize's code path, both cores), its wall time
and kicks/s, then the plain scipy ``solve_ivp`` baseline (bench/reference.py) on a random
subset of the kicks that run simulated, side by side with the fast core on the same subset
(one thread each), and the whole run's estimated time with the baseline.

    .venv/bin/python bench/bench_optimize.py speed [--seed 1] [--subset 40] [--cases impact,push]
        [--set exact_budget=true --set crossover_rate=0.5]   # every trial simulated: 40,200 kicks

A benchmark, not a test: the numbers depend on the machine and its load (other engineers
share this one), which is printed.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kick_ros.core.design import find_config_file, load_preset  # noqa: E402
from kick_ros.core.evaluator import KickEvaluator  # noqa: E402
from kick_ros.core.optimize_run import run_optimize  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from reference import reference_simulate  # noqa: E402  (bench/)
from kick_ros.core.simulate import evaluate_batch, plan_from_design  # noqa: E402

PAPER = {"case1": dict(case="impact", v=1.544, t=0.0874, gy=0.63),
         "case2": dict(case="push", v=0.436, t=0.0659, gy=0.51)}


def load_runs(folder: Path) -> list[dict]:
    runs = []
    for res in sorted(folder.glob("seed*/result.json"), key=lambda p: int(p.parent.name[4:])):
        doc = json.loads(res.read_text())
        doc["folder"] = str(res.parent)
        doc["process_wall_s"] = None
        runs.append(doc)
    wall = folder.parent / "runs.log"
    if wall.exists():
        times = {}
        for line in wall.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 7 and parts[0] == folder.name:
                times[int(parts[2])] = float(parts[6])
        for r in runs:
            r["process_wall_s"] = times.get(r["seed"])
    return runs


def fmt(v, spec=".4f"):
    return "-" if v is None else format(v, spec)


def table(root: Path, save: bool) -> int:
    best = {}
    for key in ("case1", "case2"):
        runs = load_runs(root / key)
        if not runs:
            print(f"{root / key}: no runs")
            continue
        p = PAPER[key]
        print(f"\n### {key.replace('case', 'Case ')} ({p['case']}), paper preset, {len(runs)} seeds\n")
        print("| seed | take-off velocity (m/s) | take-off t (s) | G_y(0.2 s) (m) | J | ankle turn "
              "dtheta_1/2pi | dphi_1 (rad) | contact from (s) | toe on wall throughout | sims | "
              "run wall (s) | process wall (s) |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|")
        for r in runs:
            m = r["motion"]
            print(f"| {r['seed']} | {fmt(r['velocity'])} | {fmt(r['takeoff_time'])} | "
                  f"{fmt(r['G_y_at_0_2'], '.3f')} | {r['J']:.4f} | {fmt(m.get('ankle_turns'), '+.3f')} | "
                  f"{fmt(m.get('phi1_change'), '+.2f')} | {fmt(m.get('contact_start'), '.4f')} | "
                  f"{'yes' if m.get('contact_throughout') else 'no'} | {r['n_simulations']} | "
                  f"{r['wall_time_s']:.1f} | {fmt(r['process_wall_s'], '.1f')} |")
        vs = [r["velocity"] or 0.0 for r in runs]
        b = max(runs, key=lambda r: r["velocity"] or 0.0)
        med = statistics.median(vs)
        walls = [r["wall_time_s"] for r in runs]
        print(f"\nbest {b['velocity']:.4f} m/s (seed {b['seed']}, J {b['J']:.4f}, take-off "
              f"{b['takeoff_time']:.4f} s, G_y(0.2) {b['G_y_at_0_2']:.3f} m); median {med:.4f}; "
              f"min {min(vs):.4f}; paper {p['v']} m/s at {p['t']} s, G_y {p['gy']} m")
        print(f"run wall time: median {statistics.median(walls):.1f} s, max {max(walls):.1f} s; "
              f"kicks/s median {statistics.median(r['kicks_per_second'] for r in runs):.0f}")
        print(f"command: {b['command']}")
        best[key] = b
        if save:
            dst = ROOT / "results" / f"paper_{key}_best.yaml"
            shutil.copyfile(Path(b["folder"]) / "plan.yaml", dst)
            load_plan(dst)
            print(f"saved {dst.relative_to(ROOT)}")
    if "case1" in best and "case2" in best:
        print(f"\nratio Case 1 / Case 2 (best): {best['case1']['velocity'] / best['case2']['velocity']:.2f} "
              f"(paper {1.544 / 0.436:.2f})")
    return 0


def seeds_arg(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def parse_overrides(overrides: list[str]) -> dict:
    import yaml

    changes = {}
    for item in overrides:
        k, _, v = item.partition("=")
        val = yaml.safe_load(v)
        changes[k] = tuple(val) if isinstance(val, list) else val
    return changes


def seeds(case: str, preset: str, seed_list: list[int], overrides: list[str], threshold: float,
          workers: int) -> int:
    changes = parse_overrides(overrides)
    s = load_preset(preset, find_config_file()).replace(**changes)
    vs, walls = [], []
    for sd in seed_list:
        o = run_optimize(case, s, seed=sd, workers=workers)
        v = o.velocity if math.isfinite(o.velocity) else 0.0
        vs.append(v)
        walls.append(o.wall_time_s)
        print(f"  seed {sd}: v {v:.4f} m/s  J {o.J:.4f}  t_f {o.summary['t_f']:.4f}  take-off "
              f"{o.summary['takeoff_time'] or math.nan:.4f} s  sims {o.result.n_simulations}  "
              f"{o.wall_time_s:.1f} s", flush=True)
    print(f"{case}, preset {preset} {changes or ''}: N {s.population_size}, L {s.generations}, "
          f"C {s.crossover_rate}, exact budget {s.exact_budget}; seeds {seed_list[0]}-{seed_list[-1]}: "
          f">= {threshold} m/s in {sum(v >= threshold for v in vs)}/{len(vs)}; median "
          f"{statistics.median(vs):.4f}, min {min(vs):.4f}, max {max(vs):.4f} m/s; wall median "
          f"{statistics.median(walls):.1f} s, max {max(walls):.1f} s")
    return 0


def plot(root: Path, png: Path) -> int:
    import csv

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for col, key in enumerate(("case1", "case2")):
        p = PAPER[key]
        for hist in sorted((root / key).glob("seed*/history.csv")):
            with hist.open() as fh:
                rows = list(csv.DictReader(fh))
            g = [int(r["generation"]) for r in rows]
            axes[0, col].plot(g, [float(r["best_velocity"]) for r in rows], lw=0.9,
                              label=hist.parent.name)
            axes[1, col].plot(g, [float(r["feasible_fraction"]) for r in rows], lw=0.9)
        axes[0, col].axhline(p["v"], color="k", ls="--", lw=1, label=f"paper {p['v']} m/s")
        axes[0, col].set_title(f"{key.replace('case', 'Case ')} ({p['case']}), paper preset")
        axes[0, col].set_ylabel("best take-off velocity (m/s)")
        axes[1, col].set_ylabel("feasible fraction |J - alpha| <= beta(n)")
        axes[1, col].set_xlabel("generation n")
        axes[0, col].legend(fontsize=6, ncol=3)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")
    return 0


def speed(seed: int, subset: int, cases: list[str], workers: int, overrides: list[str]) -> int:
    print(f"load average before: {os.getloadavg()}")
    changes = parse_overrides(overrides)
    s = load_preset("paper", find_config_file()).replace(**changes)
    print(f"paper preset {changes or ''}: N {s.population_size}, L {s.generations}, C {s.crossover_rate}, "
          f"exact budget {s.exact_budget}")
    rng = np.random.default_rng(12345)
    for case in cases:
        seen: list[np.ndarray] = []

        class Recording(KickEvaluator):
            def __call__(self, X):
                seen.append(np.array(X))
                return super().__call__(X)

        ev = Recording(h=s.harmonics, horizon=s.horizon_s, workers=workers,
                       stop_when_dphi1_positive=case == "push")
        o = run_optimize(case, s, seed=seed, workers=workers, evaluator=ev)
        X = np.concatenate(seen)
        print(f"\n{case}: paper preset, seed {seed}, {workers} workers: run {o.wall_time_s:.2f} s wall "
              f"(DE {o.de_time_s:.2f} s, simulating {ev.seconds:.2f} s), {X.shape[0]} kicks, "
              f"{X.shape[0] / ev.seconds:.0f} kicks/s; best {o.velocity:.4f} m/s, J {o.J:.4f}")
        pick = X[rng.choice(X.shape[0], size=min(subset, X.shape[0]), replace=False)]
        t0 = time.perf_counter()
        fast = evaluate_batch(pick, h=s.harmonics, horizon=s.horizon_s, workers=1)
        t_fast = time.perf_counter() - t0
        t0 = time.perf_counter()
        ref_v = []
        for x in pick:
            ref_v.append(reference_simulate(plan_from_design(x, s.harmonics), horizon=s.horizon_s,
                                            rtol=1e-8).takeoff_velocity)
        t_ref = time.perf_counter() - t0
        both = [(a, b) for a, b, ok in zip(fast.takeoff_velocity, ref_v, fast.takeoff) if ok and b is not None]
        rel = [abs(a - b) / abs(b) for a, b in both if b != 0.0]
        agree = sum(1 for a, b, ok in zip(fast.takeoff_velocity, ref_v, fast.takeoff)
                    if (ok and b is not None) or (not ok and b is None))
        k_fast, k_ref = pick.shape[0] / t_fast, pick.shape[0] / t_ref
        print(f"  subset of {pick.shape[0]} kicks from that run, one thread each, no early stop:")
        print(f"    fast core  {k_fast:9.1f} kicks/s")
        print(f"    scipy RK45 {k_ref:9.2f} kicks/s  (rtol 1e-8, contact events)")
        print(f"    ratio      {k_fast / k_ref:9.0f} x")
        print(f"    take-off found by both or neither: {agree}/{pick.shape[0]}; velocity rel. diff "
              f"median {statistics.median(rel) if rel else math.nan:.1e}, max {max(rel) if rel else math.nan:.1e}")
        est = X.shape[0] / k_ref
        print(f"  whole run with the scipy baseline (estimated from the subset): {est:.0f} s on one core, "
              f"{est / 2:.0f} s on two if it parallelised perfectly; measured fast run {o.wall_time_s:.2f} s "
              f"-> {est / 2 / o.wall_time_s:.0f} x (two cores each)")
    print(f"\nload average after: {os.getloadavg()}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("table")
    t.add_argument("root", type=Path)
    t.add_argument("--save", action="store_true")
    se = sub.add_parser("seeds")
    se.add_argument("--case", default="impact")
    se.add_argument("--preset", default="quick")
    se.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1-16"))
    se.add_argument("--set", dest="overrides", action="append", default=[])
    se.add_argument("--threshold", type=float, default=1.2)
    se.add_argument("--workers", type=int, default=2)
    pl = sub.add_parser("plot")
    pl.add_argument("root", type=Path)
    pl.add_argument("--png", type=Path, default=ROOT / "results" / "paper_convergence.png")
    sp = sub.add_parser("speed")
    sp.add_argument("--seed", type=int, default=1)
    sp.add_argument("--subset", type=int, default=40)
    sp.add_argument("--cases", default="impact,push")
    sp.add_argument("--workers", type=int, default=2)
    sp.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    if args.cmd == "table":
        return table(args.root, args.save)
    if args.cmd == "seeds":
        return seeds(args.case, args.preset, args.seeds, args.overrides, args.threshold, args.workers)
    if args.cmd == "plot":
        return plot(args.root, args.png)
    return speed(args.seed, args.subset, args.cases.split(","), args.workers, args.overrides)


if __name__ == "__main__":
    raise SystemExit(main())
