#!/usr/bin/env python3
"""The paper's open questions (joint loads, posture, an elastic toe): the numbers and the
stored records behind the README's section "The paper's open questions".

    # joint forces of a kick (a record per plan, its figure by kick plot), the peak table
    .venv/bin/python bench/open_questions.py joint-loads results/best_case1_J0.120.yaml \\
        results/best/push_J0.12/seed1/plan.yaml --labels case1_J0.12 case2_J0.12 \\
        --out-dir results/open_questions
    # the posture at impact of optimised kicks (run folders) and of random kicks
    .venv/bin/python bench/open_questions.py posture --runs results/paper/case1 \\
        results/paper/case2 --random 400 --seed 1 --out results/open_questions/posture.json
    # constrained optimiser runs (kick optimize folders): velocity, J and the peak joint
    # force re-checked at tight tolerance, against the bound and the unconstrained run
    .venv/bin/python bench/open_questions.py table results/open_questions/load_*
    # an elastic toe: kick sweep folders over K (and the damping), v and peak f_N of every
    # cell at tight tolerance, the Pareto front (record drawn by kick plot)
    .venv/bin/python bench/open_questions.py soft-toe results/sweep_K \\
        results/open_questions/sweep_soft_toe --out results/open_questions/soft_toe.json
    # repeated hits: every contact of plans within 0.3 s, first and last take-off
    .venv/bin/python bench/open_questions.py contacts results/open_questions/sweep_repeated/runs/*/plan.yaml
    # the posture table again from the stored record (no simulation)
    .venv/bin/python bench/open_questions.py posture-table results/open_questions/posture.json

Every sub-command prints its table (markdown) and writes what it computed. Units: SI.
"""
from __future__ import annotations

import argparse
import glob
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kick_ros.core.errors import KickError  # noqa: E402
from kick_ros.core.joint_loads import (JOINTS, kick_joint_loads, oracle_comparable,  # noqa: E402
                                       oracle_loads_at, peak_loads)
from kick_ros.core.leg_inertia import posture_at_impact  # noqa: E402
from kick_ros.core.model import STICK  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.study_records import write_record  # noqa: E402

P = RobotParams()
#: Width of a bin of the stored whole-kick series (its maximum per bin is kept), s.
SERIES_BIN_S = 50e-6
#: Half-width of the stored zoom around the largest joint force, s.
ZOOM_HALF_S = 1e-3
TIGHT = {"rtol": 1e-11, "atol": 1e-13}


class BenchInputError(KickError):
    """A bad argument or input file of this script."""


def _g7(a: np.ndarray) -> list:
    return [float(f"{v:.7g}") for v in np.asarray(a, dtype=float).ravel()]


def _binned_max(t: np.ndarray, mag: np.ndarray, f_n: np.ndarray, width: float):
    edges = np.floor(t / width).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, edges[1:] != edges[:-1]])
    tb = t[starts]
    mb = np.maximum.reduceat(mag, starts, axis=0)
    fb = np.maximum.reduceat(f_n, starts)
    return tb, mb, fb


def _oracle_check(plan, res, loads) -> dict[str, Any]:
    """The Newton-Euler forces against the oracle's multipliers at 12 states and at the peak."""
    tr = res.trajectory
    ok = oracle_comparable(P, tr)
    if res.takeoff_time is not None:
        ok &= tr.t <= res.takeoff_time
    idx = np.flatnonzero(ok)
    pick = idx[np.linspace(0, idx.size - 1, 12).astype(int)]
    c = np.flatnonzero(ok & tr.in_contact)
    if c.size:
        pick = np.append(pick, c[np.argmax(loads.magnitude[c, 0])])
    dz = np.column_stack([tr.dy4, tr.dphi])
    slow = oracle_loads_at(plan, P, tr.t[pick], tr.z[pick], dz[pick], contact=tr.in_contact[pick])
    scale = float(np.max(loads.magnitude))
    diff = float(np.max(np.abs(slow - loads.force[pick])))
    return {"states": int(pick.size), "max_abs_diff_n": diff, "relative_to_peak": diff / scale,
            "euler_residual_max_nm": float(np.max(np.abs(loads.moment_residual))),
            "rail_y_residual_max_n": float(np.max(np.abs(loads.rail_y_residual))),
            "stick_samples_skipped": int(np.sum((tr.mode == STICK) & (tr.t > 0.0)))}


