"""Helpers shared by the kick_ros nodes: parameters, QoS, diagnostics, logging, ``main()``.

Parameters
    Describe each parameter once with a :class:`ParamSpec` (default, description, unit,
    inclusive range, array length, string choices, read-only). :func:`declare_parameters`
    declares them all with a ``ParameterDescriptor`` (``FloatingPointRange`` /
    ``IntegerRange`` for scalars, ranges of array elements in ``additional_constraints``)
    and checks every override itself first, so that a bad value gives one line naming the
    parameter (``"parameter alpha_n2m2s: -1 is outside (0, 1000]"``) instead of an
    exception from the constructor; integers given for a double are taken as doubles.
    Unknown overrides (a misspelt key in the YAML) are errors too. A node records the
    errors and fails its configure transition: it never starts half-configured.

QoS
    :data:`LATCHED_QOS` (plans), :data:`COMMAND_QOS` (torque requests and commands),
    :data:`STATE_QOS` (joint states, wrenches), :data:`DIAGNOSTICS_QOS`. All reliable,
    as ros2_control's controllers and broadcasters use (their SystemDefaultsQoS).

Diagnostics
    :func:`diagnostic_status` / :func:`diagnostic_array` turn an ordered mapping of
    values (units in the keys) into ``diagnostic_msgs`` with the ``DiagnosticStatus``
    level constants; :func:`status_values` reads one back (tests, summaries).

``main()``
    :func:`run_node` is the standard entry point body: init, build the node, autostart a
    lifecycle node if its ``autostart`` parameter says so, spin, and on Ctrl-C or external
    shutdown ``destroy_node()`` and ``rclpy.try_shutdown()``.
"""
from __future__ import annotations

import gc
import math
import re
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import contract
from ..core.errors import ParameterError

__all__ = [
    "COMMAND_QOS", "DIAGNOSTICS_QOS", "HARDWARE_ID", "LATCHED_QOS", "LEVELS", "STATE_QOS",
    "ParamSpec", "ReleasingLifecycleNode", "ThrottledLog", "autostart", "declare_parameters",
    "diagnostic_array", "diagnostic_status", "format_value", "qos_profile", "read_parameters",
    "ros_arguments_error", "run_node", "status_values", "steady_clock",
]

#: ``DiagnosticStatus.hardware_id`` of everything about the leg.
HARDWARE_ID = contract.HARDWARE_ID


def qos_profile(qos: contract.Qos | contract.Topic, *, depth: int | None = None) -> QoSProfile:
    """The rclpy profile of a contract :class:`~kick_ros.contract.Qos` or of a contract
    topic's QoS (keep last ``depth``, default the contract's)."""
    if isinstance(qos, contract.Topic):
        qos = qos.qos
    return QoSProfile(history=HistoryPolicy.KEEP_LAST,
                      depth=qos.depth if depth is None else int(depth),
                      reliability=(ReliabilityPolicy.RELIABLE if qos.reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                                  else DurabilityPolicy.VOLATILE))


#: ``/kick/plan``, ``/kick/trajectory_request``: reliable, transient-local, keep last 1.
LATCHED_QOS = qos_profile(contract.QOS_LATCHED)
#: ``/kick/torque_request``, ``/effort_controller/commands``: reliable, volatile, depth 10.
COMMAND_QOS = qos_profile(contract.QOS_COMMAND)
#: ``/joint_states``, ``/toe_force/wrench``, ``/clock`` at 1 kHz: reliable, volatile, depth 100.
STATE_QOS = qos_profile(contract.QOS_STATE)
#: ``/diagnostics``: reliable, volatile, depth 10.
DIAGNOSTICS_QOS = qos_profile(contract.QOS_DIAGNOSTICS)

#: Level names used by the pure logic, mapped to the message constants.
LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}

#: Parameters every rclpy node declares itself; overrides of them are never "unknown".
_BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")


