"""``/monitor/budget``: the monitor's budget and state as plottable numbers.

``/diagnostics`` carries them as strings, which PlotJuggler and Foxglove plots cannot
draw. The monitor publishes one ``std_msgs/Float64MultiArray`` with every command it puts
on ``/effort_controller/commands`` (1 kHz while armed, and at every state change, where it
sends zeros): ``data = [budget_used, budget_left, budget, state]`` in N^2 m^2 s, state
0 = DISARMED, 1 = ARMED, 2 = FAULT; ``layout.dim`` labels the four (plot
``/monitor/budget.data[0]``).
"""
from __future__ import annotations

from typing import Any

from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ..contract import MONITOR_BUDGET
from .common import qos_profile

__all__ = ["FIELDS", "STATE_CODES", "BudgetPublisher", "budget_msg"]

FIELDS = ("budget_used_n2m2s", "budget_left_n2m2s", "budget_n2m2s", "state")
STATE_CODES = {"DISARMED": 0.0, "ARMED": 1.0, "FAULT": 2.0}
_LAYOUT = MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(FIELDS), size=len(FIELDS),
                                                    stride=len(FIELDS))])


def budget_msg(logic: Any) -> Float64MultiArray:
    """The message for a :class:`kick_ros.safety.monitor_logic.MonitorLogic`'s state."""
    return Float64MultiArray(layout=_LAYOUT, data=[
        float(logic.budget.used), float(logic.budget.left), float(logic.limits.budget),
        STATE_CODES.get(logic.state.value, -1.0)])


class BudgetPublisher:
    """A ``/monitor/budget`` publisher on ``node`` (reliable, volatile, depth 10)."""

    def __init__(self, node: Any) -> None:
        self.pub = node.create_publisher(Float64MultiArray, MONITOR_BUDGET.name,
                                         qos_profile(MONITOR_BUDGET))

    def publish(self, logic: Any) -> None:
        """Publish ``logic``'s budget and state now."""
        if logic is not None:
            self.pub.publish(budget_msg(logic))
