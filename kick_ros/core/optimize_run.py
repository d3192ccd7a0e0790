"""One optimiser run end to end: the fast simulator as the DE's evaluator, a tight re-check of
the final best few, the run's files (plan.yaml, history.csv, result.json) and a result cache.

The DE (:mod:`.de`) only sees a batch evaluator, ``X (n, 3h+4) -> results`` (the
:class:`KickEvaluator` here wraps :func:`kick_ros.core.simulate.evaluate_batch`), so a
distributed engine can replace the evaluator without touching the DE.

Re-check: an optimiser is drawn to every hole in event detection, so before a velocity is
reported the final population's best few (valid) individuals are simulated again at tight
tolerance (:data:`TIGHT_RTOL`, :data:`TIGHT_ATOL`, :data:`TIGHT_HMAX_S`). A candidate
survives when it still takes off, its velocity agrees with the loose one to
:data:`RECHECK_AGREEMENT` (relative) and, in Case 2, it still keeps dphi1/dt < 0. The
reported plan is the best survivor in the DE's order; its ``score`` is the velocity at the
default tolerances (what ``kick simulate`` prints), ``score_tight`` the re-checked one.

Units: SI (m/s, s, N^2 m^2 s, rad).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .. import __version__
from .plan_budget import torque_consumption
from .de import GenerationInfo, OptimizeResult, kick_cost, optimize, write_history_csv
from .design import OptimizerSettings
from .errors import OptimizeOutputError, OptimizerSettingsError, PlanError
from .params import RobotParams
from .plan import KickPlan, load_plan, save_plan
from .simulate import (BATCH_ATOL, BATCH_RTOL, DEFAULT_ATOL, DEFAULT_HMAX_S, DEFAULT_RTOL,
                       BatchResult, evaluate_batch, simulate)

__all__ = ["TIGHT_RTOL", "TIGHT_ATOL", "TIGHT_HMAX_S", "RECHECK_AGREEMENT", "RECHECK_TOP",
           "PLAN_FILE", "HISTORY_FILE", "RESULT_FILE", "KickEvaluator", "RecheckedCandidate",
           "RecheckReport", "recheck_candidates", "recheck_result", "kick_motion",
           "RunOutcome", "run_optimize", "write_run", "ResultCache", "cache_key",
           "plan_source", "plan_source_folder"]

#: Tolerances of the re-check (the simulator's defaults are rtol 1e-8, atol 1e-10, hmax 1 ms).
TIGHT_RTOL = 1e-11
TIGHT_ATOL = 1e-13
TIGHT_HMAX_S = 1e-4
#: A candidate survives when |v_tight - v_loose| <= RECHECK_AGREEMENT * |v_loose|.
RECHECK_AGREEMENT = 1e-5
#: How many of the final best are re-checked.
RECHECK_TOP = 5
PLAN_FILE = "plan.yaml"
HISTORY_FILE = "history.csv"
RESULT_FILE = "result.json"


class KickEvaluator:
    """The population-to-results interface of the DE: ``X (n, 3h+4) -> BatchResult``.

    Wraps :func:`kick_ros.core.simulate.evaluate_batch` (numba threads, deterministic per
    row whatever ``workers``) and counts the kicks and the seconds spent simulating.
    """

    def __init__(self, *, h: int, params: RobotParams | None = None, horizon: float = 0.2,
                 workers: int | None = None, rtol: float = BATCH_RTOL,
                 atol: float = BATCH_ATOL, hmax: float = DEFAULT_HMAX_S,
                 stop_when_dphi1_positive: bool = False) -> None:
        self.h = int(h)
        self.params = params or RobotParams()
        self.horizon = float(horizon)
        self.workers = workers
        self.rtol, self.atol, self.hmax = float(rtol), float(atol), float(hmax)
        self.stop_when_dphi1_positive = bool(stop_when_dphi1_positive)
        self.n_kicks = 0
        self.n_calls = 0
        self.seconds = 0.0

    def __call__(self, X: np.ndarray) -> BatchResult:
        t0 = time.perf_counter()
        out = self._evaluate(X)
        self.seconds += time.perf_counter() - t0
        self.n_kicks += int(np.shape(X)[0])
        self.n_calls += 1
        return out

    def _evaluate(self, X: np.ndarray) -> BatchResult:
        """The batch itself; a distributed evaluator overrides this (same rows, same results)."""
        return evaluate_batch(X, h=self.h, params=self.params, horizon=self.horizon,
                              workers=self.workers, rtol=self.rtol, atol=self.atol, hmax=self.hmax,
                              stop_when_dphi1_positive=self.stop_when_dphi1_positive)

    @property
    def kicks_per_second(self) -> float:
        """Simulated kicks per second of simulation time (nan before the first call)."""
        return self.n_kicks / self.seconds if self.seconds > 0.0 else math.nan


# --- the tight re-check -----------------------------------------------------------------

@dataclass(frozen=True)
class RecheckedCandidate:
    """One of the final best, simulated again at tight tolerance.

    Attributes:
        rank: position in the DE's order (0 = the DE's best).
        index: row in the final population.
        x: design vector (3h+4,).
        J: torque consumption, N^2 m^2 s.
        loose_velocity, tight_velocity: take-off velocity in m/s at the run's and at the tight
            tolerances (tight nan without take-off).
        loose_takeoff_time, tight_takeoff_time: s.
        tight_max_dphi1: rad/s, max of dphi1/dt up to take-off at tight tolerance.
        relative_difference: |v_tight - v_loose| / |v_loose| (inf without tight take-off).
        survived: passed the re-check. reason: why not ("" if it survived).
    """

    rank: int
    index: int
    x: np.ndarray
    J: float
    loose_velocity: float
    tight_velocity: float
    loose_takeoff_time: float
    tight_takeoff_time: float
    tight_max_dphi1: float
    relative_difference: float
    survived: bool
    reason: str

    def to_json_dict(self) -> dict[str, Any]:
        return {"rank": self.rank, "index": self.index, "J": self.J,
                "loose_velocity": _num(self.loose_velocity), "tight_velocity": _num(self.tight_velocity),
                "loose_takeoff_time": _num(self.loose_takeoff_time),
                "tight_takeoff_time": _num(self.tight_takeoff_time),
                "tight_max_dphi1": _num(self.tight_max_dphi1),
                "relative_difference": _num(self.relative_difference),
                "survived": self.survived, "reason": self.reason}


@dataclass(frozen=True)
class RecheckReport:
    """Outcome of the re-check: every candidate tried and the chosen one (None if none survived).

    ``skipped`` is set when the re-check was interrupted or there was no valid individual.
    """

    candidates: list[RecheckedCandidate]
    chosen: RecheckedCandidate | None
    rtol: float
    atol: float
    hmax: float
    agreement: float
    skipped: str = ""

    @property
    def dropped(self) -> list[RecheckedCandidate]:
        return [c for c in self.candidates if not c.survived]

    def to_json_dict(self) -> dict[str, Any]:
        return {"rtol": self.rtol, "atol": self.atol, "hmax": self.hmax, "agreement": self.agreement,
                "skipped": self.skipped, "chosen_rank": None if self.chosen is None else self.chosen.rank,
                "candidates": [c.to_json_dict() for c in self.candidates]}


def recheck_candidates(X: np.ndarray, loose_velocity: Sequence[float],
                       loose_takeoff_time: Sequence[float], *, case: str, h: int,
                       params: RobotParams | None = None, horizon: float = 0.2,
                       workers: int | None = None, rtol: float = TIGHT_RTOL,
                       atol: float = TIGHT_ATOL, hmax: float = TIGHT_HMAX_S,
                       agreement: float = RECHECK_AGREEMENT, indices: Sequence[int] | None = None,
                       ) -> list[RecheckedCandidate]:
    """Simulate the rows of ``X`` at tight tolerance and judge each against its loose velocity."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    n = X.shape[0]
    if n == 0:
        return []
    tight = evaluate_batch(X, h=h, params=params, horizon=horizon, workers=workers, rtol=rtol,
                           atol=atol, hmax=hmax)
    cost = kick_cost(tight.takeoff, tight.takeoff_velocity, tight.max_dphi1, case=case)
    J = torque_consumption(X, h=h)
    out = []
    for r in range(n):
        vl, vt = float(loose_velocity[r]), float(tight.takeoff_velocity[r])
        if not bool(tight.takeoff[r]):
            rel, ok, why = math.inf, False, "no take-off at tight tolerance"
        else:
            rel = abs(vt - vl) / abs(vl) if vl != 0.0 else math.inf
            ok = rel <= agreement and cost[r] < 0.0
            if rel > agreement:
                why = f"velocity differs by {rel:.2e} relative at tight tolerance"
            elif not cost[r] < 0.0:
                why = ("breaks dphi1/dt < 0 at tight tolerance" if case == "push"
                       else "not a real kick at tight tolerance")
            else:
                why = ""
        out.append(RecheckedCandidate(
            rank=r, index=int(indices[r]) if indices is not None else r, x=X[r].copy(), J=float(J[r]),
            loose_velocity=vl, tight_velocity=vt if bool(tight.takeoff[r]) else math.nan,
            loose_takeoff_time=float(loose_takeoff_time[r]),
            tight_takeoff_time=float(tight.takeoff_time[r]), tight_max_dphi1=float(tight.max_dphi1[r]),
            relative_difference=rel, survived=bool(ok), reason=why))
    return out


