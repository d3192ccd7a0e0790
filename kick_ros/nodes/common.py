"""What every kick_ros node shares: QoS, the lifecycle helpers and ``main()``; and, for
the nodes' imports, the parameters (:mod:`.parameters`), diagnostics (:mod:`.diagnostics`)
and throttled logging (:mod:`.throttled_log`).

QoS
    :data:`LATCHED_QOS` (plans), :data:`COMMAND_QOS` (torque requests and commands),
    :data:`STATE_QOS` (joint states, wrenches), :data:`DIAGNOSTICS_QOS`. All reliable,
    as ros2_control's controllers and broadcasters use (their SystemDefaultsQoS).

``main()``
    :func:`run_node` is the standard entry point body: init, build the node, autostart a
    lifecycle node if its ``autostart`` parameter says so, spin, and on Ctrl-C or external
    shutdown ``destroy_node()`` and ``rclpy.try_shutdown()``.
"""
from __future__ import annotations

import gc
import re
import sys
from typing import Any, Callable, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import contract
from ..core.errors import ParameterError
from .diagnostics import (HARDWARE_ID, LEVELS, diagnostic_array, diagnostic_status, format_value,
                          status_values)
from .parameters import ParamSpec, declare_parameters, read_parameters
from .throttled_log import ThrottledLog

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
#: ``/joint_states``, ``/toe_force/wrench``, ``/clock`` at 1 kHz: reliable, volatile, depth 1000.
STATE_QOS = qos_profile(contract.QOS_STATE)
#: ``/diagnostics``: reliable, volatile, depth 10.
DIAGNOSTICS_QOS = qos_profile(contract.QOS_DIAGNOSTICS)


def steady_clock() -> Clock:
    """A ``STEADY_TIME`` clock for timers that must not follow sim time (watchdogs)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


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
    from .process import RosArgumentsError, spin_once, start_ros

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
            spin_once(executor, 0.1)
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
