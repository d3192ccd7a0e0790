"""A plan's torques as a zero-order-hold command stream, and the kick that stream makes.

A controller at rate ``r`` sends one command per period ``[k/r, (k+1)/r)`` and the motor
driver holds it. The command for period k is the **mean of the plan's torque over the
period** (exact, by integrating the sines), not a point sample: it keeps each joint's
torque impulse per period, its error against the continuous plan is second order in the
period, and by Cauchy-Schwarz its consumption ``sum_k tau_k^2 / r`` never exceeds the
plan's J, so a plan within the budget gives a stream within the budget.

:func:`simulate_zoh` drives :class:`~kick_ros.core.simulate.LegStepper` with that stream
and finds the take-off with :mod:`kick_ros.core.takeoff_detector` at the same rate: the offline
twin of ``sim_node`` + ``optimizer`` in lockstep, for predicting what a run must realise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlanError, SimulationError
from .params import RobotParams
from .plan import KickPlan
from .takeoff_detector import TakeoffDetector, TakeoffEstimate

__all__ = ["period_mean_torques", "stream_periods", "stream_J", "simulate_zoh", "ZohKick"]


def _check_rate(rate_hz: float) -> float:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) \
            or not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise PlanError(f"rate_hz: expected a positive number of Hz, got {rate_hz!r}")
    return float(rate_hz)


def stream_periods(plan: KickPlan, rate_hz: float) -> int:
    """Number of control periods that carry torque: ``ceil(t_f * rate)``."""
    rate = _check_rate(rate_hz)
    return max(1, int(math.ceil(plan.t_f * rate - 1e-9)))


def period_mean_torques(plan: KickPlan, rate_hz: float, n_periods: int | None = None
                        ) -> np.ndarray:
    """Mean torque of each period ``[k/r, (k+1)/r)``, k = 0..n-1, shape (n, 3), N m.

    ``n_periods`` defaults to :func:`stream_periods`; periods after ``t_f`` are zero.
    """
    rate = _check_rate(rate_hz)
    n = stream_periods(plan, rate) if n_periods is None else int(n_periods)
    if n < 0:
        raise PlanError(f"n_periods: must be >= 0, got {n_periods}")
    k = np.arange(n, dtype=float)
    a_t = np.clip(k / rate, 0.0, plan.t_f)
    b_t = np.clip((k + 1.0) / rate, 0.0, plan.t_f)
    j = np.arange(1, plan.h + 1, dtype=float)
    w = j * math.pi / plan.t_f  # rad/s per harmonic
    # int_a^b sin(w t) dt = (cos(w a) - cos(w b)) / w
    integ = (np.cos(np.multiply.outer(a_t, w)) - np.cos(np.multiply.outer(b_t, w))) / w
    return (integ @ plan.a) * rate


def stream_J(torques: np.ndarray, rate_hz: float) -> float:
    """Torque consumption of a held stream, ``sum_k sum_i tau_ki^2 / rate``, N^2 m^2 s."""
    rate = _check_rate(rate_hz)
    return float(np.sum(np.asarray(torques, dtype=float) ** 2) / rate)


@dataclass(frozen=True)
class ZohKick:
    """The kick made by a held command stream.

    Attributes:
        rate_hz: control (and sample) rate, Hz.
        J: consumption of the stream, N^2 m^2 s (<= the plan's J).
        takeoff: the detector's estimate at the sample rate, None without take-off.
        final_time: sim time reached, s.
    """

    rate_hz: float
    J: float
    takeoff: TakeoffEstimate | None
    final_time: float

    @property
    def takeoff_velocity(self) -> float | None:
        """dG_y/dt at take-off, m/s, None without take-off."""
        return None if self.takeoff is None else self.takeoff.velocity


def simulate_zoh(plan: KickPlan, params: RobotParams | None = None, *, rate_hz: float = 1000.0,
                 horizon: float = 0.2) -> ZohKick:
    """Drive the leg with the plan's period-mean torques held over each period.

    Stops at the detected take-off or at ``horizon`` (s).
    """
    from .simulate import LegStepper  # compiled kernels: import on use

    rate = _check_rate(rate_hz)
    if not (math.isfinite(horizon) and horizon > 0.0):
        raise SimulationError(f"horizon: must be a positive number of seconds, got {horizon}")
    params = params or RobotParams()
    n_steps = int(math.floor(horizon * rate + 1e-9))
    torques = period_mean_torques(plan, rate, n_steps)
    stepper = LegStepper(params, plan.phi0)
    det = TakeoffDetector(params)
    dt = 1.0 / rate

    def sample(k: int) -> None:
        theta, rail = stepper.joint_positions()
        dtheta, drail = stepper.joint_velocities()
        det.add_sample(k * dt, [*theta, rail], [*dtheta, drail], stepper.toe_force[1])

    sample(0)
    k = 0
    while k < n_steps and det.result is None:
        stepper.advance(dt, torques[k])
        k += 1
        sample(k)
    return ZohKick(rate_hz=rate, J=stream_J(period_mean_torques(plan, rate), rate),
                   takeoff=det.result,
                   final_time=k * dt)
