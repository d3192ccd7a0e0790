"""Optional constraints of the kick for the optimiser: a bound on the largest joint force
(a gearbox's limit) and a lower bound on the initial knee bend (away from the stretched
leg). Settings ``joint_force_limit_n`` and ``knee_bend_min_rad`` of
:class:`~kick_ros.core.design.OptimizerSettings`.

Feasibility rules (Deb): a real kick within every bound keeps its cost ``-v``; a real kick
over a bound costs ``CONSTRAINT_OFFSET + violation`` (normalised, summed over the bounds,
capped), so it ranks below every kick within the bounds, above every failure
(:data:`~kick_ros.core.kick_objective.FAILURE_COST`) and, among violators, by how far it is
out. Case 2 kicks that break (20) keep their own tier, [1, 2], above this one.

Cost: the knee bound is a function of the design vector, checked on every row. The joint
force needs a dense simulation of the kick (the batch evaluator stops at take-off and keeps
no forces), so it is checked only on a real kick that would win its selection (cost <= the
rival's): a loser loses whatever the check says, so this is exact, not a heuristic
(:func:`kick_ros.core.de_solver.de_minimize`, ``refine``). The force is sampled at
:data:`DE_SAMPLE_RATE_HZ` up to take-off; a sampled peak of an impact pulse of duration T
is below the true one by at most ``(pi dt / 2 T)^2 / 2`` (2.5e-5 for the paper's 1.1 ms
impact at 5 us), so a kick is within the bound only with :data:`FORCE_MARGIN` to spare,
which covers pulses down to 0.35 ms.

Units: N, rad, s.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .design import OptimizerSettings
from .params import RobotParams
from .simulate import plan_from_design, simulate

__all__ = ["CONSTRAINT_OFFSET", "VIOLATION_CAP", "DE_SAMPLE_RATE_HZ", "FORCE_MARGIN",
           "KickConstraints", "largest_joint_force", "knee_bend"]

CONSTRAINT_OFFSET = 3.0
VIOLATION_CAP = 1.0e6
DE_SAMPLE_RATE_HZ = 200_000.0
FORCE_MARGIN = 1e-3


def knee_bend(X: np.ndarray, *, h: int) -> np.ndarray:
    """Initial knee bend ``phi_3(0) - phi_2(0)`` of each design vector, rad."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    return X[:, 3 * h + 3] - X[:, 3 * h + 2]


def largest_joint_force(x: np.ndarray, *, h: int, params: RobotParams, t_end: float,
                        sample_rate_hz: float = DE_SAMPLE_RATE_HZ, **sim: Any) -> float:
    """Largest |F| of the ankle, knee and hip over [0, t_end] (s) of design vector ``x``, N.

    From the simulator's joint reactions (the sub-chain Newton sums of
    :func:`kick_ros.core.model.joint_reactions`, which agree with the Newton-Euler forces of
    :mod:`kick_ros.core.joint_loads` to rounding).
    """
    plan = plan_from_design(np.asarray(x, dtype=float), h)
    n_min = 2.0 / t_end  # at least two samples
    res = simulate(plan, params, horizon=t_end, sample_rate_hz=max(sample_rate_hz, n_min), **sim)
    r = res.trajectory.reactions  # type: ignore[union-attr]
    return float(np.max(np.hypot(r[:, 0:6:2], r[:, 1:6:2])))


class KickConstraints:
    """The ``refine`` of :func:`kick_ros.core.de.optimize` for the kick's optional bounds.

    Counts its work: ``n_force_checks`` dense simulations, ``seconds`` spent in them.
    """

    def __init__(self, settings: OptimizerSettings, params: RobotParams | None = None, *,
                 sample_rate_hz: float = DE_SAMPLE_RATE_HZ) -> None:
        self.settings = settings
        self.params = params or RobotParams()
        self.sample_rate_hz = float(sample_rate_hz)
        self.h = settings.harmonics
        self.force_limit = settings.joint_force_limit_n
        self.knee_min = settings.knee_bend_min_rad
        self.n_force_checks = 0
        self.seconds = 0.0

    @property
    def active(self) -> bool:
        return self.force_limit is not None or self.knee_min is not None

    def violation(self, X: np.ndarray, takeoff_time: np.ndarray) -> np.ndarray:
        """Normalised violation (>= 0) of each row; needs each row's take-off time (s)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        v = np.zeros(X.shape[0])
        if self.knee_min is not None:
            v += np.maximum(0.0, self.knee_min - knee_bend(X, h=self.h)) / self.knee_min
        if self.force_limit is not None:
            for k in range(X.shape[0]):
                v[k] += self._force_violation(X[k], float(takeoff_time[k]))
        return v

    def _force_violation(self, x: np.ndarray, t_to: float) -> float:
        t0 = time.perf_counter()
        # to take-off, with a hair beyond it for the screening tolerance's take-off time
        # (the whole horizon when the evaluator gave no take-off time)
        t_end = self.settings.horizon_s
        if math.isfinite(t_to) and t_to > 0.0:
            t_end = min(t_end, t_to * (1.0 + 1e-6) + 1e-9)
        peak = largest_joint_force(x, h=self.h, params=self.params, t_end=t_end,
                                   sample_rate_hz=self.sample_rate_hz)
        self.n_force_checks += 1
        self.seconds += time.perf_counter() - t0
        assert self.force_limit is not None
        return max(0.0, peak * (1.0 + FORCE_MARGIN) / self.force_limit - 1.0)

    def recheck(self, x: np.ndarray, *, takeoff_time: float | None) -> dict[str, Any]:
        """The bounds of the reported kick at tight tolerance (rtol 1e-11, samples every
        0.5 us): what it reaches and whether it keeps them (no margin here)."""
        from .joint_loads import kick_joint_loads, peak_loads

        out: dict[str, Any] = {"joint_force_limit_n": self.force_limit,
                               "knee_bend_min_rad": self.knee_min,
                               "n_force_checks": self.n_force_checks,
                               "force_check_seconds": self.seconds}
        kept = True
        if self.knee_min is not None:
            bend = float(knee_bend(x, h=self.h)[0])
            out["knee_bend_rad"] = bend
            kept = kept and bend >= self.knee_min
        if self.force_limit is not None and takeoff_time is not None:
            plan = plan_from_design(np.asarray(x, dtype=float), self.h)
            res, loads = kick_joint_loads(plan, self.params, horizon=self.settings.horizon_s,
                                          sample_rate_hz=2e6, rtol=1e-11, atol=1e-13)
            pk = peak_loads(loads, t_end=res.takeoff_time if res.takeoff_time else math.inf)
            out["largest_joint_force_tight_n"] = pk.largest
            out["peak_joint_force_tight_n"] = list(pk.peak)
            kept = kept and pk.largest <= self.force_limit
        out["kept"] = bool(kept)
        return out

    def __call__(self, X: np.ndarray, cost: np.ndarray, aux: np.ndarray,
                 rival: np.ndarray) -> np.ndarray:
        out = np.array(cost, dtype=float, copy=True)
        check = np.flatnonzero((out < 0.0) & (out <= np.asarray(rival, dtype=float)))
        if check.size == 0 or not self.active:
            return out
        viol = self.violation(X[check], aux[check, 2])
        bad = viol > 0.0
        out[check[bad]] = CONSTRAINT_OFFSET + np.minimum(viol[bad], VIOLATION_CAP)
        return out
