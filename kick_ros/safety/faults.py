"""States of the safety monitor and the reasons it rejects inputs or latches a fault.

A reason is a short, stable string: it is the key of the rejection counters, the text of
the latched fault on ``/diagnostics`` and what the throttled log lines say. Details (the
offending value, the length received) travel next to it, never inside it, so counters
stay few and grep-able.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = ["MonitorState", "Reason", "FaultRecord", "LATCHING"]


class MonitorState(str, Enum):
    """Where the monitor stands.

    DISARMED: nothing is forwarded (zeros were sent on entry).
    ARMED: valid torque requests are clamped, counted and forwarded.
    FAULT: latched; zeros were sent; only a successful arm clears it.
    """

    DISARMED = "DISARMED"
    ARMED = "ARMED"
    FAULT = "FAULT"


class Reason(str, Enum):
    """Why an input was rejected or a fault latched (the value is the reported text)."""

    # Torque requests (while armed each of the first four latches a fault).
    WRONG_LENGTH = "wrong length"
    NON_FINITE = "non-finite"
    BAD_LAYOUT = "bad layout"
    # Latched faults that are not about one message.
    BUDGET_EXHAUSTED = "budget exhausted"
    STALE = "stale commands"
    NO_COMMAND_AFTER_ARM = "no command after arm"
    ESTOP = "e-stop"
    FEEDBACK_STALE = "stale feedback"
    # Torque requests that are dropped without a new fault.
    NOT_ARMED = "not armed"
    FAULT_LATCHED = "fault latched"
    TIMED_RUNNING = "timed execution running"
    # Trajectory requests (/kick/trajectory_request) and timed execution.
    TRAJECTORY_MALFORMED = "trajectory request malformed"
    TRAJECTORY_OVER_LIMIT = "trajectory over torque limit"
    TRAJECTORY_OVER_BUDGET = "trajectory over budget"
    NO_TRAJECTORY = "no trajectory request"
    # Plan, joint states, wrench.
    PLAN_MALFORMED = "plan malformed"
    PLAN_OVER_BUDGET = "plan over budget"
    PLAN_OVER_LIMIT = "plan over torque limit"
    JOINT_STATE_MALFORMED = "joint state malformed"
    WRENCH_MALFORMED = "wrench malformed"
    # Arm refusals that are not about the plan itself.
    NO_PLAN = "no plan"
    NO_JOINT_STATE = "no joint state"
    JOINT_STATE_OLD = "joint state too old"
    POSTURE_MISMATCH = "posture mismatch"
    ALREADY_ARMED = "already armed"
    INACTIVE = "node inactive"


#: Reasons that, for a torque request received while ARMED, latch a fault.
LATCHING = frozenset({Reason.WRONG_LENGTH, Reason.NON_FINITE, Reason.BAD_LAYOUT})


@dataclass(frozen=True)
class FaultRecord:
    """One latched fault.

    Attributes:
        reason: what happened.
        detail: one line with the particulars (value, length, times).
        steady_time_s: steady-clock time (s) at which it latched.
    """

    reason: Reason
    detail: str
    steady_time_s: float

    def describe(self) -> str:
        """``"<reason>: <detail>"`` (or just the reason), the text of the diagnostics."""
        return f"{self.reason.value}: {self.detail}" if self.detail else self.reason.value
