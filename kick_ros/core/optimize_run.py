"""One optimiser run end to end: the DE over the fast simulator (:mod:`.evaluator`), the
tight re-check of the final best few (:mod:`.recheck`), the facts of the reported kick
(:mod:`.kick_motion`) and, when asked, the run's folder (:mod:`.run_folder`).

The reported plan is the best survivor of the re-check in the DE's order; its ``score`` is
the velocity at the default tolerances (what ``kick simulate`` prints), ``score_tight`` the
re-checked one.

Units: SI (m/s, s, N^2 m^2 s, rad).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from .de import OptimizeResult, optimize
from .de_history import GenerationInfo
from .design import OptimizerSettings
from .evaluator import KickEvaluator
from .json_values import finite_or_none
from .kick_motion import kick_motion
from .params import RobotParams
from .plan import KickPlan
from .plan_budget import torque_consumption
from .recheck import (RECHECK_AGREEMENT, RECHECK_TOP, TIGHT_ATOL, TIGHT_HMAX_S, TIGHT_RTOL,
                      RecheckReport, recheck_result)
from .run_folder import write_run

__all__ = ["RunOutcome", "run_optimize"]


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
                 push_early_stop: bool = True, command: str | None = None,
                 screen: tuple[Callable[[np.ndarray], Any], Any] | None = None) -> RunOutcome:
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
            for bit as without, see :func:`kick_ros.core.kick_objective.kick_cost`).
        command: the command line, recorded in the outputs.
        screen: (a screening evaluator, its :class:`kick_ros.core.kick_objective.ScreenBounds`)
            for the DE (:func:`kick_ros.core.de.optimize`); None: the evaluator alone.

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
        stop_when_dphi1_positive=push_early_stop and case == "push",
        last_contact=settings.last_contact, method=settings.kernel)
    from .kick_constraints import KickConstraints

    constraints = KickConstraints(settings, params)
    t0 = time.perf_counter()
    result = optimize(ev, settings, case=case, seed=seed, progress=progress, screen=screen,
                      refine=constraints if constraints.active else None)
    t_de = time.perf_counter() - t0
    try:
        report = recheck_result(result, k=recheck_top, params=params, workers=workers)
    except KeyboardInterrupt:
        report = RecheckReport([], None, TIGHT_RTOL, TIGHT_ATOL, TIGHT_HMAX_S, RECHECK_AGREEMENT,
                               skipped="interrupted")
    wall = time.perf_counter() - t0
    outcome = _outcome(result, report, ev, params, wall, t_de, command)
    if constraints.active:  # the reported kick's bounds, at tight tolerance
        x = report.chosen.x if report.chosen is not None else result.x
        outcome.summary["constraints"] = constraints.recheck(
            x, takeoff_time=outcome.motion.get("takeoff_time"))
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
    motion = kick_motion(bare, params, horizon=s.horizon_s, last_contact=s.last_contact)
    v = motion["takeoff_velocity"] if motion["takeoff"] else math.nan
    valid = valid and math.isfinite(v)
    if result.case == "push":  # the reported plan must keep (20) in kick simulate too
        md = motion["max_dphi1"]
        valid = valid and md is not None and md < 0.0
    extra: dict[str, Any] = {
        "case": result.case,
        "score": finite_or_none(v) if valid else None,
        "score_de": finite_or_none(v_de),
        "score_tight": finite_or_none(vt),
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
        "velocity": finite_or_none(v) if valid else None, "velocity_de": finite_or_none(v_de),
        "velocity_tight": finite_or_none(vt), "J": J, "alpha": s.alpha, "J_minus_alpha": J - s.alpha,
        "t_f": float(x[s.layout.t_f]), "phi0": [float(p) for p in x[s.layout.phi0]],
        "takeoff_time": motion["takeoff_time"], "G_y_at_0_2": motion["G_y_at_0_2"],
        "valid": bool(valid), "recheck_passed": chosen is not None,
        "de_best_velocity": finite_or_none(result.velocity), "interrupted": bool(result.interrupted),
        "generations_completed": int(result.generations_completed),
        "n_simulations": int(result.n_simulations),
        "wall_time_s": wall, "de_time_s": t_de,
        "simulation_time_s": finite_or_none(getattr(ev, "seconds", math.nan)),
        "kicks_per_second": finite_or_none(kps), "workers": getattr(ev, "workers", None),
        "push_early_stop": bool(getattr(ev, "stop_when_dphi1_positive", False)),
        "command": command, "settings": s.to_mapping(), "motion": motion,
        "recheck": report.to_json_dict(), "kick_ros_version": __version__,
    }
    return RunOutcome(result=result, recheck=report, plan=plan, velocity=float(v) if valid else math.nan,
                      J=J, wall_time_s=wall, de_time_s=t_de, evaluator=ev, motion=motion,
                      summary=summary)
