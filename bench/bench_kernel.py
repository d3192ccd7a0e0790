#!/usr/bin/env python3
"""The kick kernel's speed per kick and per DE run, against baselines run in the same process.

``kicks`` (default): two populations, each simulated in interleaved rounds (one thread each,
the same rows) by

* ``dopri5``: :func:`kick_ros.core.simulate.evaluate_batch` with ``method="dopri5"`` (the
  project's Dormand-Prince 5(4) kernel), at rtol 1e-8 and at each ``--rtols``;
* ``frozen``: the kernel as it stood before the speed work, a verbatim copy kept in
  bench/kernel_baseline/ (every "x frozen" ratio is measured in this run against it);
* ``today``: the kernel of main at a4b276f, a verbatim copy in bench/kernel_today/ (the
  "x today" ratios), rtol 1e-8;
* ``dop853``: ``evaluate_batch(method="dop853")``, the project's Dormand-Prince 8(5,3) kernel,
  at each ``--dop853-rtols``;
* ``plain``: a textbook numba DOPRI5 of the same model without events (bench/plain_dopri.py;
  friction regularised over 1e-4 m/s, take-off at the first step end past the wall), rtol 1e-8,
  with the kernels' 1 ms step limit (the "x plain" ratios) and without one;
* ``scipy``: bench/reference.py (numpy right-hand side, solve_ivp RK45, rtol 1e-8,
  contact events), on a seeded subset of ``--scipy-n`` rows (the project is timed on the same
  subset for its ratio).

and prints per-kick times, steps, the ratios, and each one's take-off velocity error against
two references, the frozen 5(4) kernel and the DOP853 kernel at rtol 1e-12 (atol 1e-14,
hmax 0.1 ms), on the rows where the two agree to 1e-9 (the rows where they do not are
listed). Populations:

* ``random``: ``--n`` DE-like kicks (coefficients uniform in [-2.5, 2.5] scaled to J = 0.12,
  t_f in [0.05, 0.1] s, initial angles uniform in the ranges (19)), horizon 0.15 s;
* ``push``: ``--n`` trials the Case 2 DE itself simulated in generations 101-200 of
  ``kick optimize --case push --preset paper --seed 1`` (the DE's early stop at dphi1/dt > 0
  on, as in the run), horizon 0.2 s; 1,000 of them (seeded) are recorded once into
  bench/data/push_trials.npz (``--make-pushes`` re-records it);
* ``impact``: trials of the Case 1 DE in the whole-run benchmark's conditions (exact budget,
  C 0.5), bench/data/impact_trials.npz;
* ``push-run``: trials of the Case 2 DE in the same conditions,
  bench/data/push_trials_exact_budget.npz: the long pushes (median take-off 0.097 s against
  ``push``'s 0.021 s) whose cost decides the whole-run ratio.

``seeds``: the paper preset's DE (kick optimize's evaluator, no re-check) for each seed of
``--seeds`` and case with both kernels: the best design vectors compared bit for bit, the best
velocities beside the committed ones (results/paper/case*/seed*/result.json); with
``--kernels project`` only the project's kernel runs and "before" is the committed DE best.

    .venv/bin/python bench/bench_kernel.py seeds [--seeds 1-20] [--cases impact,push] [--workers 2]
        [--kernels both|project]

``run``: whole paper-scale DE runs (``kick optimize``'s code path: run_optimize, 2 workers) of
each case with a baseline kernel (``--baseline today``, the default, or ``frozen``) and with
the project's (``--method``, ``--rtol``), back to back, ``--repeat`` times alternating,
printing the DE time of each, the ratio, and whether the two runs agree (best velocity, and
the generation where the best histories first differ). ``run --interleave`` runs the two in
two threads whose generations take turns (:class:`TurnTaking`: the baseline's generation g,
the project's g, ...), each evaluator call timed alone, so that the shared machine's slow
spells fall on both alike; it prints the ratio of the summed simulation CPU times and the
median of the per-generation ratios. ``seeds`` takes ``--method`` and
``--rtol`` for the project's kernel too. ``--screen METHOD@RTOL`` (run and seeds) makes the
project's DE screen its trials with that kernel and re-decide every close call with the
project's (:class:`kick_ros.core.de_solver.Screen`, bounds ``--screen-bounds REL,TIME_S,DPHI1``
of :class:`kick_ros.core.kick_objective.ScreenBounds`); the refined kicks, and those outside
their bound, are printed.

    .venv/bin/python bench/bench_kernel.py [kicks] [--n 200] [--rounds 5] [--rtols 1e-7]
        [--scipy-n 10] [--populations random,push] [--out FILE.json]
    .venv/bin/python bench/bench_kernel.py run [--cases push,impact] [--exact-budget]
        [--set crossover_rate=0.5] [--seed 1] [--workers 2] [--repeat 1] [--interleave]
        [--out FILE.json]

A benchmark, not a test: the machine is shared; the load (uptime) is printed before and after.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from kernel_baseline.batch import evaluate_batch_baseline  # noqa: E402
from kernel_today.batch import evaluate_batch_today  # noqa: E402
from plain_dopri import plain_batch  # noqa: E402

from kick_ros.core.plan_budget import scale_to_budget  # noqa: E402
from kick_ros.core.plan import PHI0_BOUNDS  # noqa: E402
from reference import reference_simulate  # noqa: E402  (bench/)
from kick_ros.core.simulate import (evaluate_batch, plan_from_design, precompute,  # noqa: E402
                                    simulate)
from kick_ros.core.evaluator import KickEvaluator  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.kick_objective import ScreenBounds  # noqa: E402

H = 10
#: m/s: take-off velocity errors are relative to max(|v_ref|, V_SCALE) (some random kicks
#: leave the wall at nearly 0 m/s, where a relative error means nothing)
V_SCALE = 0.01
PUSH_FILE = ROOT / "bench" / "data" / "push_trials.npz"
IMPACT_FILE = ROOT / "bench" / "data" / "impact_trials.npz"
PUSH_RUN_FILE = ROOT / "bench" / "data" / "push_trials_exact_budget.npz"


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


class FrozenEvaluator(KickEvaluator):
    """The DE's evaluator running the frozen kernel."""

    def _evaluate(self, X):
        return evaluate_batch_baseline(X, h=self.h, params=self.params, horizon=self.horizon,
                                       workers=self.workers, rtol=self.rtol, atol=self.atol,
                                       hmax=self.hmax,
                                       stop_when_dphi1_positive=self.stop_when_dphi1_positive)


