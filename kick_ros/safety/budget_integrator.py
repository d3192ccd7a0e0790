"""The torque budget: ``J = int sum_i tau_i^2 dt`` of planned and of forwarded torques.

Forwarding rule (the bound that does not depend on the scheduler): the monitor never
forwards a command whose power, held for the longest time it can stay applied before
anything stops it (:attr:`kick_ros.safety.limits.MonitorLimits.hold_horizon_s`: the
watchdog, a check period, the actuators' own timeout), would spend more than the budget
left; it scales the command down instead. By induction over the updates the applied
integral then never exceeds the budget, however late a check runs, as long as the stop
chain holds within the horizon. A timed plan (:mod:`kick_ros.actuator`) is approved only
when its exact held consumption fits in the budget left, and is counted as spent at once.

Integration rule of the forwarded stream (zero-order hold, like the motor driver):
the command forwarded at time ``t_k`` acts until the next forwarded value at ``t_{k+1}``,
so ``J = sum_k |u_k|^2 (t_{k+1} - t_k)``. The integrator only learns ``t_{k+1} - t_k``
at the next *update* (a command or a periodic check), so it charges the held command
exactly up to each update, and the monitor compares with the budget there. Whatever was
spent before an update at which ``J <= budget`` was within budget; at the first update
where ``J > budget`` the monitor forwards zeros (a second line of defence: with the
forwarding rule above that point is not reached while the stop chain holds). The monitor
node also checks at the instant the held command would reach the budget
(:meth:`BudgetIntegrator.exhaustion_time`) when that comes before the next periodic check.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["BudgetIntegrator", "trapezoid_energy", "squared_norm"]


def squared_norm(tau: Sequence[float]) -> float:
    """``sum_i tau_i^2`` in N^2 m^2."""
    return float(sum(float(v) * float(v) for v in tau))


def trapezoid_energy(times_s: Sequence[float], efforts_nm: Sequence[Sequence[float]]) -> float:
    """``int sum_i tau_i^2 dt`` of a sampled plan by the trapezoid rule, N^2 m^2 s.

    ``times_s`` (n,) strictly increasing, ``efforts_nm`` (n, 3). For the smooth sine
    torques of a kick plan sampled at 1 kHz the rule is within 1e-6 relative of the exact
    ``J = t_f/2 sum a^2``; for coarse samples it is an estimate (the monitor checks the
    forwarded stream exactly anyway).
    """
    t = np.asarray(times_s, dtype=float)
    p = np.sum(np.asarray(efforts_nm, dtype=float) ** 2, axis=-1)
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


class BudgetIntegrator:
    """Zero-order-hold integral of what the monitor forwards.

    Args:
        budget: the allowed integral, N^2 m^2 s.

    Times are seconds on one clock of the caller's choosing (ROS time or steady). A clock
    that goes backwards (a sim reset) charges nothing for that step and restarts the hold
    from the new time; such steps are counted in :attr:`clock_jumps`.
    """

    def __init__(self, budget: float) -> None:
        if not (math.isfinite(budget) and budget > 0.0):
            raise ValueError(f"budget: must be a finite number > 0, got {budget!r}")
        self.budget = float(budget)
        self.used = 0.0
        self.clock_jumps = 0
        self._held_power = 0.0
        self._t_held: float | None = None

    def reset(self, t: float) -> None:
        """Start a new kick at time ``t`` (s) with nothing spent and zero torque held."""
        self.used = 0.0
        self._held_power = 0.0
        self._t_held = float(t)

    def advance(self, t: float) -> float:
        """Charge the held command up to time ``t`` (s); return the integral so far."""
        if self._t_held is None:
            self._t_held = float(t)
            return self.used
        dt = float(t) - self._t_held
        if dt < 0.0:
            self.clock_jumps += 1
        elif self._held_power > 0.0:
            self.used += self._held_power * dt
        self._t_held = float(t)
        return self.used

    def hold(self, tau: Sequence[float], t: float) -> None:
        """From time ``t`` (s) the actuators hold ``tau`` (N m); call :meth:`advance` first."""
        self.advance(t)
        self._held_power = squared_norm(tau)

    def reserve(self, J: float) -> None:
        """Count ``J`` (N^2 m^2 s) as spent now: an approved timed plan, whose held
        consumption is known exactly before it runs."""
        self.used += float(J)

    def exhaustion_time(self) -> float | None:
        """Time (s, on this integrator's clock) at which the held command will have spent
        the rest of the budget; None when no torque is held. A monitor that checks again
        at that instant (not only every check period) cuts the torque on the budget with
        an overshoot of only its own lateness times the held power."""
        if self._held_power <= 0.0 or self._t_held is None:
            return None
        return self._t_held + max(0.0, self.budget - self.used) / self._held_power

    @property
    def held_power(self) -> float:
        """``sum tau^2`` of the command being held, N^2 m^2."""
        return self._held_power

    @property
    def left(self) -> float:
        """Budget not yet spent (never negative), N^2 m^2 s."""
        return max(0.0, self.budget - self.used)

    @property
    def exceeded(self) -> bool:
        """True once the integral is strictly above the budget."""
        return self.used > self.budget

    @property
    def spent(self) -> bool:
        """True once the integral has reached the budget (no torque may be added)."""
        return self.used >= self.budget
