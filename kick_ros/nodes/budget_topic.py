"""``/monitor/budget``: the monitor's budget and state as plottable numbers.

``/diagnostics`` carries them as strings, which PlotJuggler and Foxglove plots cannot
draw. The monitor publishes one ``std_msgs/Float64MultiArray`` with the commands it puts
on ``/effort_controller/commands``, at most every :data:`BUDGET_PERIOD_S` of steady time
while the state stays the same (100 Hz while armed at 1 kHz: the plot loses nothing a
person sees, and the 1 kHz path one DDS write a command), and at once when the state
changes (the zeros of a disarm or a fault carry the final budget used): ``data =
[budget_used, budget_left, budget, state]`` in N^2 m^2 s, state 0 = DISARMED, 1 = ARMED,
2 = FAULT; ``layout.dim`` labels the four (plot ``/monitor/budget.data[0]``).
"""
from __future__ import annotations

import time
from typing import Any, Callable

from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ..contract import MONITOR_BUDGET
from .common import qos_profile
from .f64_cdr import encode_after, layout_prefix

__all__ = ["BUDGET_PERIOD_S", "FIELDS", "STATE_CODES", "BudgetPublisher", "budget_msg"]

#: Least steady time between two /monitor/budget messages of one state, s.
BUDGET_PERIOD_S = 0.01

FIELDS = ("budget_used_n2m2s", "budget_left_n2m2s", "budget_n2m2s", "state")
STATE_CODES = {"DISARMED": 0.0, "ARMED": 1.0, "FAULT": 2.0}
_LAYOUT = MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(FIELDS), size=len(FIELDS),
                                                    stride=len(FIELDS))])
_PREFIX = layout_prefix([(",".join(FIELDS), len(FIELDS), len(FIELDS))])


def budget_msg(logic: Any) -> Float64MultiArray:
    """The message for a :class:`kick_ros.safety.monitor_logic.MonitorLogic`'s state."""
    return Float64MultiArray(layout=_LAYOUT, data=[
        float(logic.budget.used), float(logic.budget.left), float(logic.limits.budget),
        STATE_CODES.get(logic.state.value, -1.0)])


class BudgetPublisher:
    """A ``/monitor/budget`` publisher on ``node`` (reliable, volatile, depth 10), writing
    pre-encoded CDR bytes (:mod:`kick_ros.nodes.f64_cdr`)."""

    def __init__(self, node: Any, *, period_s: float = BUDGET_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.pub = node.create_publisher(Float64MultiArray, MONITOR_BUDGET.name,
                                         qos_profile(MONITOR_BUDGET))
        self._period_s = float(period_s)
        self._clock = clock
        self._last: tuple[float, float] | None = None    # (steady s, state code)

    def publish(self, logic: Any) -> bool:
        """Publish ``logic``'s budget and state if the state changed or ``period_s`` has
        passed since the last one; whether it did."""
        if logic is None:
            return False
        state = STATE_CODES.get(logic.state.value, -1.0)
        now = self._clock()
        if self._last is not None and self._last[1] == state and \
                now - self._last[0] < self._period_s:
            return False
        self._last = (now, state)
        self.pub.publish(encode_after(_PREFIX, (
            float(logic.budget.used), float(logic.budget.left), float(logic.limits.budget),
            state)))
        return True
