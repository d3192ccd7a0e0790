"""Checks of a kick plan received on ``/kick/plan`` and of the measured initial posture.

The node turns the ``trajectory_msgs/JointTrajectory`` into plain sequences (joint names,
``time_from_start`` in s, per-point positions / velocities / efforts); this module decides
whether the monitor may arm on it. A plan passes when it is well-formed (joint_names
``[ankle, knee, hip]`` in that order, at least 2 points, finite non-negative strictly
increasing times, finite positions, velocities and efforts of length 3 at every point,
accelerations empty or of length 3), every planned effort is within its joint's limit, and
its budget ``J = int sum tau^2 dt`` (trapezoid over the points) is at most
``alpha (1 + budget_tolerance)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .budget_integrator import trapezoid_energy
from .faults import Reason
from .limits import JOINTS, MonitorLimits

__all__ = ["PlanCheck", "check_plan", "posture_error", "wrap_angle"]


@dataclass(frozen=True)
class PlanCheck:
    """Result of :func:`check_plan`.

    Attributes:
        reason: None when the monitor may arm on this plan, else why not.
        detail: one line with the particulars.
        J: trapezoid budget of the planned efforts, N^2 m^2 s (None if malformed).
        peak_effort_nm: largest |effort| per joint, N m (None if malformed).
        n_points: number of trajectory points received.
        duration_s: time_from_start of the last point, s (None if malformed).
        initial_posture_rad: positions of point 0 (ankle, knee, hip), rad (None if malformed).
    """

    reason: Reason | None
    detail: str = ""
    J: float | None = None
    peak_effort_nm: tuple[float, float, float] | None = None
    n_points: int = 0
    duration_s: float | None = None
    initial_posture_rad: tuple[float, float, float] | None = field(default=None)

    @property
    def ok(self) -> bool:
        """True when the plan passes every check."""
        return self.reason is None

    def describe(self) -> str:
        """One line: ``"ok"`` or ``"<reason>: <detail>"``."""
        return "ok" if self.reason is None else f"{self.reason.value}: {self.detail}"


def _bad(detail: str, n: int) -> PlanCheck:
    return PlanCheck(Reason.PLAN_MALFORMED, detail, n_points=n)


def _vector(kind: str, k: int, values: Sequence[float], *, allow_empty: bool = False
            ) -> str | None:
    """Error text for a per-point vector that is not 3 finite numbers, else None."""
    if allow_empty and len(values) == 0:
        return None
    if len(values) != 3:
        return f"points[{k}].{kind}: {len(values)} values, expected 3 ({', '.join(JOINTS)})"
    for name, v in zip(JOINTS, values):
        if not math.isfinite(float(v)):
            return f"points[{k}].{kind}[{name}] = {float(v)} is not finite"
    return None


def check_plan(joint_names: Sequence[str], times_s: Sequence[float],
               positions: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]],
               efforts: Sequence[Sequence[float]], limits: MonitorLimits, *,
               accelerations: Sequence[Sequence[float]] | None = None) -> PlanCheck:
    """Check a plan (see the module docstring); never raises on bad content."""
    n = len(times_s)
    names = list(joint_names)
    if names != list(JOINTS):
        return _bad(f"joint_names {names}, expected {list(JOINTS)}", n)
    if n < 2:
        return _bad(f"{n} points, expected at least 2", n)
    for kind, seq in (("positions", positions), ("velocities", velocities), ("effort", efforts)):
        if len(seq) != n:
            return _bad(f"{len(seq)} {kind} rows for {n} points", n)
    if accelerations is not None and len(accelerations) != n:
        return _bad(f"{len(accelerations)} accelerations rows for {n} points", n)
    t_prev = -math.inf
    for k, t in enumerate(times_s):
        t = float(t)
        if not math.isfinite(t) or t < 0.0:
            return _bad(f"points[{k}].time_from_start = {t} s, expected finite and >= 0", n)
        if t <= t_prev:
            return _bad(f"points[{k}].time_from_start = {t:.9g} s is not after "
                        f"points[{k - 1}] ({t_prev:.9g} s)", n)
        t_prev = t
    for k in range(n):
        for kind, seq in (("positions", positions), ("velocities", velocities),
                          ("effort", efforts)):
            err = _vector(kind, k, seq[k])
            if err:
                return _bad(err, n)
        if accelerations is not None:
            err = _vector("accelerations", k, accelerations[k], allow_empty=True)
            if err:
                return _bad(err, n)
    tau = np.asarray(efforts, dtype=float)
    peak = np.max(np.abs(tau), axis=0)
    J = trapezoid_energy(times_s, tau)
    summary = dict(J=J, peak_effort_nm=tuple(float(v) for v in peak), n_points=n,
                   duration_s=float(times_s[-1]),
                   initial_posture_rad=tuple(float(v) for v in positions[0]))
    for i, (name, lim) in enumerate(zip(JOINTS, limits.torque_limit_nm)):
        if peak[i] > lim:
            k = int(np.argmax(np.abs(tau[:, i])))
            return PlanCheck(Reason.PLAN_OVER_LIMIT,
                             f"points[{k}].effort[{name}] = {tau[k, i]:.6g} N m exceeds the "
                             f"limit {lim:g} N m", **summary)
    if J > limits.budget:
        return PlanCheck(Reason.PLAN_OVER_BUDGET,
                         f"J = {J:.6g} N^2 m^2 s exceeds alpha (1 + tolerance) = "
                         f"{limits.alpha_n2m2s:g} x {1 + limits.budget_tolerance:g} = "
                         f"{limits.budget:.6g}", **summary)
    return PlanCheck(None, "", **summary)


def wrap_angle(x: float) -> float:
    """``x`` wrapped to (-pi, pi] rad."""
    y = math.remainder(float(x), 2.0 * math.pi)
    return math.pi if y == -math.pi else y


def posture_error(planned_rad: Sequence[float], measured_rad: Sequence[float]
                  ) -> tuple[float, int]:
    """Largest wrapped |measured - planned| joint angle (rad) and the joint index it is at."""
    errs = [abs(wrap_angle(m - p)) for p, m in zip(planned_rad, measured_rad)]
    i = int(np.argmax(errs))
    return float(errs[i]), i
