"""``/diagnostics`` messages from ordered mappings of values (units in the keys).

:func:`diagnostic_status` / :func:`diagnostic_array` turn the values into
``diagnostic_msgs`` with the ``DiagnosticStatus`` level constants; :func:`status_values`
reads one back (tests, summaries).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

__all__ = ["HARDWARE_ID", "LEVELS", "diagnostic_array", "diagnostic_status", "format_value",
           "status_values"]

#: ``DiagnosticStatus.hardware_id`` of everything about the leg.
HARDWARE_ID = "kick_leg"

#: Level names used by the pure logic, mapped to the message constants.
LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}


def format_value(value: Any) -> str:
    """Text of a diagnostic value: ``""`` for None, 9 significant digits for floats,
    ``true``/``false``, ``[a, b, c]`` for sequences."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.9g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def diagnostic_status(name: str, level: str, message: str, values: Mapping[str, Any], *,
                      hardware_id: str = HARDWARE_ID) -> DiagnosticStatus:
    """A ``DiagnosticStatus``; ``level`` is one of :data:`LEVELS`' names."""
    if level not in LEVELS:
        raise ValueError(f"level: expected one of {', '.join(LEVELS)}, got {level!r}")
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=format_value(v))
                                    for k, v in values.items()])


def diagnostic_array(node: Node, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """A ``DiagnosticArray`` stamped with the node's clock (sim time under use_sim_time)."""
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/value pairs of a ``DiagnosticStatus`` as a dict."""
    return {kv.key: kv.value for kv in status.values}
