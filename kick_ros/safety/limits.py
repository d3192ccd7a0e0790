"""The monitor's limits: torque budget, per-joint torque limits, timeouts, posture tolerance.

Every field is checked on construction; a bad one raises
:class:`kick_ros.core.errors.ParameterError` whose message starts with the field's name
(which is also the ROS parameter's name of the monitor node).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping, Sequence

from ..contract import PLAN_JOINTS
from ..core.errors import ParameterError

__all__ = ["MonitorLimits", "JOINTS", "BUDGET_CLOCKS"]

#: Actuated joints, the layout of every torque array on the wire (the contract's).
JOINTS = PLAN_JOINTS
#: Time bases the budget may be integrated on (see :class:`MonitorLimits`).
BUDGET_CLOCKS = ("ros", "steady")


def _number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value}")
    if (value <= lo if lo_open else value < lo) or value > hi:
        left = "(" if lo_open else "["
        raise ParameterError(f"{name}: {value:g} is outside {left}{lo:g}, {hi:g}]")
    return value


@dataclass(frozen=True)
class MonitorLimits:
    """What the monitor enforces.

    Attributes:
        alpha_n2m2s: torque budget alpha of the paper, N^2 m^2 s (0.12).
        budget_tolerance: relative tolerance eps/alpha; the plan and the forwarded stream
            may use up to ``alpha * (1 + budget_tolerance)`` (0.1, the paper's eps = 0.012).
        torque_limit_nm: per-joint magnitude limit (ankle, knee, hip), N m.
        watchdog_timeout_s: longest steady-clock gap between valid commands while armed, s.
        arm_timeout_s: longest steady-clock wait for the first command after arming, s
            (the output is zero until then).
        check_period_s: longest period of the steady-clock check (watchdog and budget), s;
            it bounds the budget overshoot, so it should not exceed one control period (the
            check runs at :attr:`tick_period_s`, a divisor of the watchdog timeout).
        posture_tolerance_rad: largest |measured - planned| initial joint angle, rad (the
            difference is wrapped to (-pi, pi]: the joints turn without limit).
        joint_state_max_age_s: the posture check needs a joint state this recent, s.
        budget_clock: time base of the budget integral: ``"ros"`` (the node's clock, sim
            time under use_sim_time: the time in which the actuators apply torque) or
            ``"steady"``.
        actuator_timeout_s: the actuator side's own command timeout, steady clock, s (the
            simulator's ``command_timeout_s``, a motor driver's watchdog): after the
            monitor's watchdog, the longest a command can stay applied without the monitor.
        hold_time_scale: most budget-clock seconds per steady second (the simulator's
            real-time factor; 1 on the leg); 0 = lockstep: the actuators wait for every
            command, which then stays applied one check period (one control period).
        feedback_timeout_s: during a timed execution, the longest steady-clock gap between
            valid joint states (the actuators' feedback) before the monitor stops, s.
    """

    alpha_n2m2s: float = 0.12
    budget_tolerance: float = 0.1
    torque_limit_nm: tuple[float, float, float] = (10.0, 10.0, 10.0)
    watchdog_timeout_s: float = 0.010
    arm_timeout_s: float = 1.0
    check_period_s: float = 0.001
    posture_tolerance_rad: float = 0.05
    joint_state_max_age_s: float = 1.0
    budget_clock: str = "ros"
    actuator_timeout_s: float = 0.05
    hold_time_scale: float = 1.0
    feedback_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        set_ = lambda name, v: object.__setattr__(self, name, v)  # noqa: E731
        set_("alpha_n2m2s", _number("alpha_n2m2s", self.alpha_n2m2s, 0.0, 1e3, lo_open=True))
        set_("budget_tolerance", _number("budget_tolerance", self.budget_tolerance, 0.0, 1.0))
        lim = self.torque_limit_nm
        if isinstance(lim, (str, bytes)) or not isinstance(lim, Sequence) or len(lim) != 3:
            raise ParameterError(
                f"torque_limit_nm: expected 3 limits in N m (ankle, knee, hip), got {lim!r}")
        set_("torque_limit_nm", tuple(_number(f"torque_limit_nm[{i}]", v, 0.0, 1e4, lo_open=True)
                                      for i, v in enumerate(lim)))
        set_("watchdog_timeout_s", _number("watchdog_timeout_s", self.watchdog_timeout_s,
                                           1e-4, 10.0))
        set_("arm_timeout_s", _number("arm_timeout_s", self.arm_timeout_s, 1e-3, 3600.0))
        set_("check_period_s", _number("check_period_s", self.check_period_s, 1e-5, 1.0))
        if self.check_period_s > self.watchdog_timeout_s:
            raise ParameterError(
                f"check_period_s: {self.check_period_s:g} s exceeds watchdog_timeout_s "
                f"{self.watchdog_timeout_s:g} s (the watchdog could not fire in time)")
        set_("posture_tolerance_rad", _number("posture_tolerance_rad", self.posture_tolerance_rad,
                                              0.0, math.pi))
        set_("joint_state_max_age_s", _number("joint_state_max_age_s", self.joint_state_max_age_s,
                                              1e-3, 1e6))
        set_("actuator_timeout_s", _number("actuator_timeout_s", self.actuator_timeout_s,
                                           0.0, 10.0))
        set_("hold_time_scale", _number("hold_time_scale", self.hold_time_scale, 0.0, 1000.0))
        set_("feedback_timeout_s", _number("feedback_timeout_s", self.feedback_timeout_s,
                                           1e-3, 60.0))
        if self.budget_clock not in BUDGET_CLOCKS:
            raise ParameterError(f"budget_clock: expected one of {', '.join(BUDGET_CLOCKS)}, "
                                 f"got {self.budget_clock!r}")

    @property
    def budget(self) -> float:
        """The largest allowed ``int sum tau^2 dt``, N^2 m^2 s: ``alpha (1 + tolerance)``."""
        return self.alpha_n2m2s * (1.0 + self.budget_tolerance)

    @property
    def tick_period_s(self) -> float:
        """Period of the periodic check, s: the largest divisor of the watchdog timeout
        not above ``check_period_s``. With the check restarted at each valid command, a
        check then falls exactly on the watchdog deadline."""
        n = math.ceil(self.watchdog_timeout_s / self.check_period_s - 1e-9)
        return self.watchdog_timeout_s / n

    @property
    def max_power(self) -> float:
        """``sum_i limit_i^2`` in N^2 m^2: the fastest the budget can be spent."""
        return float(sum(v * v for v in self.torque_limit_nm))

    @property
    def hold_horizon_s(self) -> float:
        """Longest time on the budget clock a forwarded command can stay applied before
        anything stops it, s: ``hold_time_scale x (watchdog_timeout_s + actuator_timeout_s
        + check_period_s)`` (the monitor's watchdog fires at most a check period late, then
        the actuators' own timeout), or one check period in lockstep (scale 0)."""
        if self.hold_time_scale == 0.0:
            return self.check_period_s
        return self.hold_time_scale * (self.watchdog_timeout_s + self.actuator_timeout_s
                                       + self.check_period_s)

    @property
    def overshoot_bound(self) -> float:
        """Largest excess of the applied integral over :attr:`budget`, N^2 m^2 s: zero.

        No command is forwarded whose power, held for :attr:`hold_horizon_s`, would spend
        more than the budget left (it is scaled down), so however late a check runs the
        applied integral stays within the budget, up to round-off, as long as the stop chain
        (watchdog, then the actuators' timeout) holds within the horizon.
        """
        return 0.0

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> "MonitorLimits":
        """Build from a mapping of field names (unknown keys are errors)."""
        if not isinstance(mapping, Mapping):
            raise ParameterError(f"monitor: expected a mapping of parameters, "
                                 f"got {type(mapping).__name__}")
        known = {f.name for f in fields(cls)}
        for key in mapping:
            if key not in known:
                raise ParameterError(f"{key}: unknown monitor parameter "
                                     f"(known: {', '.join(sorted(known))})")
        return cls(**dict(mapping))