def recheck_result(result: OptimizeResult, *, k: int = RECHECK_TOP, params: RobotParams | None = None,
                   workers: int | None = None, rtol: float = TIGHT_RTOL, atol: float = TIGHT_ATOL,
                   hmax: float = TIGHT_HMAX_S, agreement: float = RECHECK_AGREEMENT) -> RecheckReport:
    """Re-check the k best valid individuals of the final population (duplicates once).

    If none of them survives, the rest of the valid individuals are tried in order, so the
    report names the best that survives, if any does.
    """
    if k < 1:
        raise OptimizerSettingsError(f"recheck_top: must be >= 1, got {k}")
    order = result.top(result.population.shape[0])
    # the same design vector may sit in several slots: check it once
    _, first = np.unique(result.population[order], axis=0, return_index=True)
    order = order[np.sort(first)]
    mk = lambda cands: RecheckReport(cands, next((c for c in cands if c.survived), None),
                                     rtol, atol, hmax, agreement)
    if order.size == 0:
        return RecheckReport([], None, rtol, atol, hmax, agreement,
                             skipped="no valid individual in the final population")
    s = result.settings
    tt = _population_takeoff_times(result)
    candidates: list[RecheckedCandidate] = []
    for chunk in (order[:k], order[k:]):
        if chunk.size == 0:
            break
        got = recheck_candidates(result.population[chunk], result.population_velocity[chunk],
                                 tt[chunk], case=result.case, h=s.harmonics, params=params,
                                 horizon=s.horizon_s, workers=workers, rtol=rtol, atol=atol,
                                 hmax=hmax, agreement=agreement, indices=chunk)
        base = len(candidates)
        candidates += [replace(c, rank=base + c.rank) for c in got]
        if any(c.survived for c in got):
            break
    return mk(candidates)


