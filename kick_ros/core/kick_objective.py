"""The kick problem's objective: the cost of simulated kicks, from a batch evaluator.

The paper minimises xi-bar = 1/v; the cost here is ordered the same way for real kicks and
keeps failures apart from them:

* a real kick (took off, finite v > 0, and in Case 2 max dphi1/dt < 0): ``cost = -v`` (< 0);
* Case 2 kick that broke (20) (dphi1/dt > 0 seen before take-off): when the evaluator reports
  the time of the violation (``t_dphi1_positive``, as :func:`kick_ros.core.simulate.evaluate_batch`
  does), ``cost = PENALTY_OFFSET + 1 - t_violation / horizon`` (in [1, 2]: a later violation
  ranks better; the same whether the simulator stopped the kick at the violation or ran it on);
  otherwise, for a kick that took off with v > 0, ``cost = PENALTY_OFFSET + min(max_dphi1,
  PENALTY_CAP)`` (>= 1; a smaller violation ranks better; nan max_dphi1 counts as the cap);
* failure (no take-off within the horizon, or v <= 0, or v not finite): ``cost = FAILURE_COST``
  (1e9; all failures tie);
* budget not met in the current generation: ``cost = inf`` (not simulated, as in the paper;
  the solver, :mod:`.de_solver`, applies that tier).

So every real kick ranks above every penalised kick, which ranks above every failure.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from .errors import EvaluatorError, OptimizerSettingsError

__all__ = ["CASES", "PENALTY_OFFSET", "PENALTY_CAP", "FAILURE_COST", "KICK_AUX",
           "Evaluation", "EvaluationLike", "Evaluator", "kick_cost", "kick_batch_cost",
           "ScreenBounds", "screen_uncertainty"]

#: Cases of the paper: 1 = impact (no constraint), 2 = push (constraint (20)).
CASES = ("impact", "push")
#: Cost of a Case 2 kick that breaks (20) is PENALTY_OFFSET + violation (rad/s), capped.
PENALTY_OFFSET = 1.0
PENALTY_CAP = 1.0e6
#: Cost of a failed kick (no take-off, v <= 0): worse than every real or penalised kick.
FAILURE_COST = 1.0e9
#: Columns of the per-individual record :func:`kick_batch_cost` keeps beside the cost.
KICK_AUX = ("takeoff", "takeoff_velocity", "takeoff_time", "max_dphi1")


class EvaluationLike(Protocol):
    """What a batch evaluator returns: arrays of length n (BatchResult of docs/core_api.md fits).

    ``takeoff`` bool, ``takeoff_velocity`` m/s (nan without take-off), ``max_dphi1`` rad/s
    (max of dphi1/dt over (0, take-off]; needed for Case 2), ``takeoff_time`` s (optional).
    """

    takeoff: np.ndarray
    takeoff_velocity: np.ndarray
    max_dphi1: np.ndarray


@dataclass(frozen=True)
class Evaluation:
    """A plain batch result, for synthetic evaluators and tests (see :class:`EvaluationLike`)."""

    takeoff: np.ndarray
    takeoff_velocity: np.ndarray
    max_dphi1: np.ndarray
    takeoff_time: np.ndarray | None = None


#: A batch evaluator: design vectors (n, 3h+4) -> results of length n, deterministic per row.
Evaluator = Callable[[np.ndarray], EvaluationLike]


def kick_cost(takeoff: np.ndarray, velocity: np.ndarray, max_dphi1: np.ndarray | None, *,
              case: str, t_violation: np.ndarray | None = None,
              horizon: float = 0.2) -> np.ndarray:
    """Cost (lower is better) of simulated kicks; see the module docstring for the tiers.

    ``takeoff`` bool (n,), ``velocity`` m/s (n,), ``max_dphi1`` rad/s (n,) or None (Case 1).

    Case 2 with ``t_violation`` (s, (n,), nan where dphi1/dt > 0 was never seen before
    take-off; the simulator's ``t_dphi1_positive``): a kick that breaks (20) costs
    ``PENALTY_OFFSET + 1 - t_violation / horizon`` (in [1, 2]: the later the violation, the
    better), whether or not it then took off, so the ranking is the same whether the
    simulator ran such a kick to its take-off or stopped it at the violation. A kick with no
    recorded violation time that still has ``max_dphi1 >= 0`` costs ``PENALTY_OFFSET + 1``.
    Without ``t_violation`` a broken kick that took off costs ``PENALTY_OFFSET +
    min(max_dphi1, PENALTY_CAP)`` (graded by the size of the violation).
    """
    if case not in CASES:
        raise OptimizerSettingsError(f"case: expected one of {', '.join(CASES)}, got {case!r}")
    takeoff = np.asarray(takeoff, dtype=bool)
    v = np.asarray(velocity, dtype=float)
    with np.errstate(invalid="ignore"):
        real = takeoff & np.isfinite(v) & (v > 0.0)
    cost = np.full(v.shape, FAILURE_COST)
    cost[real] = -v[real]
    if case == "push":
        if max_dphi1 is None:
            raise EvaluatorError("max_dphi1: Case 2 (push) needs max dphi1/dt per kick, got none")
        md = np.asarray(max_dphi1, dtype=float)
        if t_violation is not None:
            tv = np.asarray(t_violation, dtype=float)
            with np.errstate(invalid="ignore"):
                timed = np.isfinite(tv) & (tv >= 0.0)
                broken_late = real & ~timed & ~(md < 0.0)
            cost[timed] = PENALTY_OFFSET + 1.0 - np.clip(tv[timed] / horizon, 0.0, 1.0)
            cost[broken_late] = PENALTY_OFFSET + 1.0
            return cost
        with np.errstate(invalid="ignore"):
            broken = real & ~(md < 0.0)
        viol = np.clip(np.nan_to_num(md[broken], nan=PENALTY_CAP), 0.0, PENALTY_CAP)
        cost[broken] = PENALTY_OFFSET + viol
    return cost


def _column(ev: Any, name: str, n: int, *, required: bool) -> np.ndarray | None:
    value = getattr(ev, name, None)
    if value is None and isinstance(ev, dict):
        value = ev.get(name)
    if value is None:
        if required:
            raise EvaluatorError(f"{name}: the evaluator's result has no such field")
        return None
    arr = np.asarray(value)
    if arr.shape != (n,):
        raise EvaluatorError(f"{name}: evaluator returned shape {arr.shape} for {n} design vectors")
    return arr


def kick_batch_cost(evaluate: Evaluator, case: str,
                    horizon: float) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The solver's cost function for ``case``: X -> (cost, aux columns :data:`KICK_AUX`),
    one call of the batch evaluator ``evaluate`` per call (``horizon`` in s)."""
    def core(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = X.shape[0]
        ev = evaluate(X)
        takeoff = _column(ev, "takeoff", n, required=True).astype(bool)  # type: ignore[union-attr]
        v = _column(ev, "takeoff_velocity", n, required=True).astype(float)  # type: ignore[union-attr]
        md = _column(ev, "max_dphi1", n, required=case == "push")
        tt = _column(ev, "takeoff_time", n, required=False)
        tv = _column(ev, "t_dphi1_positive", n, required=False) if case == "push" else None
        md_f = np.full(n, np.nan) if md is None else md.astype(float)
        tt_f = np.full(n, np.nan) if tt is None else tt.astype(float)
        cost = kick_cost(takeoff, v, md_f if md is not None else None, case=case,
                         t_violation=None if tv is None else tv.astype(float), horizon=horizon)
        return cost, np.column_stack([takeoff.astype(float), v, tt_f, md_f])
    return core


@dataclass(frozen=True)
class ScreenBounds:
    """How far a screening evaluator's kicks may be from the exact evaluator's
    (:class:`kick_ros.core.de_solver.Screen`): measured bounds with a safety factor.

    Attributes:
        rel_velocity: bound on |v_screen - v_exact| / max(|v|, V_SCALE) of a real kick.
        time_s: bound in s on the difference of the time of a (20) violation (each kernel
            samples dphi1/dt at its own quarter steps) and the margin of a take-off to the
            horizon.
        dphi1: rad/s; a real kick with max dphi1/dt above -dphi1, or a violation whose first
            positive sample is below dphi1, is near the tier boundary: not screened.
    """

    rel_velocity: float
    time_s: float
    dphi1: float

    V_SCALE = 0.01  # m/s


def screen_uncertainty(cost: np.ndarray, aux: np.ndarray, *, case: str, horizon: float,
                       bounds: ScreenBounds) -> np.ndarray:
    """Half-width of the interval around each screened cost (:func:`kick_cost`, with the aux
    columns :data:`KICK_AUX`) that holds the exact cost; inf where the screen cannot tell
    (failures, kicks near a tier boundary: v near 0, take-off near the horizon, dphi1/dt
    near 0 in Case 2)."""
    cost = np.asarray(cost, dtype=float)
    aux = np.asarray(aux, dtype=float)
    v, t_to, md = aux[:, 1], aux[:, 2], aux[:, 3]
    err = np.full(cost.shape, np.inf)
    with np.errstate(invalid="ignore"):
        real = (cost < 0.0) & (v > ScreenBounds.V_SCALE) & (t_to < horizon - bounds.time_s)
        if case == "push":
            real &= md < -bounds.dphi1
            pen = (cost >= PENALTY_OFFSET) & (cost <= PENALTY_OFFSET + 1.0) & (md > bounds.dphi1)
            err[pen] = bounds.time_s / horizon
    err[real] = bounds.rel_velocity * np.maximum(v[real], ScreenBounds.V_SCALE)
    return err