def steady_clock() -> Clock:
    """A ``STEADY_TIME`` clock for timers that must not follow sim time (watchdogs)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


# ---------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: parameter name.
        default: default value; its Python type fixes the parameter type (bool, int,
            float, str, or a non-empty list of one of float / int / str).
        description: what it is, one sentence (the unit is appended from ``unit``).
        unit: SI unit text, e.g. ``"s"``, ``"N m"``; empty if dimensionless.
        range: inclusive ``(low, high)`` for a number or each element of a number array.
        low_open: the low end is excluded (``> low`` rather than ``>= low``).
        length: required length of an array (None: any non-empty length).
        choices: allowed values of a string.
        read_only: the value can only be given at start-up.
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    range: tuple[float, float] | None = None
    low_open: bool = False
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    @property
    def kind(self) -> type:
        """Element type: bool, int, float or str."""
        value = self.default[0] if isinstance(self.default, (list, tuple)) else self.default
        return type(value)

    @property
    def is_array(self) -> bool:
        """True for array parameters."""
        return isinstance(self.default, (list, tuple))

    def constraints(self) -> str:
        """Human-readable constraints (``additional_constraints`` of the descriptor)."""
        parts = []
        if self.range is not None:
            lo, hi = self.range
            what = "each element" if self.is_array else "value"
            parts.append(f"{what} in {'(' if self.low_open else '['}{lo:g}, {hi:g}]")
        if self.length is not None:
            parts.append(f"exactly {self.length} elements")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        return "; ".join(parts)

    def descriptor(self) -> ParameterDescriptor:
        """The ``ParameterDescriptor`` declared for this parameter."""
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        desc = ParameterDescriptor(description=text, read_only=self.read_only,
                                   additional_constraints=self.constraints())
        if self.range is not None and not self.is_array:
            lo, hi = self.range
            if self.kind is float:
                desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                                to_value=float(hi), step=0.0)]
            elif self.kind is int:
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        return desc

    def coerce(self, value: Any) -> Any:
        """``value`` converted to this parameter's type and checked; raises ParameterError
        whose one-line message names the parameter."""
        where = f"parameter {self.name}"
        if self.is_array:
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ParameterError(f"{where}: expected a list of {self._type_name()}, "
                                     f"got {value!r}")
            items = [self._scalar(v, f"{where}[{i}]") for i, v in enumerate(value)]
            if not items:
                raise ParameterError(f"{where}: expected a non-empty list of {self._type_name()}")
            if self.length is not None and len(items) != self.length:
                raise ParameterError(f"{where}: expected {self.length} values, got {len(items)}")
            return items
        return self._scalar(value, where)

    def _type_name(self) -> str:
        return {bool: "booleans", int: "integers", float: "numbers", str: "strings"}[self.kind] \
            if self.is_array else {bool: "a boolean", int: "an integer", float: "a number",
                                   str: "a string"}[self.kind]

    def _scalar(self, value: Any, where: str) -> Any:
        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{where}: expected true or false, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{where}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(f"{where}: expected one of {', '.join(self.choices)}, "
                                     f"got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}: expected {'an integer' if kind is int else 'a number'}"
                                 f", got {value!r}")
        if kind is int:
            if isinstance(value, float):
                raise ParameterError(f"{where}: expected an integer, got {value!r}")
            number: float = int(value)
        else:
            number = float(value)
            if not math.isfinite(number):
                raise ParameterError(f"{where}: must be finite, got {number}")
        if self.range is not None:
            lo, hi = self.range
            if (number <= lo if self.low_open else number < lo) or number > hi:
                raise ParameterError(f"{where}: {number:g} is outside "
                                     f"{'(' if self.low_open else '['}{lo:g}, {hi:g}]")
        return number


def declare_parameters(node: Node, specs: Sequence[ParamSpec], *,
                       ignore_prefixes: Sequence[str] = ()) -> list[str]:
    """Declare every spec on ``node``; return one-line errors (empty when all are good).

    Each override (``-p``, ``--params-file``, ``parameter_overrides=``) is checked and
    converted by :meth:`ParamSpec.coerce` first; a bad one is reported and the default is
    declared instead, so the node exists and its configure step can fail cleanly.
    Overrides of names no spec declares are reported as unknown, except names starting
    with one of ``ignore_prefixes`` (e.g. ``"robot."`` for a shared ``/**`` file that a
    node reads by other means) and ``qos_overrides.``.
    """
    overrides: Mapping[str, Any] = getattr(node, "_parameter_overrides", {}) or {}
    errors: list[str] = []
    for spec in specs:
        value = spec.coerce(spec.default)
        if spec.name in overrides:
            try:
                value = spec.coerce(overrides[spec.name].value)
            except ParameterError as exc:
                errors.append(str(exc))
        try:
            node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=True)
        except Exception as exc:  # rclpy's own checks; should not happen after coerce()
            errors.append(f"parameter {spec.name}: {exc}")
    known = {spec.name for spec in specs}
    for name in overrides:
        if (name in known or name in _BUILTIN_PARAMETERS
                or name.startswith(("qos_overrides.", *ignore_prefixes))):
            continue
        errors.append(f"parameter {name}: unknown to node {node.get_name()} "
                      f"(known: {', '.join(sorted(known))})")
    return errors


def read_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Current values of the specs' parameters, checked again; raises ParameterError."""
    return {spec.name: spec.coerce(node.get_parameter(spec.name).value) for spec in specs}


# ---------------------------------------------------------------------------- diagnostics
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


# ---------------------------------------------------------------------------- logging
class ThrottledLog:
    """Warnings throttled per key: the first one at once, then at most one per period,
    each saying how many were suppressed since the last one.

    Args:
        logger: an rclpy logger (anything with ``warning(str)``).
        period_s: least steady-clock time between two lines of one key, s.
        clock: steady time source in s.
    """

    def __init__(self, logger: Any, *, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self._period = float(period_s)
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, key: str, message: str) -> bool:
        """Log ``message`` under ``key`` unless one was logged within the period; True if
        logged."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self._period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        n = self._suppressed.pop(key, 0)
        self._last[key] = now
        self._logger.warning(message + (f" (+{n} more like it since the last report)" if n else ""))
        return True


# ---------------------------------------------------------------------------- lifecycle / main
def autostart(node: LifecycleNode) -> bool:
    """Configure then activate a lifecycle node; False (already logged by the node) if a
    transition failed."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return False
    return node.trigger_activate() == TransitionCallbackReturn.SUCCESS


def ros_arguments_error(exc: BaseException) -> str:
    """One line from rcl's refusal of the ``--ros-args`` (a ``-p`` rule or a params file it
    cannot parse: a key without a value, a list of mixed types...): rcl's message without
    its C source locations, plus the offending line of a params file, so that the line
    names the parameter (rcl only gives the line number)."""
    text = str(exc).replace("failed to initialize rcl: ", "")
    text = re.sub(r", at \S+:\d+", "", text).strip().replace("Error: error not set",
                                                              "Error: no value")
    match = re.search(r"--params-file (.+?)'.*?line(?:_num)? (\d+)", text)
    if match:
        try:
            with open(match.group(1)) as fh:
                lines = fh.read().splitlines()
            line = lines[int(match.group(2)) - 1].strip()
        except (OSError, IndexError, ValueError):
            line = ""
        if line:
            text += f" (line {match.group(2)}: {line})"
    return " ".join(text.split())


class ReleasingLifecycleNode(LifecycleNode):
    """A ``LifecycleNode`` whose ``destroy_node()`` releases the rcl node at once.

    rclpy 7's lifecycle state machine holds the node's handle and is left to the garbage
    collector, so otherwise the rcl node (and, the last one of a context, its DDS
    participant) is finalised whenever a collection happens to run, which can be inside
    another node's constructor, where Fast DDS's participant teardown can spin for minutes
    holding the GIL.
    """

    def destroy_node(self) -> None:
        super().destroy_node()
        machine = getattr(self, "_state_machine", None)
        if machine is not None:
            machine.destroy_when_not_in_use()


def run_node(factory: Callable[[], Node | Sequence[Node]], args: Sequence[str] | None = None,
             *, executor_class: type[Executor] = SingleThreadedExecutor,
             warn_shared_memory: bool = False) -> int:
    """The body of every kick_ros ``main()``; returns the process exit code.

    ``factory()`` (called after ``rclpy.init(args=args)``) builds one node or several
    (``bringup``: pass ``executor_class=MultiThreadedExecutor``). Each lifecycle node whose
    ``autostart`` parameter is true is configured and activated (exit code 1 if that
    fails: the reason is on the log). Spins until Ctrl-C, SIGTERM or an external shutdown,
    then ``destroy_node()`` each node (last built first) and ``rclpy.try_shutdown()``.

    rclpy starts through :func:`kick_ros.nodes.process.start_ros`: Fast DDS on UDP only,
    rclpy's own signal handlers off (they would shut the context down before
    ``destroy_node()`` runs, and a node that drives actuators must still be able to send
    its last (zero) command there), SIGINT and SIGTERM raising KeyboardInterrupt; the
    executor returns to Python at least every 0.1 s so that it is seen. With
    ``warn_shared_memory`` (the nodes on the actuators' path) the node logs a warning when
    shared memory stays in use.

    ``--ros-args`` that rcl cannot parse (e.g. ``-p name:=`` or a params file with a key
    and no value) are one line on stderr (:func:`ros_arguments_error`) and exit code 1.
    """
    from .process import RosArgumentsError, start_ros

    try:
        ros = start_ros(args)
    except RosArgumentsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    nodes: list[Node] = []
    code = 0
    try:
        built = factory()
        nodes = [built] if isinstance(built, Node) else list(built)
        if ros.transport_warning and warn_shared_memory and nodes:
            nodes[0].get_logger().warning(ros.transport_warning)
        for node in nodes:
            if (isinstance(node, LifecycleNode) and node.has_parameter("autostart")
                    and node.get_parameter("autostart").value and not autostart(node)):
                node.get_logger().fatal("could not start: configure or activate failed "
                                        "(see above)")
                return 1
        executor = executor_class()
        for node in nodes:
            executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of the garbage
        # collector's scans. A full collection over it pauses the process for 15-30 ms
        # (measured on the monitor), longer than the monitor's 10 ms watchdog and far
        # longer than its 1 ms check.
        gc.collect()
        gc.freeze()
        while rclpy.ok() and not ros.interrupted:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:  # raised by a factory that checks before building a node
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        ros.close()
    return code