def _population_takeoff_times(result: OptimizeResult) -> np.ndarray:
    tt = result.population_takeoff_time
    if np.size(tt) != result.population.shape[0]:
        return np.full(result.population.shape[0], math.nan)
    return np.asarray(tt, dtype=float)


# --- describing a kick -------------------------------------------------------------------

def kick_motion(plan: KickPlan, params: RobotParams | None = None, *, horizon: float = 0.2,
                samples_to_takeoff: int = 4000) -> dict[str, Any]:
    """The facts of a kick that say whether it is the paper's motion (one JSON-ready dict).

    Keys: ``takeoff``, ``takeoff_time`` (s), ``takeoff_velocity`` (m/s), ``G_y_at_0_2`` (m),
    ``J``, ``contact_start`` (s), ``peak_normal_force`` (N), ``max_dphi1`` (rad/s), and from a
    trajectory sampled exactly at take-off: ``ankle_angle_change`` = theta_1(t_to) -
    theta_1(0) (rad, theta_1 = phi_1 - phi_2, counter-clockwise positive),
    ``ankle_turns`` (that over 2 pi), ``phi1_change`` = phi_1(t_to) - phi_1(0) (rad),
    ``contact_throughout`` (the toe pressed on the wall at every sample of [0, t_to)),
    ``first_contact_after_0`` (s, first sample time of a contact after a free start; None).
    """
    base = simulate(plan, params, horizon=horizon)
    out: dict[str, Any] = base.to_json_dict()
    keep = ("takeoff", "takeoff_time", "takeoff_velocity", "G_y_at_0_2", "J", "contact_start",
            "peak_normal_force", "max_dphi1", "min_dphi1", "status")
    out = {k: out[k] for k in keep}
    out.update(ankle_angle_change=None, ankle_turns=None, phi1_change=None,
               contact_throughout=None)
    if not base.takeoff:
        return out
    t_to = float(base.takeoff_time)
    rate = samples_to_takeoff / t_to
    # sample a little past the take-off only (a take-off at 3 ms would otherwise mean 3e5
    # samples up to the horizon); the scalars above come from the run to the horizon
    full = simulate(plan, params, horizon=min(horizon, 1.05 * t_to + 1e-4), sample_rate_hz=rate)
    tr = full.trajectory
    assert tr is not None
    i_to = int(np.argmin(np.abs(tr.t - t_to)))
    d_theta1 = float(tr.theta[i_to, 0] - tr.theta[0, 0])
    out.update(
        ankle_angle_change=d_theta1, ankle_turns=d_theta1 / (2.0 * math.pi),
        phi1_change=float(tr.phi[i_to, 0] - tr.phi[0, 0]),
        contact_throughout=bool(np.all(tr.in_contact[:i_to])),
        sample_at_takeoff=float(tr.t[i_to]))
    return out