def joint_loads_cmd(args: argparse.Namespace) -> int:
    plans = [Path(p) for p in args.plans]
    labels = args.labels or [p.stem if p.stem != "plan" else p.parent.name for p in plans]
    if len(labels) != len(plans):
        raise BenchInputError(f"--labels: got {len(labels)} labels for {len(plans)} plans")
    rows = []
    for path, label in zip(plans, labels):
        plan = load_plan(path)
        t0 = time.perf_counter()
        res, loads = kick_joint_loads(plan, P, horizon=args.horizon, sample_rate_hz=args.rate, **TIGHT)
        if not res.takeoff:
            raise BenchInputError(f"{path}: the kick does not take off within {args.horizon} s")
        pk = peak_loads(loads, t_end=res.takeoff_time)
        pk_all = peak_loads(loads)
        # the same at a tenth of the rate: how converged the sampled peak is
        _r2, loads2 = kick_joint_loads(plan, P, horizon=float(res.takeoff_time),
                                       sample_rate_hz=args.rate / 10.0, **TIGHT)
        pk_coarse = peak_loads(loads2)
        check = _oracle_check(plan, res, loads)
        tr = res.trajectory
        mag = loads.magnitude
        tb, mb, fb = _binned_max(tr.t, mag, loads.f_N, SERIES_BIN_S)
        tp = pk.time[0]
        zsel = (tr.t >= tp - ZOOM_HALF_S) & (tr.t <= tp + ZOOM_HALF_S)
        kick = {"takeoff_velocity": res.takeoff_velocity, "takeoff_time": res.takeoff_time,
                "contact_start": res.contact_start, "J": plan.J, "t_f": plan.t_f,
                "peak_normal_force": res.peak_normal_force, "plan": str(path)}
        rec = {
            "label": label, "kick": kick, "sample_rate_hz": args.rate,
            "tolerances": TIGHT, "peaks": pk.to_json_dict(),
            "peaks_whole_horizon": pk_all.to_json_dict(),
            "peaks_at_tenth_rate": pk_coarse.to_json_dict(), "checks": check,
            "series": {"t": _g7(tb), "magnitude": np.asarray(_g7(mb)).reshape(-1, 3).tolist(),
                       "f_N": _g7(fb), "bin_s": SERIES_BIN_S, "note": "max per bin"},
            "zoom": {"t": _g7(tr.t[zsel]), "magnitude": np.asarray(_g7(mag[zsel])).reshape(-1, 3).tolist(),
                     "f_N": _g7(loads.f_N[zsel])},
        }
        out = write_record(Path(args.out_dir) / f"joint_loads_{label}.json", "joint_loads", rec,
                           command=_command())
        rows.append((label, plan, res, pk, pk_all, pk_coarse, check, out, time.perf_counter() - t0))
    print("| kick | v (m/s) | J | peak f_N (N) | ankle (N) | knee (N) | hip (N) | at t (ms) | "
          "peak after take-off (N) | oracle diff / peak | record |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for label, plan, res, pk, pk_all, pk_c, check, out, dt in rows:
        after = max(pk_all.peak) if max(pk_all.peak) > pk.largest else None
        print(f"| {label} | {res.takeoff_velocity:.4f} | {plan.J:.4f} | {pk.peak_f_N:.1f} | "
              + " | ".join(f"{v:.1f}" for v in pk.peak)
              + f" | {pk.time[0] * 1e3:.3f} | {'-' if after is None else f'{after:.1f}'} | "
              f"{check['relative_to_peak']:.1e} | {out} |")
    for label, plan, res, pk, pk_all, pk_c, check, out, dt in rows:
        rel = max(abs(a - b) / a for a, b in zip(pk.peak, pk_c.peak))
        print(f"{label}: peak at {args.rate / 10:g} Hz within {rel:.1e} of {args.rate:g} Hz; "
              f"Euler residual {check['euler_residual_max_nm']:.1e} N m, oracle at "
              f"{check['states']} states {check['max_abs_diff_n']:.1e} N "
              f"({check['stick_samples_skipped']} stick samples not compared); {dt:.1f} s")
    return 0


def _run_plans(folders: list[str]) -> list[tuple[str, Path]]:
    out = []
    for pattern in folders:
        matches = sorted(glob.glob(pattern)) or [pattern]
        for m in matches:
            root = Path(m)
            if not root.exists():
                raise BenchInputError(f"--runs {m}: no such folder")
            found = sorted(root.glob("**/plan.yaml"))
            if not found:
                raise BenchInputError(f"--runs {m}: no plan.yaml below it")
            out.extend((str(root), p) for p in found)
    return out


def posture_cmd(args: argparse.Namespace) -> int:
    from kick_ros.core.design import PRESETS, sample_population
    from kick_ros.core.plan_budget import scale_to_budget
    from kick_ros.core.simulate import evaluate_batch, plan_from_design

    points = []
    t0 = time.perf_counter()
    runs = _run_plans(args.runs)
    for k, (root, path) in enumerate(runs):
        plan = load_plan(path)
        case = str(plan.extra.get("case", "impact"))
        r = posture_at_impact(plan, P)
        if r is None:
            continue
        group = "case1" if case == "impact" else "case2"
        if case == "push" and not r.push:
            group = "case2:strike"
        settings = plan.extra.get("settings") or {}
        if settings.get("knee_bend_min_rad") is not None:
            group += f":knee>={settings['knee_bend_min_rad']:g}"
        if settings.get("joint_force_limit_n") is not None:
            group += f":F<={settings['joint_force_limit_n']:g}"
        points.append({"group": group, "source": str(path), **r.to_json_dict()})
        if (k + 1) % 10 == 0:
            print(f"posture: {k + 1}/{len(runs)} optimised kicks, {time.perf_counter() - t0:.1f} s",
                  flush=True)
    if args.random:
        s = PRESETS["paper"]
        rng = np.random.default_rng(args.seed)
        X = scale_to_budget(sample_population(s, args.random, rng), h=s.harmonics, alpha=args.alpha)
        ev = evaluate_batch(X, h=s.harmonics, params=P)
        took = np.flatnonzero(ev.takeoff & (ev.takeoff_velocity > 0))
        for n, i in enumerate(took):
            r = posture_at_impact(plan_from_design(X[i], s.harmonics), P)
            if r is not None:
                points.append({"group": "random", "source": f"random seed {args.seed} row {int(i)}",
                               **r.to_json_dict()})
            if (n + 1) % 50 == 0:
                print(f"posture: {n + 1}/{took.size} random kicks, {time.perf_counter() - t0:.1f} s",
                      flush=True)
        print(f"random: {took.size} of {args.random} kicks at J = {args.alpha} took off")
    rec = {"points": points, "alpha_random": args.alpha, "seed_random": args.seed,
           "n_random_drawn": args.random,
           "title": "take-off velocity against the posture at the contact start"}
    out = write_record(args.out, "posture", rec, command=_command())
    _posture_table(points)
    print(f"wrote {out} ({len(points)} kicks, {time.perf_counter() - t0:.1f} s)")
    return 0


def posture_table_cmd(args: argparse.Namespace) -> int:
    from kick_ros.core.study_records import StudyRecordError, read_record
    try:
        rec = read_record(args.record)
    except StudyRecordError as exc:
        raise BenchInputError(f"{args.record}: {exc}") from None
    if rec.get("kind") != "posture":
        raise BenchInputError(f"{args.record}: a {rec.get('kind')} record, not a posture record")
    print(f"record made by: {rec.get('command')}")
    _posture_table(rec["points"])
    return 0


def _posture_table(points: list[dict]) -> None:
    groups = sorted({p["group"] for p in points})
    print("| group | kicks | v (m/s) median [min-max] | m_eff / m at contact start, median "
          "[min-max] | sigma_min (m/rad) median [min-max] | knee at contact (rad) median | "
          "Spearman(v, m_eff) | Spearman(v, sigma_min) | toe speed into the wall (m/s), median | "
          "point-mass estimate / v, median [min-max] |")
    print("|---|---:|---|---|---|---:|---:|---:|---:|---|")
    for g in groups:
        sel = [p for p in points if p["group"] == g]
        v = np.array([p["takeoff_velocity"] for p in sel])
        me = np.array([p["m_eff_ratio_impact"] for p in sel])
        sg = np.array([p["sigma_min_impact"] for p in sel])
        kn = np.array([p["knee_impact"] for p in sel])
        hits = [p for p in sel if not p["push"] and p.get("rigid_impact_estimate") is not None
                and p["takeoff_velocity"] > 0.0]
        ratio = np.array([p["rigid_impact_estimate"] / p["takeoff_velocity"] for p in hits])
        speed = np.array([-p["toe_normal_speed_impact"] for p in hits])

        def rng_(a):
            return f"{np.median(a):.3g} [{np.min(a):.3g}-{np.max(a):.3g}]"
        print(f"| {g} | {len(sel)} | {rng_(v)} | {rng_(me)} | {rng_(sg)} | {np.median(kn):.3f} | "
              f"{_spearman(v, me):+.2f} | {_spearman(v, sg):+.2f} | "
              f"{'-' if not hits else f'{np.median(speed):.3g} ({len(hits)} hits)'} | "
              f"{'-' if not hits else rng_(ratio)} |")


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    if a.size < 3:
        return math.nan
    ra = np.argsort(np.argsort(a))
    rb = np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def table_cmd(args: argparse.Namespace) -> int:
    import json

    rows = []
    for pattern in args.folders:
        for m in sorted(glob.glob(pattern)) or [pattern]:
            root = Path(m)
            plan_path = root / "plan.yaml"
            if not plan_path.is_file():
                raise BenchInputError(f"{root}: no plan.yaml (not a kick optimize folder)")
            plan = load_plan(plan_path)
            settings = plan.extra.get("settings", {}) or {}
            bound = settings.get("joint_force_limit_n")
            knee = settings.get("knee_bend_min_rad")
            try:
                summary = json.loads((root / "result.json").read_text())
            except (OSError, ValueError):
                summary = {}
            cmd = summary.get("command")
            con = summary.get("constraints") or {}
            post = posture_at_impact(plan, P)
            if post is None:
                raise BenchInputError(f"{plan_path}: the kick does not take off")
            if "largest_joint_force_tight_n" in con:  # run_optimize's tight re-check
                largest = float(con["largest_joint_force_tight_n"])
                joint = JOINTS[int(np.argmax(con["peak_joint_force_tight_n"]))]
            else:
                res, loads = kick_joint_loads(plan, P, horizon=0.2, sample_rate_hz=args.rate, **TIGHT)
                pk = peak_loads(loads, t_end=res.takeoff_time)
                largest, joint = pk.largest, JOINTS[int(np.argmax(pk.peak))]
            v = summary.get("velocity_tight") or post.takeoff_velocity
            bend = float(plan.phi0[2] - plan.phi0[1])
            rows.append({"root": root, "plan": plan, "v": float(v), "largest": largest,
                         "joint": joint, "bound": bound,
                         "knee": knee, "bend": bend, "post": post, "cmd": cmd,
                         "case": plan.extra.get("case"), "seed": plan.extra.get("seed")})
    free = {(r["case"], r["seed"]): r["v"] for r in rows
            if r["bound"] is None and r["knee"] is None}
    print("| run | case | seed | joint-force bound (N) | knee bend bound (rad) | v tight (m/s) | "
          "loss vs no bound | J | largest joint force (N), joint | knee bend at t = 0 (rad) | "
          "knee at contact start (rad) | m_eff / m at contact start | bound kept |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---|")
    for r in rows:
        post = r["post"]
        kept = ((r["bound"] is None or r["largest"] <= r["bound"])
                and (r["knee"] is None or r["bend"] >= r["knee"] - 1e-12))
        ref = free.get((r["case"], r["seed"]))
        loss = "-" if ref is None or (r["bound"] is None and r["knee"] is None) else \
            f"{(1.0 - r['v'] / ref) * 100:.1f} %"
        bound_s = "-" if r["bound"] is None else f"{r['bound']:g}"
        knee_s = "-" if r["knee"] is None else f"{r['knee']:g}"
        print(f"| {r['root'].name} | {r['case']} | {r['seed']} | {bound_s} | {knee_s} | "
              f"{r['v']:.4f} | {loss} | {r['plan'].J:.4f} | {r['largest']:.1f}, {r['joint']} | "
              f"{r['bend']:.3f} | {post.knee_impact:.3f} | {post.m_eff_ratio_impact:.3f} | "
              f"{'yes' if kept else 'NO'} |")
    for r in rows:
        print(f"{r['root']}: {r['cmd']}")
    return 0


def soft_toe_cmd(args: argparse.Namespace) -> int:
    """Every cell of the given ``kick sweep`` folders (a K grid, optionally a damping): the
    reported plan simulated again at tight tolerance with its cell's robot, v and peak f_N."""
    from kick_ros.core.simulate import simulate
    from kick_ros.sweep.spec import SweepSpecError, load_spec

    points = []
    for folder in args.sweeps:
        root = Path(folder)
        try:
            spec = load_spec(root / "sweep.yaml")
        except SweepSpecError as exc:
            raise BenchInputError(f"{root}: {exc}") from None
        for cell in spec.cells:
            plan_path = root / "runs" / cell.name / "plan.yaml"
            if not plan_path.is_file():
                print(f"soft-toe: {plan_path}: not run yet, skipped", file=sys.stderr)
                continue
            plan = load_plan(plan_path)
            pr = cell.params
            res = simulate(plan, pr, horizon=cell.settings.horizon_s, **TIGHT)
            if not res.takeoff:
                raise BenchInputError(f"{plan_path}: no take-off at tight tolerance")
            push = cell.case == "push"
            tr = simulate(plan, pr, horizon=min(cell.settings.horizon_s, res.takeoff_time * 1.02),
                          sample_rate_hz=args.rate, **TIGHT).trajectory
            pressed = bool(np.all(tr.in_contact[(tr.t > 0) & (tr.t < res.takeoff_time)]))
            peak = float(np.max(tr.f_N))  # sampled (the damped force peaks off the g_N minimum)
            if pr.contact_damping_s_per_m == 0.0:  # the kernel's, at the located g_N minimum
                peak = max(peak, float(res.peak_normal_force))
            points.append({
                "case": cell.case, "seed": cell.seed, "K": pr.contact_stiffness_n_per_m,
                "c_HC": pr.contact_damping_s_per_m, "velocity": res.takeoff_velocity,
                "peak_f_N": peak,
                "contact_s": res.takeoff_time - (res.contact_start or 0.0),
                "takeoff_time": res.takeoff_time, "J": plan.J,
                "motion": ("pressed push" if pressed else "strike") if push else "hit",
                "source": str(plan_path)})
    if not points:
        raise BenchInputError("no run folder with a plan in the given sweeps")
    rec = {"points": points, "sample_rate_hz": args.rate, "tolerances": TIGHT,
           "title": "take-off velocity and peak normal force against the contact stiffness"}
    out = write_record(args.out, "soft_toe", rec, command=_command())
    _soft_toe_table(points)
    print(f"wrote {out} ({len(points)} runs)")
    return 0


def pareto_front(points: list[dict]) -> list[dict]:
    """The kicks no other kick beats on both counts (higher v, lower peak f_N), by peak."""
    pts = sorted(points, key=lambda p: (p["peak_f_N"], -p["velocity"]))
    front, best = [], -math.inf
    for p in pts:
        if p["velocity"] > best:
            front.append(p)
            best = p["velocity"]
    return front


def _soft_toe_table(points: list[dict]) -> None:
    print("| case (motion) | K (N/m) | c_HC (s/m) | runs | v best (m/s) | v median | peak f_N of "
          "the best (N) | contact of the best (ms) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    keys = sorted({(p["case"], p["motion"], p["K"], p["c_HC"]) for p in points})
    for case, motion, K, c in keys:
        sel = [p for p in points if (p["case"], p["motion"], p["K"], p["c_HC"]) == (case, motion, K, c)]
        b = max(sel, key=lambda p: p["velocity"])
        v = np.array([p["velocity"] for p in sel])
        print(f"| {case} ({motion}) | {K:.3g} | {c:g} | {len(sel)} | {b['velocity']:.4f} | "
              f"{np.median(v):.4f} | {b['peak_f_N']:.1f} | {b['contact_s'] * 1e3:.2f} |")
    for case in ("impact", "push"):
        sel = [p for p in points if p["case"] == case and p["motion"] != "strike"]
        if not sel:
            continue
        front = pareto_front(sel)
        print(f"{case}: Pareto front (peak f_N N, v m/s, K, c_HC): " + ", ".join(
            f"({p['peak_f_N']:.0f}, {p['velocity']:.4f}, {p['K']:.3g}, {p['c_HC']:g})" for p in front))


def contacts_cmd(args: argparse.Namespace) -> int:
    """Every contact of each plan within the horizon (tight tolerance, dense samples): when,
    how hard, and dG_y/dt after it; the first-take-off and the last-contact velocities."""
    from kick_ros.core.simulate import simulate

    print("| plan | contact | from (ms) | to (ms) | peak f_N (N) | dG_y/dt after (m/s) |")
    print("|---|---:|---:|---:|---:|---:|")
    summary = []
    for path in args.plans:
        plan = load_plan(path)
        tr = simulate(plan, P, horizon=args.horizon, sample_rate_hz=args.rate, **TIGHT).trajectory
        ic = tr.in_contact.astype(int)
        starts = list(np.flatnonzero(np.diff(ic) == 1) + 1)
        if ic[0]:
            starts.insert(0, 0)
        ends = np.flatnonzero(np.diff(ic) == -1) + 1
        for k, a in enumerate(starts):
            later = ends[ends > a]
            b = int(later[0]) if later.size else ic.size - 1
            print(f"| {path} | {k + 1} | {tr.t[a] * 1e3:.3f} | {tr.t[b] * 1e3:.3f} | "
                  f"{np.max(tr.f_N[a:b + 1]):.1f} | {tr.dG_y[b]:.4f} |")
        first = simulate(plan, P, horizon=args.horizon, **TIGHT)
        last = simulate(plan, P, horizon=args.horizon, last_contact=True, **TIGHT)
        summary.append((path, len(starts), first, last))
        if args.record and path == args.plans[0]:
            from kick_ros.core.model import body_points
            cons = []
            for a in starts:
                later = ends[ends > a]
                b = int(later[0]) if later.size else ic.size - 1
                cons.append({"from_s": float(tr.t[a]), "to_s": float(tr.t[b]),
                             "peak_f_N": float(np.max(tr.f_N[a:b + 1])),
                             "dG_y_after": float(tr.dG_y[b])})
            at = [0.0] + [c["from_s"] for c in cons] + ([last.takeoff_time] if last.takeoff else [])
            z = np.column_stack([tr.y4, tr.phi])
            legs = [{"t": float(t), "points": body_points(P, z[int(np.argmin(np.abs(tr.t - t)))]).tolist()}
                    for t in at]
            tb, _mb, fb = _binned_max(tr.t, np.zeros((tr.t.size, 1)), tr.f_N, SERIES_BIN_S)
            idx = np.searchsorted(tr.t, tb)
            rec = {"label": Path(path).stem, "horizon_s": args.horizon, "J": plan.J,
                   "first_takeoff": {"t": first.takeoff_time, "v": first.takeoff_velocity},
                   "last_takeoff": {"t": last.takeoff_time, "v": last.takeoff_velocity},
                   "contacts": cons, "legs": legs,
                   "series": {"t": _g7(tb), "f_N": _g7(fb), "dG_y": _g7(tr.dG_y[idx]),
                              "bin_s": SERIES_BIN_S, "note": "f_N: max per bin"},
                   "title": f"{Path(path).stem}: {len(cons)} contacts, judged after the last"}
            out = write_record(args.record, "repeated_hits", rec, command=_command())
            print(f"wrote {out}")
    for path, n, first, last in summary:
        v1 = "none" if not first.takeoff else f"{first.takeoff_velocity:.4f} m/s at {first.takeoff_time * 1e3:.2f} ms"
        v2 = ("none (on the wall at the horizon)" if not last.takeoff
              else f"{last.takeoff_velocity:.4f} m/s at {last.takeoff_time * 1e3:.2f} ms")
        print(f"{path}: {n} contacts in {args.horizon:g} s; first take-off {v1}; after the last "
              f"contact {v2}")
    return 0


def _command() -> str:
    return " ".join(shlex.quote(a) for a in [".venv/bin/python", "bench/open_questions.py", *sys.argv[1:]])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("joint-loads", help="joint forces of plans: records and the peak table")
    a.add_argument("plans", nargs="+", help="plan files")
    a.add_argument("--labels", nargs="+", default=None, help="a name per plan (record names)")
    a.add_argument("--out-dir", default="results/open_questions")
    a.add_argument("--horizon", type=float, default=0.2, help="s (default 0.2)")
    a.add_argument("--rate", type=float, default=2e6, help="sample rate, Hz (default 2e6)")
    a.set_defaults(func=joint_loads_cmd)
    b = sub.add_parser("posture", help="effective mass and singularity at impact over many kicks")
    b.add_argument("--runs", nargs="*", default=[], help="folders (globs) holding plan.yaml files")
    b.add_argument("--random", type=int, default=0, help="random kicks to draw (default 0)")
    b.add_argument("--seed", type=int, default=1, help="seed of the random kicks")
    b.add_argument("--alpha", type=float, default=0.12, help="J of the random kicks (exact)")
    b.add_argument("--out", default="results/open_questions/posture.json")
    b.set_defaults(func=posture_cmd)
    d = sub.add_parser("posture-table", help="the posture table again from a stored record")
    d.add_argument("record", help="a posture record (.json) written by the posture sub-command")
    d.set_defaults(func=posture_table_cmd)
    e = sub.add_parser("soft-toe", help="kick sweep folders over K (and c_HC): v and peak "
                       "f_N of every cell at tight tolerance, the Pareto front")
    e.add_argument("sweeps", nargs="+", help="kick sweep output folders (with sweep.yaml)")
    e.add_argument("--rate", type=float, default=2e6, help="sample rate of the peak, Hz")
    e.add_argument("--out", default="results/open_questions/soft_toe.json")
    e.set_defaults(func=soft_toe_cmd)
    f = sub.add_parser("contacts", help="every contact of plans within a horizon (repeated hits)")
    f.add_argument("plans", nargs="+", help="plan files")
    f.add_argument("--horizon", type=float, default=0.3, help="s (default 0.3)")
    f.add_argument("--rate", type=float, default=1e6, help="sample rate, Hz (default 1e6)")
    f.add_argument("--record", default=None, help="write the first plan's contacts as a "
                   "repeated_hits record (.json, drawn by kick plot)")
    f.set_defaults(func=contacts_cmd)
    c = sub.add_parser("table", help="constrained runs: the tight re-check of each run's "
                       "result.json (the joint force simulated here when the run has no bound)")
    c.add_argument("folders", nargs="+", help="kick optimize folders (globs)")
    c.add_argument("--rate", type=float, default=2e6, help="sample rate of the re-check, Hz")
    c.set_defaults(func=table_cmd)
    args = ap.parse_args(argv)
    for key in ("rate", "horizon", "alpha"):
        v = getattr(args, key, None)
        if v is not None and not (v > 0 and math.isfinite(v)):
            print(f"open_questions: --{key}: must be a positive number, got {v}", file=sys.stderr)
            return 2
    if getattr(args, "random", 0) < 0:
        print(f"open_questions: --random: must be >= 0, got {args.random}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except KickError as exc:
        print(f"open_questions: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
