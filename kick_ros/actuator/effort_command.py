"""Checking one ``/effort_controller/commands`` payload at the actuators (no rclpy).

``sim_node`` and the leg's ``motor_bridge`` take exactly 3 finite numbers (ankle, knee, hip
in N m) and reject anything else with a counted reason. The monitor's own, stricter check of
a torque request is :func:`kick_ros.safety.command.check_torque_request`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["EffortCheck", "check_effort_command"]


@dataclass(frozen=True)
class EffortCheck:
    """Result of :func:`check_effort_command`.

    Attributes:
        tau: the 3 torques as floats (N m) when usable, else None.
        reason: empty when usable, else the kind of rejection (a counter's key).
        detail: one line naming what is wrong (empty when usable).
    """

    tau: tuple[float, float, float] | None
    reason: str = ""
    detail: str = ""

    @property
    def ok(self) -> bool:
        """True when the command may be applied."""
        return self.tau is not None


def _reject(reason: str, particulars: str) -> EffortCheck:
    return EffortCheck(None, reason, f"{reason}: {particulars}")


def check_effort_command(data: object) -> EffortCheck:
    """The torques of a valid payload, else the reason: exactly 3 finite numbers."""
    try:
        values = [float(v) for v in data]  # type: ignore[union-attr]
    except (TypeError, ValueError):
        return _reject("not a list of numbers", repr(data))
    if len(values) != 3:
        return _reject("wrong length", f"{len(values)} values, expected 3 (ankle, knee, hip)")
    for name, v in zip(("ankle", "knee", "hip"), values):
        if not math.isfinite(v):
            return _reject("non-finite", f"{name} = {v}")
    return EffortCheck((values[0], values[1], values[2]))