# --- a whole run -------------------------------------------------------------------------

@dataclass
class RunOutcome:
    """Everything one run produced (paths are None until written).

    ``plan`` is the reported plan (the best survivor of the re-check, else the DE's best,
    marked ``recheck_passed: false``); ``wall_time_s`` the whole run, DE plus re-check.
    """

    result: OptimizeResult
    recheck: RecheckReport
    plan: KickPlan
    velocity: float
    J: float
    wall_time_s: float
    de_time_s: float
    evaluator: KickEvaluator
    motion: dict[str, Any] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)


def run_optimize(case: str, settings: OptimizerSettings, *, seed: int | None,
                 workers: int | None = None, params: RobotParams | None = None,
                 progress: Callable[[GenerationInfo], None] | None = None,
                 out_dir: str | Path | None = None, recheck_top: int = RECHECK_TOP,
                 evaluator: Callable[[np.ndarray], Any] | None = None,
                 push_early_stop: bool = True, command: str | None = None) -> RunOutcome:
    """Run the DE on one case, re-check the best few at tight tolerance, write the files.

    Args:
        case: ``"impact"`` or ``"push"``.
        settings: optimiser settings (a preset, possibly modified).
        seed: generator seed (None: drawn and recorded).
        workers: simulator threads (None: numba's default, all cores).
        params: robot parameters (default: the paper's).
        progress: called after every generation.
        out_dir: where to write plan.yaml, history.csv and result.json (None: nothing written).
        recheck_top: how many of the final best to re-check.
        evaluator: replaces the default :class:`KickEvaluator` (same contract).
        push_early_stop: in Case 2, stop a kick's simulation at the first dphi1/dt > 0 (it
            is penalised whatever follows; the DE's ranking, hence the run, is the same bit
            for bit as without, see :func:`kick_ros.core.de.kick_cost`).
        command: the command line, recorded in the outputs.

    The reported ``score`` is the take-off velocity of :func:`kick_ros.core.simulate.simulate`
    at its default tolerances (what ``kick simulate`` prints for plan.yaml); ``score_de`` the
    value the DE saw (screening tolerances), ``score_tight`` the re-check's.

    A Ctrl-C during the DE ends it with the best of the last complete generation (the DE
    catches it); a Ctrl-C during the re-check skips the rest of it. Either way the files
    are written.
    """
    params = params or RobotParams()
    ev = evaluator if evaluator is not None else KickEvaluator(
        h=settings.harmonics, params=params, horizon=settings.horizon_s, workers=workers,
        stop_when_dphi1_positive=push_early_stop and case == "push")
    t0 = time.perf_counter()
    result = optimize(ev, settings, case=case, seed=seed, progress=progress)
    t_de = time.perf_counter() - t0
    try:
        report = recheck_result(result, k=recheck_top, params=params, workers=workers)
    except KeyboardInterrupt:
        report = RecheckReport([], None, TIGHT_RTOL, TIGHT_ATOL, TIGHT_HMAX_S, RECHECK_AGREEMENT,
                               skipped="interrupted")
    wall = time.perf_counter() - t0
    outcome = _outcome(result, report, ev, params, wall, t_de, command)
    if out_dir is not None:
        write_run(outcome, out_dir)
    return outcome


