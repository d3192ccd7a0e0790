"""The tight re-check of an optimiser run's final best few.

An optimiser is drawn to every hole in event detection, so before a velocity is reported
the final population's best few (valid) individuals are simulated again at tight
tolerance (:data:`TIGHT_RTOL`, :data:`TIGHT_ATOL`, :data:`TIGHT_HMAX_S`). A candidate
survives when it still takes off, its velocity agrees with the loose one to
:data:`RECHECK_AGREEMENT` (relative) and, in Case 2, it still keeps dphi1/dt < 0.

Units: SI (m/s, s, N^2 m^2 s, rad/s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from .de import OptimizeResult
from .kick_objective import kick_cost
from .errors import OptimizerSettingsError
from .json_values import finite_or_none
from .params import RobotParams
from .plan_budget import torque_consumption
from .simulate import evaluate_batch

__all__ = ["TIGHT_RTOL", "TIGHT_ATOL", "TIGHT_HMAX_S", "RECHECK_AGREEMENT", "RECHECK_TOP",
           "RecheckedCandidate", "RecheckReport", "recheck_candidates", "recheck_result"]

#: Tolerances of the re-check (the simulator's defaults are rtol 1e-8, atol 1e-10, hmax 1 ms).
TIGHT_RTOL = 1e-11
TIGHT_ATOL = 1e-13
TIGHT_HMAX_S = 1e-4
#: A candidate survives when |v_tight - v_loose| <= RECHECK_AGREEMENT * |v_loose|.
RECHECK_AGREEMENT = 1e-5
#: How many of the final best are re-checked.
RECHECK_TOP = 5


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
                "loose_velocity": finite_or_none(self.loose_velocity), "tight_velocity": finite_or_none(self.tight_velocity),
                "loose_takeoff_time": finite_or_none(self.loose_takeoff_time),
                "tight_takeoff_time": finite_or_none(self.tight_takeoff_time),
                "tight_max_dphi1": finite_or_none(self.tight_max_dphi1),
                "relative_difference": finite_or_none(self.relative_difference),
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
                       last_contact: bool = False) -> list[RecheckedCandidate]:
    """Simulate the rows of ``X`` at tight tolerance and judge each against its loose velocity."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    n = X.shape[0]
    if n == 0:
        return []
    tight = evaluate_batch(X, h=h, params=params, horizon=horizon, workers=workers, rtol=rtol,
                           atol=atol, hmax=hmax, last_contact=last_contact)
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
                                 hmax=hmax, agreement=agreement, indices=chunk,
                                 last_contact=s.last_contact)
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
