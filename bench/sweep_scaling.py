#!/usr/bin/env python3
"""Scaling of ``kick sweep`` and of one run's population on Dask, and a model for N workers.

Sub-commands (each prints a summary; ``--out FILE.json`` keeps the numbers):

* ``overhead``: the per-task cost of a LocalCluster of worker processes: the round trip of
  one tiny task (submitted and gathered one at a time), the cost per task in a burst, and a
  chunk of K kicks on the cluster against the same K kicks in this process.
* ``sweep``: the same SPEC (default: 40 quick cells, 2 cases x 20 seeds) with 1 worker
  process and with 2, each in a fresh LocalCluster and a fresh folder: wall time, the sum of
  the cells' own wall times, speed-up, and the overhead per cell
  (``(wall - cell work / N) / cells``).
* ``population``: one run (default: paper preset, Case 1, seed 1) in this process with
  numba threads against the same run with its population on a LocalCluster of worker
  processes; checks the two give the same velocity and prints the per-generation overhead.
* ``cli``: the same run as two ``kick optimize`` processes, ``--workers N`` against
  ``--scheduler local --workers N``: each process's wall clock and whether the two wrote
  byte-identical plan.yaml and history.csv.
* ``model``: from the JSON files of the three above, T(N) = serial + work / N +
  overhead x tasks, and the projection to 64 workers.

Run it under ``nice -n 19`` on a shared machine and state ``uptime`` beside the figures.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _uptime() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def _cluster(n: int):
    import distributed

    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=50)
    return cluster, distributed.Client(cluster)


def _noop(x):
    return x


def cmd_overhead(args) -> dict:
    from kick_ros.core.plan_budget import scale_to_budget
    from kick_ros.core.design import PRESETS, sample_population
    from kick_ros.core.simulate import evaluate_batch
    from kick_ros.sweep.population import _evaluate_with
    from kick_ros.core.params import RobotParams

    cluster, client = _cluster(args.workers)
    try:
        client.submit(_noop, 0, pure=False).result()
        small = np.zeros((8, 34))
        t = []
        for _ in range(args.tasks):
            t0 = time.perf_counter()
            client.submit(_noop, small, pure=False).result()
            t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, small, pure=False) for _ in range(args.tasks)])
        burst = (time.perf_counter() - t0) / args.tasks
        # K kicks in one task against the same K kicks here, one thread each (kicks at
        # J == alpha, as the quick preset's DE simulates them)
        X = scale_to_budget(sample_population(PRESETS["quick"], args.kicks, np.random.default_rng(1)),
                            h=10, alpha=0.12)
        kw = dict(h=10, horizon=0.2, workers=1)
        params = RobotParams()
        evaluate_batch(X[:2], params=params, **kw)
        client.submit(_evaluate_with, X[:2], params, kw, pure=False).result()
        local, remote = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            evaluate_batch(X, params=params, **kw)
            local.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            client.submit(_evaluate_with, X, params, kw, pure=False).result()
            remote.append(time.perf_counter() - t0)
    finally:
        client.close()
        cluster.close()
    out = {"workers": args.workers, "tasks": args.tasks, "roundtrip_median_s": statistics.median(t),
           "roundtrip_p90_s": float(np.percentile(t, 90)), "burst_per_task_s": burst,
           "kicks": args.kicks, "chunk_local_s": min(local), "chunk_remote_s": min(remote),
           "chunk_overhead_s": min(remote) - min(local), "kick_s": min(local) / args.kicks,
           "load": _uptime()}
    print(f"load {out['load']}; LocalCluster of {args.workers} worker processes")
    print(f"tiny task round trip: median {out['roundtrip_median_s'] * 1e3:.2f} ms, "
          f"p90 {out['roundtrip_p90_s'] * 1e3:.2f} ms ({args.tasks} tasks one at a time)")
    print(f"tiny tasks in a burst of {args.tasks}: {burst * 1e3:.2f} ms per task")
    print(f"{args.kicks} kicks: here {min(local) * 1e3:.1f} ms, in one task "
          f"{min(remote) * 1e3:.1f} ms: overhead {out['chunk_overhead_s'] * 1e3:.2f} ms per task; "
          f"kick {out['kick_s'] * 1e3:.3f} ms")
    least = math.ceil(max(out["chunk_overhead_s"], out["roundtrip_median_s"]) / (0.1 * out["kick_s"]))
    print(f"chunk for <= 10 % overhead: >= {least} kicks per task")
    return out


def _quick_spec(path: Path, seeds: int, cases: list[str]) -> Path:
    import yaml

    path.write_text(yaml.safe_dump({"grid": {"case": cases,
                                             "seed": list(range(1, seeds + 1))},
                                    "fixed": {"preset": "quick", "exact_budget": True}}))
    return path


def cmd_sweep(args) -> dict:
    from kick_ros.sweep.runner import run_sweep
    from kick_ros.sweep.spec import load_spec
    from kick_ros.sweep.store import SweepStore, read_table

    tmp = Path(tempfile.mkdtemp(prefix="sweep_scaling_"))
    spec_path = Path(args.spec) if args.spec else _quick_spec(tmp / "spec.yaml", args.seeds,
                                                                 args.cases.split(","))
    spec = load_spec(spec_path)
    out: dict = {"cells": len(spec.cells), "spec": str(spec_path), "load_before": _uptime(),
                 "runs": {}}
    rows_by_n = {}
    for n in args.workers:
        folder = tmp / f"w{n}"
        t0 = time.perf_counter()
        cluster, client = _cluster(n)
        t_start = time.perf_counter() - t0
        try:
            rep = run_sweep(spec, folder, client=client)
        finally:
            client.close()
            cluster.close()
        wall = time.perf_counter() - t0
        rows = read_table(folder / "results.csv")
        rows_by_n[n] = rows
        work = sum(float(r["wall_s"]) for r in rows)
        # the client rebuilds results.csv from every finished folder after each cell
        t1 = time.perf_counter()
        SweepStore(folder).write_table(spec)
        rebuild = time.perf_counter() - t1
        out["runs"][n] = {"wall_s": wall, "cluster_start_s": t_start, "sweep_s": rep.wall_s,
                          "cell_work_s": work, "failed": len(rep.failed),
                          "overhead_per_cell_s": (rep.wall_s - work / n) / len(rows),
                          "table_rebuild_s": rebuild}
        print(f"{n} worker(s): wall {wall:.1f} s (cluster start {t_start:.1f} s, sweep "
              f"{rep.wall_s:.1f} s), cell work {work:.1f} s, overhead per cell "
              f"{out['runs'][n]['overhead_per_cell_s']:.3f} s; one rebuild of the "
              f"{len(rows)}-row table {rebuild * 1e3:.1f} ms", flush=True)
    ns = sorted(out["runs"])
    if len(ns) >= 2:
        a, b = out["runs"][ns[0]], out["runs"][ns[-1]]
        out["speedup"] = a["wall_s"] / b["wall_s"]
        key = lambda rows: [(r["case"], r["seed"], r["velocity"]) for r in rows]
        out["same_results"] = key(rows_by_n[ns[0]]) == key(rows_by_n[ns[-1]])
        print(f"speed-up {ns[-1]} vs {ns[0]} workers: {out['speedup']:.2f} x; same velocities: "
              f"{out['same_results']}")
    out["load_after"] = _uptime()
    print(f"load before {out['load_before']}, after {out['load_after']}")
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def cmd_population(args) -> dict:
    from kick_ros.core.design import PRESETS
    from kick_ros.core.optimize_run import run_optimize
    from kick_ros.sweep.population import DaskKickEvaluator

    s = PRESETS[args.preset]
    if args.exact_budget:
        s = s.replace(exact_budget=True)
    if args.generations is not None:
        s = s.replace(generations=args.generations)
    out: dict = {"preset": s.name, "case": args.case, "seed": args.seed,
                 "workers": args.workers, "generations": s.generations, "exact_budget": s.exact_budget,
                 "load_before": _uptime()}
    t0 = time.perf_counter()
    local = run_optimize(args.case, s, seed=args.seed, workers=args.workers)
    out["threads_wall_s"] = time.perf_counter() - t0
    out["threads_de_s"] = local.de_time_s
    t0 = time.perf_counter()
    cluster, client = _cluster(args.workers)
    out["cluster_start_s"] = time.perf_counter() - t0
    try:
        ev = DaskKickEvaluator(client, h=s.harmonics, horizon=s.horizon_s, chunk=args.chunk,
                               stop_when_dphi1_positive=args.case == "push")
        t0 = time.perf_counter()
        remote = run_optimize(args.case, s, seed=args.seed, workers=args.workers, evaluator=ev)
        out["dask_wall_s"] = time.perf_counter() - t0
        out["dask_de_s"] = remote.de_time_s
        out["tasks"] = ev.n_tasks
        out["batches"] = ev.n_calls
    finally:
        client.close()
        cluster.close()
    out["kicks"] = local.result.n_simulations
    out["same_velocity"] = local.summary["velocity"] == remote.summary["velocity"]
    out["ratio_de"] = out["dask_de_s"] / out["threads_de_s"]
    out["overhead_per_task_s"] = (out["dask_de_s"] - out["threads_de_s"]) / out["tasks"]
    out["load_after"] = _uptime()
    print(f"{s.name} preset, {args.case}, seed {args.seed}, {out['kicks']} kicks, "
          f"{args.workers} workers; load {out['load_before']} -> {out['load_after']}")
    print(f"in-process threads: DE {out['threads_de_s']:.2f} s (run {out['threads_wall_s']:.2f} s)")
    print(f"LocalCluster:       DE {out['dask_de_s']:.2f} s (run {out['dask_wall_s']:.2f} s, "
          f"cluster start {out['cluster_start_s']:.1f} s), {out['tasks']} tasks in "
          f"{out['batches']} batches")
    print(f"ratio cluster / threads (DE): {out['ratio_de']:.2f}; extra per task "
          f"{out['overhead_per_task_s'] * 1e3:.2f} ms; same velocity: {out['same_velocity']}")
    return out


def cmd_cli(args) -> dict:
    """``kick optimize`` as a user runs it: one process with ``--workers N`` threads against
    one with ``--scheduler local --workers N``, wall clock of each process (import, cluster
    start and shut-down included), and whether the two wrote the same plan and history."""
    import subprocess

    kick = Path(sys.executable).with_name("kick")
    tmp = Path(tempfile.mkdtemp(prefix="sweep_scaling_cli_"))
    base = [str(kick), "optimize", "--case", args.case, "--preset", args.preset,
            "--seed", str(args.seed), "--workers", str(args.workers), "--progress", "none"]
    if args.exact_budget:
        base.append("--exact-budget")
    warm = base + ["--set", "generations=1"]
    if args.generations is not None:
        base += ["--set", f"generations={args.generations}"]
    runs = {"threads": [], "scheduler": ["--scheduler", "local"]}
    out: dict = {"preset": args.preset, "case": args.case, "seed": args.seed,
                 "workers": args.workers, "exact_budget": args.exact_budget,
                 "generations": args.generations, "load_before": _uptime(), "runs": {}}
    try:
        if args.warmup:  # both paths once (imports, compiled-kernel caches, worker spawn)
            for name, extra in runs.items():
                subprocess.run(warm + ["--out", str(tmp / f"warm_{name}")] + extra,
                               capture_output=True, check=False)
        for name, extra in runs.items():
            cmd = base + ["--out", str(tmp / name)] + extra
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise SystemExit(f"sweep_scaling cli: {' '.join(cmd)} exited {proc.returncode}: "
                                 f"{proc.stderr.strip().splitlines()[-1:]}")
            res = json.loads((tmp / name / "result.json").read_text())
            out["runs"][name] = {"command": " ".join(["kick"] + cmd[1:]), "wall_s": wall,
                                 "de_s": res.get("de_time_s"), "velocity": res.get("velocity")}
            print(f"{name:9s}: process wall {wall:.2f} s, DE {res.get('de_time_s'):.2f} s, "
                  f"velocity {res.get('velocity')}", flush=True)
        same = all((tmp / "threads" / f).read_bytes() == (tmp / "scheduler" / f).read_bytes()
                   for f in ("plan.yaml", "history.csv"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    a, b = out["runs"]["threads"], out["runs"]["scheduler"]
    out["same_plan_and_history"] = same
    out["ratio_wall"] = b["wall_s"] / a["wall_s"]
    out["ratio_de"] = b["de_s"] / a["de_s"]
    out["load_after"] = _uptime()
    print(f"scheduler / threads: process wall {out['ratio_wall']:.2f}, DE {out['ratio_de']:.2f}; "
          f"plan.yaml and history.csv byte-identical: {same}")
    print(f"load before {out['load_before']}, after {out['load_after']}")
    return out


def cmd_model(args) -> dict:
    """T(N) for a sweep and for one run's population, from the measured overheads.

    The overheads are taken in units of one kick's time as measured beside them (a load slows
    kicks and overheads alike) and turned into seconds with ``--kick-s`` (default: the
    overhead file's own kick time). With ``--sweep`` / ``--population`` (JSON of those
    sub-commands) the cell time, cluster start and per-cell overhead are the measured ones,
    and the model's T(1), T(2) are printed beside the measured times."""
    from kick_ros.sweep.population import chunk_rows

    ov = json.loads(Path(args.overhead).read_text())
    kick_s = args.kick_s if args.kick_s is not None else ov["kick_s"]
    scale = kick_s / ov["kick_s"]
    o_task = ov["chunk_overhead_s"] * scale       # extra cost of one task on a worker, s
    c_sched = ov["burst_per_task_s"] * scale      # every task passes the one scheduler, s
    latency = ov["roundtrip_median_s"] * scale    # a generation waits for its last result, s
    out: dict = {"kick_s": kick_s, "task_overhead_s": o_task, "scheduler_per_task_s": c_sched,
                 "latency_s": latency, "overhead_load": ov.get("load")}

    # a sweep: C cells of cell_s each, on N one-thread workers
    cells, cell_s, start_s, o_cell = args.cells, args.cell_kicks * kick_s, args.serial_s, o_task
    row_s = 0.0  # the client's rebuild of results.csv, per row (after every cell: ~C^2 / 2 rows)
    measured_sweep = None
    if args.sweep is not None:
        sw = json.loads(Path(args.sweep).read_text())
        runs = {int(k): v for k, v in sw["runs"].items()}
        one = runs[min(runs)]
        cells = sw["cells"]
        cell_s = one["cell_work_s"] / cells
        start_s = statistics.mean(r["wall_s"] - r["sweep_s"] for r in runs.values())  # start + close
        o_cell = max(0.0, one["overhead_per_cell_s"])
        measured_sweep = {n: r["wall_s"] for n, r in runs.items()}
        row_s = min(r.get("table_rebuild_s", 0.0) for r in runs.values()) / cells
        out["sweep_load"] = [sw.get("load_before"), sw.get("load_after")]

    def t_sweep(n: int, c: int | None = None) -> float:
        c = cells if c is None else c
        client = c * c_sched + row_s * c * (c + 1) / 2  # serial: scheduler and the table
        return start_s + max(client, math.ceil(c / n) * (cell_s + o_cell))

    # one run's population: G generations of R rows, cut by chunk_rows' rule (or finer)
    gens, rows = args.generations, args.rows
    measured_pop = None
    if args.population is not None:
        po = json.loads(Path(args.population).read_text())
        gens = po["batches"]
        rows = po["kicks"] / po["batches"]
        o_pop = max(0.0, po["overhead_per_task_s"])  # measured in the run itself, s
        measured_pop = {"threads_de_s": po["threads_de_s"], "dask_de_s": po["dask_de_s"],
                        "workers": po.get("workers", 2), "kicks": po["kicks"]}
        kick_pop = po["threads_de_s"] * po.get("workers", 2) / po["kicks"]
        out["population_load"] = [po.get("load_before"), po.get("load_after")]
    else:
        kick_pop, o_pop = kick_s, o_task

    def t_pop(n: int, size: int | None) -> tuple[float, int]:
        r = max(1, round(rows))
        if size is None:
            size = chunk_rows(r, n, task_overhead_s=o_pop, kick_s=kick_pop)
        m = math.ceil(r / size)
        per_gen = latency + max(m * c_sched, math.ceil(m / n) * (size * kick_pop + o_pop))
        return gens * per_gen, m

    table = []
    for n in (1, 2, 4, 8, 16, 32, 64):
        ta, ma = t_pop(n, None)
        tb, mb = t_pop(n, max(1, math.ceil(round(rows) / (2 * n))))
        table.append({"N": n, "sweep_s": t_sweep(n), "pop_rule_s": ta, "pop_rule_tasks": ma,
                      "pop_2perworker_s": tb, "pop_2perworker_tasks": mb})
    # where a sweep of many cells stops scaling: the client's serial share reaches the work
    big = [{"cells": c, "N": n, "sweep_s": t_sweep(n, c), "ideal_s": start_s + c * cell_s / n}
           for c in (640, 6400) for n in (64, 640)]
    out["large_sweeps"] = big
    out.update({"cells": cells, "cell_s": cell_s, "cluster_start_s": start_s,
                "table_row_s": row_s,
                "overhead_per_cell_s": o_cell, "generations": gens, "rows": rows,
                "population_task_overhead_s": o_pop,
                "kick_pop_s": kick_pop, "table": table})
    print(f"from {args.overhead} (load {ov.get('load')}): task overhead {o_task * 1e3:.1f} ms, "
          f"scheduler {c_sched * 1e3:.2f} ms per task, round trip {latency * 1e3:.1f} ms; "
          f"kick {kick_s * 1e3:.3f} ms")
    print(f"sweep: {cells} cells of {cell_s:.2f} s, cluster start and close {start_s:.1f} s, overhead "
          f"{o_cell:.2f} s per cell; population: {gens} generations of {rows:.0f} rows, "
          f"kick {kick_pop * 1e3:.3f} ms a core, {o_pop * 1e3:.1f} ms extra a task")
    if measured_sweep:
        print("sweep measured vs model: " + ", ".join(
            f"N={n}: {w:.1f} s vs {t_sweep(n):.1f} s" for n, w in sorted(measured_sweep.items())))
        out["sweep_measured_s"] = measured_sweep
    if measured_pop:
        n = measured_pop["workers"]
        print(f"population measured vs model (N={n}, DE): {measured_pop['dask_de_s']:.2f} s vs "
              f"{t_pop(n, None)[0]:.2f} s (threads: {measured_pop['threads_de_s']:.2f} s)")
        out["population_measured"] = measured_pop
    print(f"client: scheduler {c_sched * 1e3:.2f} ms a task, table rebuild {row_s * 1e6:.0f} us a row; "
          + "; ".join(f"{b['cells']} cells on {b['N']} workers {b['sweep_s']:.0f} s (ideal "
                      f"{b['ideal_s']:.0f} s)" for b in big))
    print("| N | sweep (s) | population, chunk rule (s, tasks/gen) | population, 2 tasks a worker (s, tasks/gen) |")
    print("|---:|---:|---:|---:|")
    for r in table:
        print(f"| {r['N']} | {r['sweep_s']:.1f} | {r['pop_rule_s']:.1f} ({r['pop_rule_tasks']}) | "
              f"{r['pop_2perworker_s']:.1f} ({r['pop_2perworker_tasks']}) |")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=None, metavar="FILE.json")
    sub = p.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("overhead")
    o.add_argument("--workers", type=int, default=2)
    o.add_argument("--tasks", type=int, default=200)
    o.add_argument("--kicks", type=int, default=50)
    o.add_argument("--repeat", type=int, default=5)
    s = sub.add_parser("sweep")
    s.add_argument("--spec", default=None, help="SPEC file (default: 2 cases x --seeds seeds, quick)")
    s.add_argument("--seeds", type=int, default=20)
    s.add_argument("--cases", default="impact,push")
    s.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    s.add_argument("--keep", action="store_true", help="keep the sweep folders (printed)")
    q = sub.add_parser("population")
    q.add_argument("--preset", default="paper")
    q.add_argument("--case", default="impact")
    q.add_argument("--seed", type=int, default=1)
    q.add_argument("--workers", type=int, default=2)
    q.add_argument("--chunk", type=int, default=None)
    q.add_argument("--exact-budget", action="store_true")
    q.add_argument("--generations", type=int, default=None, help="override the preset's L")
    c = sub.add_parser("cli", help="kick optimize --workers N against --scheduler local, as processes")
    c.add_argument("--preset", default="paper")
    c.add_argument("--case", default="impact")
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--exact-budget", action="store_true")
    c.add_argument("--generations", type=int, default=None, help="override the preset's L")
    c.add_argument("--no-warmup", dest="warmup", action="store_false",
                   help="skip the untimed one-generation run of each command")
    m = sub.add_parser("model")
    m.add_argument("--overhead", required=True, help="JSON of the overhead sub-command")
    m.add_argument("--cells", type=int, default=40)
    m.add_argument("--cell-kicks", type=float, default=6000.0,
                   help="one cell's work in kicks (quick preset: 4,040 + re-check, motion)")
    m.add_argument("--serial-s", type=float, default=5.0, help="cluster start, s")
    m.add_argument("--generations", type=int, default=200)
    m.add_argument("--rows", type=int, default=200, help="kicks per generation (exact budget: N)")
    m.add_argument("--kick-s", type=float, default=None,
                   help="one kick's time, s (default: the overhead file's own)")
    m.add_argument("--sweep", default=None, help="JSON of the sweep sub-command (measured cells)")
    m.add_argument("--population", default=None,
                   help="JSON of the population sub-command (measured per-task overhead)")
    args = p.parse_args(argv)
    out = {"overhead": cmd_overhead, "sweep": cmd_sweep, "population": cmd_population,
           "cli": cmd_cli, "model": cmd_model}[args.cmd](args)
    if args.out is not None:
        args.out.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