def _outcome(result: OptimizeResult, report: RecheckReport, ev: Any, params: RobotParams,
             wall: float, t_de: float, command: str | None) -> RunOutcome:
    s = result.settings
    chosen = report.chosen
    if chosen is not None:
        x, v_de, vt, valid = chosen.x, chosen.loose_velocity, chosen.tight_velocity, True
    else:
        x, v_de, vt, valid = result.x, result.velocity, math.nan, result.valid
    J = float(torque_consumption(x, h=s.harmonics)[0])
    bare = s.layout.to_plan(x)
    motion = kick_motion(bare, params, horizon=s.horizon_s)
    v = motion["takeoff_velocity"] if motion["takeoff"] else math.nan
    valid = valid and math.isfinite(v)
    if result.case == "push":  # the reported plan must keep (20) in kick simulate too
        md = motion["max_dphi1"]
        valid = valid and md is not None and md < 0.0
    extra: dict[str, Any] = {
        "case": result.case,
        "score": _num(v) if valid else None,
        "score_de": _num(v_de),
        "score_tight": _num(vt),
        "J": J,
        "takeoff_time": motion["takeoff_time"],
        "G_y_at_0_2": motion["G_y_at_0_2"],
        "seed": int(result.seed),
        "recheck_passed": chosen is not None,
        "optimizer": "differential evolution best/1/bin (paper section III)",
        "preset": s.name,
        "generations_completed": int(result.generations_completed),
        "n_simulations": int(result.n_simulations),
        "interrupted": bool(result.interrupted),
        "kick_ros_version": __version__,
        "settings": s.to_mapping(),
    }
    plan = s.layout.to_plan(x, extra)
    kps = getattr(ev, "kicks_per_second", math.nan)
    summary = {
        "case": result.case, "seed": int(result.seed), "preset": s.name,
        "velocity": _num(v) if valid else None, "velocity_de": _num(v_de),
        "velocity_tight": _num(vt), "J": J, "alpha": s.alpha, "J_minus_alpha": J - s.alpha,
        "t_f": float(x[s.layout.t_f]), "phi0": [float(p) for p in x[s.layout.phi0]],
        "takeoff_time": motion["takeoff_time"], "G_y_at_0_2": motion["G_y_at_0_2"],
        "valid": bool(valid), "recheck_passed": chosen is not None,
        "de_best_velocity": _num(result.velocity), "interrupted": bool(result.interrupted),
        "generations_completed": int(result.generations_completed),
        "n_simulations": int(result.n_simulations),
        "wall_time_s": wall, "de_time_s": t_de,
        "simulation_time_s": _num(getattr(ev, "seconds", math.nan)),
        "kicks_per_second": _num(kps), "workers": getattr(ev, "workers", None),
        "push_early_stop": bool(getattr(ev, "stop_when_dphi1_positive", False)),
        "command": command, "settings": s.to_mapping(), "motion": motion,
        "recheck": report.to_json_dict(), "kick_ros_version": __version__,
    }
    return RunOutcome(result=result, recheck=report, plan=plan, velocity=float(v) if valid else math.nan,
                      J=J, wall_time_s=wall, de_time_s=t_de, evaluator=ev, motion=motion,
                      summary=summary)