class TodayEvaluator(KickEvaluator):
    """The DE's evaluator running the kernel of a4b276f (bench/kernel_today) at its rtol 1e-8."""

    def _evaluate(self, X):
        return evaluate_batch_today(X, h=self.h, params=self.params, horizon=self.horizon,
                                    workers=self.workers, rtol=1e-8, atol=1e-10, hmax=self.hmax,
                                    stop_when_dphi1_positive=self.stop_when_dphi1_positive)


def screen_of(args, case: str, settings) -> tuple[KickEvaluator, ScreenBounds] | None:
    """The --screen evaluator (METHOD@RTOL) and its --screen-bounds, or None."""
    if not args.screen:
        return None
    method, _, rtol = args.screen.partition("@")
    rel, t_s, d1 = (float(v) for v in args.screen_bounds.split(","))
    ev = KickEvaluator(h=settings.harmonics, horizon=settings.horizon_s, workers=args.workers,
                       stop_when_dphi1_positive=case == "push", method=method,
                       rtol=float(rtol), atol=float(rtol) * 1e-2)
    return ev, ScreenBounds(rel_velocity=rel, time_s=t_s, dphi1=d1)


def random_population(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = np.empty((n, 3 * H + 4))
    X[:, :3 * H] = rng.uniform(-2.5, 2.5, (n, 3 * H))
    X[:, 3 * H] = rng.uniform(0.05, 0.1, n)
    for i, (lo, hi) in enumerate(PHI0_BOUNDS):
        X[:, 3 * H + 1 + i] = rng.uniform(lo, hi, n)
    return scale_to_budget(X, h=H, alpha=0.12)


def make_trials(case: str, path: Path, *, seed: int = 1, exact_budget: bool = False,
                crossover_rate: float | None = None) -> None:
    """Record 1,000 (seeded) of the trials of a paper-preset DE run of ``case`` (generations
    101-200) into ``path``."""
    import dataclasses

    from kick_ros.core.design import load_preset
    from kick_ros.core.optimize_run import run_optimize

    class Recorder(KickEvaluator):
        def __call__(self, X):
            self.rows.append(np.array(X, copy=True))
            return super().__call__(X)

    settings = load_preset("paper")
    if exact_budget:
        settings = dataclasses.replace(settings, exact_budget=True)
    if crossover_rate is not None:
        settings = dataclasses.replace(settings, crossover_rate=crossover_rate)
    ev = Recorder(h=H, workers=2, stop_when_dphi1_positive=case == "push")
    ev.rows = []
    gens: list[int] = []
    out = run_optimize(case, settings, seed=seed, evaluator=ev,
                       progress=lambda info: gens.append(len(ev.rows)))
    # calls after generation 100's last one belong to generations 101-200
    late = np.concatenate(ev.rows[gens[99]:], axis=0)
    keep = np.sort(np.random.default_rng(seed).choice(late.shape[0], size=min(1000, late.shape[0]),
                                                      replace=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, X=late[keep], seed=seed)
    print(f"{path}: {keep.size} of the {late.shape[0]} trials of generations 101-200 (run best "
          f"{out.velocity:.6f} m/s, {out.result.n_simulations} kicks)")


def make_pushes(path: Path, seed: int = 1) -> None:
    """Record the trials of a Case 2 paper-preset DE run (generations 101-200) into ``path``."""
    make_trials("push", path, seed=seed)


def make_run_pushes(path: Path, seed: int = 1) -> None:
    """Record the trials of a Case 2 paper-preset DE run in the whole-run benchmark's
    conditions (exact budget, C 0.5; generations 101-200) into ``path``: long pushes (take-off
    near 0.097 s, median), where ``push``'s tolerance-scheme trials leave at 0.021 s."""
    make_trials("push", path, seed=seed, exact_budget=True, crossover_rate=0.5)


def make_impacts(path: Path, seed: int = 1) -> None:
    """Record the trials of a Case 1 paper-preset DE run with every trial simulated (exact
    budget, C 0.5: the whole-run benchmark's conditions; generations 101-200) into ``path``."""
    make_trials("impact", path, seed=seed, exact_budget=True, crossover_rate=0.5)


def _population(path: Path, make: Callable[[Path], None], n: int, seed: int) -> np.ndarray:
    if not path.exists():
        make(path)
    X = np.load(path)["X"]
    rng = np.random.default_rng(seed)
    return X[np.sort(rng.choice(X.shape[0], size=min(n, X.shape[0]), replace=False))]


def push_population(n: int, seed: int) -> np.ndarray:
    return _population(PUSH_FILE, make_pushes, n, seed)


def impact_population(n: int, seed: int) -> np.ndarray:
    return _population(IMPACT_FILE, make_impacts, n, seed)


def run_push_population(n: int, seed: int) -> np.ndarray:
    return _population(PUSH_RUN_FILE, make_run_pushes, n, seed)


#: name -> (rows(n, seed), horizon in s, the DE's early stop at dphi_1/dt > 0): the populations
#: of this bench, bench/kernel_vs_rev.py and bench/tolerance_match.py
POPULATIONS: dict[str, tuple[Callable[[int, int], np.ndarray], float, bool]] = {
    "random": (random_population, 0.15, False), "push": (push_population, 0.2, True),
    "impact": (impact_population, 0.2, False), "push-run": (run_push_population, 0.2, True)}


def project(X, horizon, stop, rtol, atol=None, method="dopri5", hmax=1e-3):
    r = evaluate_batch(X, h=H, horizon=horizon, workers=1, rtol=rtol,
                       atol=atol if atol is not None else rtol * 1e-2, hmax=hmax,
                       stop_when_dphi1_positive=stop, method=method)
    return r.takeoff, r.takeoff_velocity, r.n_steps


def today(X, horizon, stop, rtol):
    r = evaluate_batch_today(X, h=H, horizon=horizon, workers=1, rtol=rtol, atol=rtol * 1e-2,
                             stop_when_dphi1_positive=stop)
    return r.takeoff, r.takeoff_velocity, r.n_steps


def frozen(X, horizon, stop, rtol, atol=None, hmax=1e-3):
    r = evaluate_batch_baseline(X, h=H, horizon=horizon, workers=1, rtol=rtol,
                                atol=atol if atol is not None else rtol * 1e-2, hmax=hmax,
                                stop_when_dphi1_positive=stop)
    return r.takeoff, r.takeoff_velocity, r.n_steps


def plain(X, horizon, stop, rtol, hmax=1e-3):
    out = np.zeros((X.shape[0], 4))
    plain_batch(X, H, precompute(RobotParams()), horizon, rtol, rtol * 1e-2, hmax, out)
    return out[:, 0] > 0, out[:, 2], out[:, 3].astype(np.int64)


def scipy_rows(X, horizon):
    to, v, n = [], [], []
    for row in X:
        r = reference_simulate(plan_from_design(row, H), horizon=horizon, rtol=1e-8)
        to.append(r.takeoff_velocity is not None)
        v.append(np.nan if r.takeoff_velocity is None else r.takeoff_velocity)
        n.append(r.n_rhs)
    return np.array(to), np.array(v), np.array(n)


def errors(takeoff, v, ref_takeoff, ref_v, trusted) -> dict[str, Any]:
    both = takeoff & ref_takeoff & trusted
    rel = np.abs(v[both] - ref_v[both]) / np.maximum(np.abs(ref_v[both]), V_SCALE)
    return {"median_err": float(np.median(rel)) if rel.size else math.nan,
            "p90_err": float(np.quantile(rel, 0.9)) if rel.size else math.nan,
            "max_err": float(np.max(rel)) if rel.size else math.nan,
            "takeoff_disagree": int(np.sum((takeoff != ref_takeoff) & trusted)),
            "compared": int(both.sum())}


def bench_population(name: str, X: np.ndarray, horizon: float, stop: bool, rounds: int,
                     rtols: list[float], dop853_rtols: list[float], scipy_n: int,
                     seed: int) -> dict[str, Any]:
    n = X.shape[0]
    # two references: the 5(4) kernel and the DOP853 kernel at rtol 1e-12 (atol 1e-14, hmax
    # 0.1 ms); errors are taken on the rows where they agree (take-off and velocity to 1e-9)
    ref_to, ref_v, _ = frozen(X, horizon, stop, 1e-12, 1e-14, 1e-4)
    ref2_to, ref2_v, _ = project(X, horizon, stop, 1e-12, 1e-14, "dop853", 1e-4)
    with np.errstate(invalid="ignore"):
        trusted = (ref_to == ref2_to) & (~ref_to | (np.abs(ref_v - ref2_v)
                                                    <= 1e-9 * np.maximum(np.abs(ref_v), V_SCALE)))
    methods: dict[str, Callable] = {"frozen@1e-8": lambda: frozen(X, horizon, stop, 1e-8),
                                    "today@1e-8": lambda: today(X, horizon, stop, 1e-8),
                                    "dopri5@1e-8": lambda: project(X, horizon, stop, 1e-8)}
    for r in rtols:
        methods[f"dopri5@{r:g}"] = (lambda r=r: project(X, horizon, stop, r))
    for r in dop853_rtols:
        methods[f"dop853@{r:g}"] = (lambda r=r: project(X, horizon, stop, r, method="dop853"))
    methods["plain@1e-8"] = lambda: plain(X, horizon, stop, 1e-8)
    methods["plain@1e-8 no step cap"] = lambda: plain(X, horizon, stop, 1e-8, horizon)
    rng = np.random.default_rng(seed + 1)
    sub = np.sort(rng.choice(n, size=min(scipy_n, n), replace=False)) if scipy_n else np.zeros(0, int)
    Xs = X[sub]
    if sub.size:
        methods["dopri5@1e-8 (scipy subset)"] = lambda: project(Xs, horizon, stop, 1e-8)
        for r in dop853_rtols:
            methods[f"dop853@{r:g} (scipy subset)"] = (
                lambda r=r: project(Xs, horizon, stop, r, method="dop853"))
        methods["scipy@1e-8 (subset)"] = lambda: scipy_rows(Xs, horizon)
    outs = {k: f() for k, f in methods.items()}  # warm-up (compilation) and the results
    times: dict[str, list[float]] = {k: [] for k in methods}
    cpu: dict[str, list[float]] = {k: [] for k in methods}
    for rd in range(rounds):
        for k, f in methods.items():
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
        print(f"  {name}: round {rd + 1}/{rounds} done (load {load()})", flush=True)
    rows: dict[str, Any] = {}
    for k in methods:
        rows_n = sub.size if "subset" in k else n
        per = [t / rows_n for t in times[k]]
        to, v, steps = outs[k]
        e = (errors(to, v, ref_to[sub], ref_v[sub], trusted[sub]) if "subset" in k
             else errors(to, v, ref_to, ref_v, trusted))
        rows[k] = {"us_per_kick_median": 1e6 * statistics.median(per), "us_per_kick_min": 1e6 * min(per),
                   "steps_median": float(np.median(steps)), "steps_mean": float(np.mean(steps)),
                   "takeoffs": int(np.sum(to)), **e}
        if "scipy" not in k:
            rows[k]["us_per_step"] = 1e6 * statistics.median(times[k]) / max(1, int(np.sum(steps)))

    def ratio(a: str, b: str, clock=times) -> float:  # median over rounds of time(b) / time(a)
        return statistics.median(tb / ta for ta, tb in zip(clock[a], clock[b]))

    untrusted = [int(i) for i in np.flatnonzero(~trusted)]
    print(f"\n{name}: {n} kicks, horizon {horizon} s, early stop at dphi1/dt > 0: {stop}; "
          f"reference: the 5(4) and the DOP853 kernel at rtol 1e-12 ({int(ref_to.sum())} take-offs), "
          f"errors on the {int(trusted.sum())} rows where the two agree to 1e-9 (they disagree on "
          f"rows {untrusted})")
    print(f"| method | us/kick (median of {rounds} rounds) | steps median (mean) | us/step | "
          f"take-offs | v error median / 90 % / max | x frozen@1e-8 (CPU) | x today@1e-8 (CPU) | "
          f"x plain@1e-8 (CPU) |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    for k, r in rows.items():
        sub_k = "subset" in k
        xf = ratio(k, "frozen@1e-8") if not sub_k else math.nan
        xt = ratio(k, "today@1e-8") if not sub_k else math.nan
        xp = ratio(k, "plain@1e-8") if not sub_k else math.nan
        xfc = ratio(k, "frozen@1e-8", cpu) if not sub_k else math.nan
        xtc = ratio(k, "today@1e-8", cpu) if not sub_k else math.nan
        xpc = ratio(k, "plain@1e-8", cpu) if not sub_k else math.nan
        r["x_frozen"], r["x_plain"], r["x_frozen_cpu"], r["x_plain_cpu"] = xf, xp, xfc, xpc
        r["x_today"], r["x_today_cpu"] = xt, xtc
        print(f"| {k} | {r['us_per_kick_median']:.1f} | {r['steps_median']:.0f} ({r['steps_mean']:.0f}) | "
              f"{r.get('us_per_step', math.nan):.2f} | {r['takeoffs']}"
              f"{'' if not r['takeoff_disagree'] else ' (' + str(r['takeoff_disagree']) + ' differ)'} | "
              f"{r['median_err']:.1e} / {r['p90_err']:.1e} / {r['max_err']:.1e} | {xf:.2f} ({xfc:.2f}) | "
              f"{xt:.2f} ({xtc:.2f}) | {xp:.2f} ({xpc:.2f}) |")
    if sub.size:
        for k in [m for m in methods if m.endswith("(scipy subset)")]:
            xs = ratio(k, "scipy@1e-8 (subset)")
            xsc = ratio(k, "scipy@1e-8 (subset)", cpu)
            label = k.replace(" (scipy subset)", "")
            print(f"scipy subset ({sub.size} rows): {label} {xs:.0f}x (CPU time {xsc:.0f}x) "
                  f"faster per kick than scipy RK45 at rtol 1e-8")
            rows[f"x_scipy {label}"], rows[f"x_scipy_cpu {label}"] = xs, xsc
        rows["x_scipy"], rows["x_scipy_cpu"] = rows["x_scipy dopri5@1e-8"], rows["x_scipy_cpu dopri5@1e-8"]
    return {"n": n, "horizon": horizon, "early_stop": stop, "rounds": rounds,
            "untrusted_rows": untrusted, "methods": rows}


def kicks(args) -> dict[str, Any]:
    import numba
    numba.set_num_threads(1)
    out: dict[str, Any] = {"load_before": load()}
    for pop in args.populations.split(","):
        if pop not in POPULATIONS:
            raise SystemExit(f"--populations: unknown population {pop!r} "
                             f"({', '.join(POPULATIONS)})")
        make, horizon, stop = POPULATIONS[pop]
        X = make(args.n, args.seed)
        out[pop] = bench_population(pop, X, horizon, stop, args.rounds, args.rtols,
                                    args.dop853_rtols, args.scipy_n, args.seed)
    out["load_after"] = load()
    print(f"\nload average before {out['load_before']}, after {out['load_after']} (shared machine)")
    return out


def run_settings(args):
    """The run modes' DE settings (the paper preset with --exact-budget and --set), every
    kernel compiled before anything is timed."""
    from kick_ros.cli.optimize import _assignment, settings_for

    settings = settings_for(argparse.Namespace(
        config=None, preset="paper", exact_budget=args.exact_budget,
        overrides=[_assignment(s) for s in (args.set or [])]))
    X0 = random_population(4, 0)
    evaluate_batch(X0, h=H, workers=args.workers)
    evaluate_batch_baseline(X0, h=H, workers=args.workers)
    evaluate_batch_today(X0, h=H, workers=args.workers)
    evaluate_batch(X0, h=H, workers=args.workers, method=args.method)
    return settings


def run_evaluator(args, settings, case: str, kind: str) -> KickEvaluator:
    """The DE's evaluator of a run mode: ``kind`` "frozen" the --baseline kernel, "project"
    the project's (--method, --rtol; default the method's own tolerance)."""
    push = case == "push"
    if kind == "frozen":
        base_cls = FrozenEvaluator if args.baseline == "frozen" else TodayEvaluator
        return base_cls(h=settings.harmonics, horizon=settings.horizon_s, workers=args.workers,
                        stop_when_dphi1_positive=push)
    return KickEvaluator(h=settings.harmonics, horizon=settings.horizon_s, workers=args.workers,
                         stop_when_dphi1_positive=push, method=args.method,
                         **({} if args.rtol is None else {"rtol": args.rtol,
                                                          "atol": args.rtol * 1e-2}))


def whole_runs(args) -> dict[str, Any]:
    from kick_ros.core.optimize_run import run_optimize

    settings = run_settings(args)
    res: dict[str, Any] = {"load_before": load(), "settings": settings.to_mapping(), "runs": [],
                           "baseline": args.baseline, "method": args.method, "rtol": args.rtol}
    for case in args.cases.split(","):
        for rep in range(args.repeat):
            order = ("frozen", "project") if rep % 2 == 0 else ("project", "frozen")
            got = {}
            for kind in order:
                ev = run_evaluator(args, settings, case, kind)
                scr = screen_of(args, case, settings) if kind == "project" else None
                t0, c0 = time.perf_counter(), time.process_time()
                o = run_optimize(case, settings, seed=args.seed, workers=args.workers, evaluator=ev,
                                 screen=scr)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                hist = [g.best_velocity for g in o.result.history]
                sim_s = ev.seconds + (scr[0].seconds if scr else 0.0)
                got[kind] = {"de_s": o.de_time_s, "wall_s": wall, "cpu_s": cpu, "sim_s": sim_s,
                             "kicks": ev.n_kicks, "screen_kicks": scr[0].n_kicks if scr else 0,
                             "n_refined": o.result.n_refined,
                             "n_screen_misses": o.result.n_screen_misses, "velocity": o.velocity,
                             "de_best": o.result.velocity, "history": hist, "load": load()}
                label = (args.baseline if kind == "frozen" else
                         "project " + args.method + (f" screened by {args.screen}" if scr else ""))
                print(f"{case} seed {args.seed} {label}: DE {o.de_time_s:.1f} s (CPU {cpu:.1f} s, "
                      f"simulation {sim_s:.1f} s, {ev.n_kicks} kicks exact"
                      + (f", {scr[0].n_kicks} screened, {o.result.n_refined} refined, "
                         f"{o.result.n_screen_misses} outside the bound" if scr else "")
                      + f"), DE best {o.result.velocity:.12f} m/s, load {load()}", flush=True)
            hf, hp = got["frozen"]["history"], got["project"]["history"]
            first = next((i + 1 for i, (a, b) in enumerate(zip(hf, hp))
                          if not (a == b or (math.isnan(a) and math.isnan(b)))), None)
            row = {"case": case, "repeat": rep, "frozen": got["frozen"], "project": got["project"],
                   "ratio_de": got["frozen"]["de_s"] / got["project"]["de_s"],
                   "ratio_cpu": got["frozen"]["cpu_s"] / got["project"]["cpu_s"],
                   "ratio_sim": got["frozen"]["sim_s"] / got["project"]["sim_s"],
                   "best_rel_diff": abs(got["frozen"]["de_best"] - got["project"]["de_best"])
                   / abs(got["frozen"]["de_best"]),
                   "first_differing_generation": first}
            res["runs"].append(row)
            print(f"  ratio {args.baseline} / project: DE {row['ratio_de']:.2f}x (CPU "
                  f"{row['ratio_cpu']:.2f}x), simulation "
                  f"{row['ratio_sim']:.2f}x; best velocities differ by {row['best_rel_diff']:.1e} "
                  f"relative; best histories {'identical' if first is None else 'differ from generation ' + str(first)}")
    res["load_after"] = load()
    print(f"load average before {res['load_before']}, after {res['load_after']} (shared machine)")
    for r in res["runs"]:
        for k in ("frozen", "project"):
            r[k].pop("history")
    return res


class TurnTaking:
    """Two DE runs' evaluator calls taken in turns (run 0's generation g, run 1's g, run 0's
    g + 1, ...), each call timed on the process's CPU and wall clocks while the other run
    waits: a slow spell of the shared machine falls on both kernels' same generations, where
    two whole runs back to back (``run``) each meet their own."""

    def __init__(self) -> None:
        self.cv = threading.Condition()
        self.turn = 0
        self.done: set[int] = set()
        self.cpu: tuple[list[float], list[float]] = ([], [])
        self.wall: tuple[list[float], list[float]] = ([], [])

    def wrap(self, who: int, ev: KickEvaluator) -> KickEvaluator:
        inner = ev._evaluate

        def evaluate(X):
            with self.cv:
                self.cv.wait_for(lambda: self.turn == who or (1 - who) in self.done)
            try:
                t0, c0 = time.perf_counter(), time.process_time()
                out = inner(X)
                self.cpu[who].append(time.process_time() - c0)
                self.wall[who].append(time.perf_counter() - t0)
                return out
            finally:
                with self.cv:
                    self.turn = 1 - who
                    self.cv.notify_all()
        ev._evaluate = evaluate  # type: ignore[method-assign]
        return ev

    def finish(self, who: int) -> None:
        with self.cv:
            self.done.add(who)
            self.cv.notify_all()


def interleaved_runs(args) -> dict[str, Any]:
    """``run --interleave``: per case and repeat, the baseline's and the project's DE runs in
    two threads whose evaluator calls take turns (:class:`TurnTaking`); the ratios are those
    of the two runs' summed simulation CPU time and wall time, and the median over the
    generations of one generation's ratio."""
    from kick_ros.core.optimize_run import run_optimize

    settings = run_settings(args)
    res: dict[str, Any] = {"load_before": load(), "settings": settings.to_mapping(), "runs": [],
                           "baseline": args.baseline, "method": args.method, "rtol": args.rtol,
                           "interleaved": True}
    for case in args.cases.split(","):
        for rep in range(args.repeat):
            turns = TurnTaking()
            evs = (run_evaluator(args, settings, case, "frozen"),
                   run_evaluator(args, settings, case, "project"))
            # the run that starts alternates with the repeat
            turns.turn = rep % 2
            outs: list[Any] = [None, None]
            errors: list[BaseException] = []

            def go(who: int) -> None:
                try:
                    outs[who] = run_optimize(case, settings, seed=args.seed, workers=args.workers,
                                             evaluator=turns.wrap(who, evs[who]))
                except BaseException as exc:  # reported below, after both threads end
                    errors.append(exc)
                finally:
                    turns.finish(who)
            threads = [threading.Thread(target=go, args=(w,), name=f"de-{w}") for w in (0, 1)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            if errors:
                raise errors[0]
            cpu = [sum(c) for c in turns.cpu]
            wall = [sum(w) for w in turns.wall]
            per_gen = [b / p for b, p in zip(turns.cpu[0], turns.cpu[1]) if p > 0.0]
            row = {"case": case, "repeat": rep, "calls": [len(c) for c in turns.cpu],
                   "sim_cpu_s": cpu, "sim_wall_s": wall,
                   "generation_cpu_s": [list(c) for c in turns.cpu],
                   "kicks": [ev.n_kicks for ev in evs],
                   "de_best": [o.result.velocity for o in outs],
                   "ratio_cpu": cpu[0] / cpu[1], "ratio_wall": wall[0] / wall[1],
                   "ratio_cpu_median_generation": statistics.median(per_gen),
                   "ratio_cpu_generation_quartiles": [float(q) for q in
                                                      np.percentile(per_gen, [25, 75])],
                   "load": load()}
            res["runs"].append(row)
            print(f"{case} seed {args.seed}, interleaved by generation ({row['calls'][0]} and "
                  f"{row['calls'][1]} calls, {row['kicks'][0]} and {row['kicks'][1]} kicks): "
                  f"{args.baseline} {cpu[0]:.1f} s CPU ({wall[0]:.1f} s wall), project "
                  f"{args.method} {cpu[1]:.1f} s CPU ({wall[1]:.1f} s wall): ratio "
                  f"{row['ratio_cpu']:.2f}x CPU, {row['ratio_wall']:.2f}x wall; per generation "
                  f"median {row['ratio_cpu_median_generation']:.2f}x (quartiles "
                  f"{row['ratio_cpu_generation_quartiles'][0]:.2f}-"
                  f"{row['ratio_cpu_generation_quartiles'][1]:.2f}); DE bests "
                  f"{row['de_best'][0]:.12f}, {row['de_best'][1]:.12f} m/s; load {load()}",
                  flush=True)
    res["load_after"] = load()
    print(f"load average before {res['load_before']}, after {res['load_after']} (shared machine)")
    return res


def tight_velocity(x: np.ndarray, settings) -> float:
    """Take-off velocity in m/s of design vector x by the 5(4) kernel at rtol 1e-11 (nan
    without a take-off within the horizon)."""
    r = simulate(plan_from_design(np.asarray(x, dtype=float), H), horizon=settings.horizon_s,
                 rtol=1e-11, atol=1e-13)
    return float(r.takeoff_velocity) if r.takeoff else math.nan


def seeds(args) -> dict[str, Any]:
    """The DE (kick optimize's evaluator, no re-check) per seed with both kernels; compare."""
    from kick_ros.core.de import optimize
    from kick_ros.core.design import load_preset

    settings = load_preset("paper")
    lo, hi = (int(v) for v in args.seeds.split("-"))
    res: dict[str, Any] = {"load_before": load(), "rows": []}
    for case in args.cases.split(","):
        key = "case1" if case == "impact" else "case2"
        vf, vp = [], []
        for seed in range(lo, hi + 1):
            best = {}
            for kind in (("frozen", "project") if args.kernels == "both" else ("project",)):
                ev = (FrozenEvaluator(h=settings.harmonics, horizon=settings.horizon_s,
                                      workers=args.workers, stop_when_dphi1_positive=case == "push")
                      if kind == "frozen" else
                      KickEvaluator(h=settings.harmonics, horizon=settings.horizon_s,
                                    workers=args.workers, stop_when_dphi1_positive=case == "push",
                                    method=args.method,
                                    **({} if args.rtol is None else {"rtol": args.rtol,
                                                                     "atol": args.rtol * 1e-2})))
                scr = screen_of(args, case, settings) if kind == "project" else None
                t0 = time.perf_counter()
                r = optimize(ev, settings, case=case, seed=seed, screen=scr)
                best[kind] = (r, time.perf_counter() - t0)
            rp, tp = best["project"]
            committed = ROOT / "results" / "paper" / key / f"seed{seed}" / "result.json"
            doc = json.loads(committed.read_text()) if committed.exists() else {}
            v_c = doc.get("de_best_velocity")
            # the frozen kernel in this run, else the committed run of the same seed
            if "frozen" in best:
                rf, tf_ = best["frozen"]
                v_before, x_before = rf.velocity, rf.x
            else:
                tf_ = math.nan
                v_before = math.nan if v_c is None else float(v_c)
                x_before = (np.concatenate([np.ravel(doc["plan"]["a"]), [doc["t_f"]], doc["phi0"]])
                            if "plan" in doc else None)
            same_x = None if x_before is None else bool(np.array_equal(x_before, rp.x))
            # both DE bests re-simulated alike (the 5(4) kernel at rtol 1e-11): the kernels'
            # own errors (~1e-8) out of the comparison
            vt_before = math.nan if x_before is None else tight_velocity(x_before, settings)
            vt_project = tight_velocity(rp.x, settings)
            row = {"case": case, "seed": seed, "v_before": v_before, "v_project": rp.velocity,
                   "v_tight_before": vt_before, "v_tight_project": vt_project,
                   "v_committed_de": v_c, "same_design": same_x,
                   "same_velocity": bool(v_before == rp.velocity),
                   "rel_diff": abs(v_before - rp.velocity) / abs(v_before),
                   "de_s_frozen": tf_, "de_s_project": tp, "n_refined": rp.n_refined,
                   "n_screen_misses": rp.n_screen_misses}
            res["rows"].append(row)
            vf.append(vt_before)
            vp.append(vt_project)
            print(f"{case} seed {seed}: before {v_before:.12f} ({tf_:.1f} s), project "
                  f"{rp.velocity:.12f} ({tp:.1f} s), bit-identical velocity {row['same_velocity']}, "
                  f"same design vector: {same_x}, committed DE best {v_c}; re-simulated at "
                  f"rtol 1e-11: before {vt_before:.12f}, project {vt_project:.12f}"
                  + (f", {rp.n_refined} refined, {rp.n_screen_misses} outside the screen's bound"
                     if args.screen else ""), flush=True)
        from scipy.stats import mannwhitneyu
        rows_c = [r for r in res["rows"] if r["case"] == case]
        same = sum(1 for r in rows_c if r["same_design"])
        p = float(mannwhitneyu(vf, vp).pvalue) if len(vf) > 1 else math.nan
        res.setdefault("summary", {})[case] = {
            "same_design": same, "seeds": len(rows_c), "mannwhitney_p": p,
            "median_before": float(np.median(vf)), "median_project": float(np.median(vp))}
        print(f"{case}: the same DE best design in {same} of {len(rows_c)} seeds; median / min / "
              f"max best velocity (re-simulated at rtol 1e-11) over seeds {lo}-{hi}: before "
              f"{np.median(vf):.9f} / {np.min(vf):.9f} / {np.max(vf):.9f}, project "
              f"{np.median(vp):.9f} / {np.min(vp):.9f} / {np.max(vp):.9f}; Mann-Whitney U "
              f"p = {p:.2f} (the two sets of 20 from one distribution unless p is small)")
    res["load_after"] = load()
    print(f"load average before {res['load_before']}, after {res['load_after']}")
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", nargs="?", default="kicks", choices=("kicks", "run", "seeds"))
    ap.add_argument("--seeds", default="1-20", help="seeds mode: first-last")
    ap.add_argument("--kernels", choices=("both", "project"), default="both",
                    help="seeds mode: run the frozen kernel too, or compare with the committed runs")
    ap.add_argument("--n", type=int, default=200, help="kicks per population")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds")
    ap.add_argument("--rtols", type=lambda s: [float(v) for v in s.split(",") if v], default=[],
                    help="extra tolerances of the project's kernel, comma separated")
    ap.add_argument("--dop853-rtols", type=lambda s: [float(v) for v in s.split(",") if v],
                    default=[1e-8, 1e-9], help="tolerances of the project's DOP853 kernel "
                    "(evaluate_batch method='dop853'), comma separated")
    ap.add_argument("--scipy-n", type=int, default=10, help="rows of each population for scipy (0: none)")
    ap.add_argument("--populations", default="random,push")
    ap.add_argument("--make-pushes", action="store_true", help="re-record bench/data/push_trials.npz")
    ap.add_argument("--cases", default="push,impact")
    ap.add_argument("--exact-budget", action="store_true")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="optimiser setting (run mode)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--interleave", action="store_true",
                    help="run mode: the two runs' generations in turns (TurnTaking), not back to back")
    ap.add_argument("--baseline", choices=("frozen", "today"), default="today",
                    help="run mode: the baseline kernel (bench/kernel_baseline or bench/kernel_today)")
    ap.add_argument("--method", choices=("dopri5", "dop853"), default="dop853",
                    help="run mode: the project's integrator")
    ap.add_argument("--rtol", type=float, default=None,
                    help="run mode: the project's rtol (atol = rtol / 100; default the DE's)")
    ap.add_argument("--screen", default=None, metavar="METHOD@RTOL",
                    help="run/seeds modes: screen the project's trials with this kernel "
                    "(e.g. dop853@1e-6), re-deciding close calls with the project's")
    ap.add_argument("--screen-bounds", default="3e-4,5e-4,1e-3", metavar="REL,TIME_S,DPHI1",
                    help="the screen's bounds (kick_objective.ScreenBounds)")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args()
    if args.n < 1 or args.rounds < 1 or args.scipy_n < 0 or args.repeat < 1 or args.workers < 1:
        print("bench_kernel: --n, --rounds, --repeat, --workers must be >= 1 and --scipy-n >= 0",
              file=sys.stderr)
        return 2
    if args.make_pushes:
        make_pushes(PUSH_FILE)
    print(f"load average {load()}; {os.cpu_count()} cores (shared machine); one thread per method"
          if args.mode == "kicks" else f"load average {load()}; {args.workers} workers")
    run = interleaved_runs if args.interleave else whole_runs
    res = {"kicks": kicks, "run": run, "seeds": seeds}[args.mode](args)
    if args.out:
        args.out.write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