def write_run(outcome: RunOutcome, out_dir: str | Path) -> dict[str, Path]:
    """Write DIR/plan.yaml (first: the one file that must exist), history.csv, result.json."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        paths = {"plan": save_plan(outcome.plan, out / PLAN_FILE),
                 "history": write_history_csv(out / HISTORY_FILE, outcome.result.history)}
        res = out / RESULT_FILE
        tmp = res.with_name(res.name + ".tmp")
        tmp.write_text(json.dumps(outcome.summary, indent=2, allow_nan=False) + "\n")
        tmp.replace(res)
        paths["result"] = res
    except OSError as exc:
        raise OptimizeOutputError(f"--out {out}: cannot write the run's files "
                                  f"({exc.strerror or exc})") from None
    outcome.paths = paths
    return paths


def _num(v: Any) -> float | None:
    """A float for JSON/YAML, None for nan/inf/None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# --- a cache of finished runs, keyed by everything that decides the result -----------------

CACHE_FORMAT = 1


def cache_key(case: str, settings: OptimizerSettings, seed: int, params: RobotParams | None = None,
              *, recheck_top: int = RECHECK_TOP) -> str:
    """Hex digest of the inputs that decide a run's result (case, settings, seed, robot,
    simulator tolerances, re-check, code version). The worker count is not part of it: the
    result does not depend on it."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptimizerSettingsError(f"seed: a cached run needs a non-negative integer seed, got {seed!r}")
    doc = {"format": CACHE_FORMAT, "version": __version__, "case": case,
           "settings": {k: v for k, v in settings.to_mapping().items() if k != "name"},
           "seed": int(seed), "params": (params or RobotParams()).to_mapping(),
           "sim": [BATCH_RTOL, BATCH_ATOL, DEFAULT_RTOL, DEFAULT_ATOL, DEFAULT_HMAX_S],
           "recheck": [recheck_top, TIGHT_RTOL, TIGHT_ATOL, TIGHT_HMAX_S, RECHECK_AGREEMENT]}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class ResultCache:
    """Finished runs on disk, ``ROOT/<cache_key>/{plan.yaml,history.csv,result.json}``.

    Only complete, uninterrupted runs are stored. For the optimiser node: ``get_or_run``
    returns the cached plan when the settings match, else runs and stores.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key

    def lookup(self, key: str) -> KickPlan | None:
        """The cached plan for ``key``, or None (missing or unreadable entries are misses)."""
        d = self.path(key)
        try:
            doc = json.loads((d / RESULT_FILE).read_text())
            if doc.get("interrupted") or doc.get("cache_key") != key:
                return None
            return load_plan(d / PLAN_FILE)
        except (OSError, ValueError, PlanError):  # missing or damaged: a miss, not a crash
            return None

    def store(self, key: str, outcome: RunOutcome) -> Path | None:
        """Store a finished run (interrupted runs are not stored). Returns its folder."""
        if outcome.result.interrupted:
            return None
        outcome.summary["cache_key"] = key
        d = self.path(key)
        tmp = self.root / f".{key}.{os.getpid()}.tmp"
        write_run(outcome, tmp)
        try:
            if d.exists():
                import shutil
                shutil.rmtree(d)
            tmp.replace(d)
        except OSError as exc:
            raise OptimizeOutputError(f"cache {self.root}: cannot store a run ({exc.strerror or exc})") from None
        return d

    def get_or_run(self, case: str, settings: OptimizerSettings, *, seed: int,
                   params: RobotParams | None = None, workers: int | None = None,
                   progress: Callable[[GenerationInfo], None] | None = None,
                   ) -> tuple[KickPlan, bool]:
        """(plan, hit): the cached plan if there is one, else a fresh run (stored)."""
        key = cache_key(case, settings, seed, params)
        plan = self.lookup(key)
        if plan is not None:
            return plan, True
        outcome = run_optimize(case, settings, seed=seed, workers=workers, params=params,
                               progress=progress)
        self.store(key, outcome)
        return outcome.plan, False


def plan_source(folder: str | os.PathLike[str], *, cached: bool) -> str:
    """How the optimiser node reports where its plan came from (``plan_source`` of its
    summary): ``"cache <folder>"`` or ``"DE run <folder>"``, the run's result folder."""
    return f"{'cache' if cached else 'DE run'} {folder}"


def plan_source_folder(source: Any) -> Path | None:
    """The result folder a :func:`plan_source` text names, if it names one that exists."""
    m = re.fullmatch(r"(?:DE run|cache) (.+)", source.strip()) if isinstance(source, str) \
        else None
    folder = Path(m.group(1)) if m else None
    return folder if folder is not None and folder.is_dir() else None


