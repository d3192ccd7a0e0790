"""The wire contract: every name two kick_ros processes (or a ros2_control stack) agree on.

Topic names with their ROS message types and QoS, service names and types, node names,
joint names, the frame of the toe force, the names of the diagnostic statuses. No ROS
imports: the nodes turn a :class:`Qos` into an rclpy profile
(:func:`kick_ros.nodes.common.qos_profile`), the bag tools write the names into a bag's
metadata. shared/design/architecture.md and the README's interface tables are checked
against this module (test/test_contract.py); renaming a topic or a service is one line here.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CLOCK", "DIAGNOSTICS", "EFFORT_COMMANDS", "HARDWARE_ID", "JOINT_STATES", "MONITOR_ARM",
    "MONITOR_BUDGET", "MONITOR_DISARM", "MONITOR_ESTOP", "MONITOR_EXECUTE", "MONITOR_HEARTBEAT",
    "MONITOR_NODE", "MONITOR_STATUS", "MOTOR_BRIDGE_ESTOP", "MOTOR_BRIDGE_NODE",
    "MOTOR_BRIDGE_STATUS", "OPTIMIZER_NODE", "OPTIMIZER_STATUS", "PLAN", "PLAN_JOINTS",
    "QOS_COMMAND", "QOS_DIAGNOSTICS", "QOS_LATCHED", "QOS_STATE", "Qos", "RAIL_JOINT",
    "RECORDED_TOPICS",
    "ROBOT_DESCRIPTION", "SERVICES", "SIM_MARKERS", "SIM_NODE", "SIM_PAUSE", "SIM_RESET",
    "SIM_STATUS", "STATE_JOINTS", "Service", "TIMED_TRAJECTORY", "TOE_WRENCH", "TOPICS",
    "TORQUE_REQUEST", "TRAJECTORY_REQUEST", "Topic", "WALL_FRAME", "status_name",
]


# ------------------------------------------------------------------ QoS
@dataclass(frozen=True)
class Qos:
    """A QoS profile: keep the last ``depth`` messages, reliable or best effort, volatile or
    transient local (a late subscriber gets the last ``depth`` messages)."""

    depth: int
    reliable: bool = True
    transient_local: bool = False


#: Plans: reliable, transient local, keep last 1 (late joiners get the plan).
QOS_LATCHED = Qos(depth=1, transient_local=True)
#: Torque requests and commands, the timed plan, the heartbeat: reliable, volatile, depth 10.
QOS_COMMAND = Qos(depth=10)
#: Joint states, wrenches, ``/clock``, markers at 1 kHz: reliable, volatile, depth 1000 (a
#: reliable writer keeps the last 1000 for readers that have not acknowledged them: a
#: subscriber stalled for up to 1 s at 1 kHz, or a UDP datagram lost, is repaired from it).
QOS_STATE = Qos(depth=1000)
#: ``/diagnostics``: reliable, volatile, depth 10.
QOS_DIAGNOSTICS = Qos(depth=10)


# ------------------------------------------------------------------ names
@dataclass(frozen=True)
class Topic:
    """A topic: absolute name, ROS type name (``pkg/msg/Type``), the QoS its publishers offer."""

    name: str
    type: str
    qos: Qos

    @property
    def private(self) -> str:
        """The name relative to its node (``/sim_node/markers`` -> ``~/markers``)."""
        return "~/" + self.name.split("/", 2)[2]


@dataclass(frozen=True)
class Service:
    """A service: absolute name and ROS type name (``pkg/srv/Type``)."""

    name: str
    type: str

    @property
    def private(self) -> str:
        """The name relative to the node that serves it (``/monitor/arm`` -> ``~/arm``)."""
        return "~/" + self.name.split("/", 2)[2]


SIM_NODE = "sim_node"
MONITOR_NODE = "monitor"
OPTIMIZER_NODE = "optimizer"
MOTOR_BRIDGE_NODE = "motor_bridge"

_F64 = "std_msgs/msg/Float64MultiArray"
_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
_TRIGGER = "std_srvs/srv/Trigger"

TORQUE_REQUEST = Topic("/kick/torque_request", _F64, QOS_COMMAND)
EFFORT_COMMANDS = Topic("/effort_controller/commands", _F64, QOS_COMMAND)
PLAN = Topic("/kick/plan", _TRAJECTORY, QOS_LATCHED)
TRAJECTORY_REQUEST = Topic("/kick/trajectory_request", _TRAJECTORY, QOS_LATCHED)
TIMED_TRAJECTORY = Topic("/kick/timed_trajectory", _TRAJECTORY, QOS_COMMAND)
MONITOR_HEARTBEAT = Topic("/kick/monitor_heartbeat", "std_msgs/msg/Header", QOS_COMMAND)
JOINT_STATES = Topic("/joint_states", "sensor_msgs/msg/JointState", QOS_STATE)
TOE_WRENCH = Topic("/toe_force/wrench", "geometry_msgs/msg/WrenchStamped", QOS_STATE)
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", QOS_STATE)
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", QOS_DIAGNOSTICS)
SIM_MARKERS = Topic(f"/{SIM_NODE}/markers", "visualization_msgs/msg/MarkerArray", QOS_STATE)
MONITOR_BUDGET = Topic(f"/{MONITOR_NODE}/budget", _F64, QOS_COMMAND)
ROBOT_DESCRIPTION = Topic("/robot_description", "std_msgs/msg/String", QOS_LATCHED)

#: Every topic of the contract.
TOPICS: tuple[Topic, ...] = (
    PLAN, TORQUE_REQUEST, EFFORT_COMMANDS, JOINT_STATES, TOE_WRENCH, CLOCK, DIAGNOSTICS,
    SIM_MARKERS, TRAJECTORY_REQUEST, TIMED_TRAJECTORY, MONITOR_HEARTBEAT, MONITOR_BUDGET,
    ROBOT_DESCRIPTION,
)
#: What a kick's bag holds: every topic but ``/robot_description`` (the package's URDF,
#: published by the motor bridge or robot_state_publisher on hardware only).
RECORDED_TOPICS: tuple[Topic, ...] = tuple(t for t in TOPICS if t is not ROBOT_DESCRIPTION)

SIM_RESET = Service(f"/{SIM_NODE}/reset", _TRIGGER)
SIM_PAUSE = Service(f"/{SIM_NODE}/pause", "std_srvs/srv/SetBool")
MONITOR_ARM = Service(f"/{MONITOR_NODE}/arm", _TRIGGER)
MONITOR_DISARM = Service(f"/{MONITOR_NODE}/disarm", _TRIGGER)
MONITOR_ESTOP = Service(f"/{MONITOR_NODE}/estop", _TRIGGER)
MONITOR_EXECUTE = Service(f"/{MONITOR_NODE}/execute", _TRIGGER)
MOTOR_BRIDGE_ESTOP = Service(f"/{MOTOR_BRIDGE_NODE}/estop", _TRIGGER)

#: Every service of the contract.
SERVICES: tuple[Service, ...] = (
    SIM_RESET, SIM_PAUSE, MONITOR_ARM, MONITOR_DISARM, MONITOR_ESTOP, MONITOR_EXECUTE,
    MOTOR_BRIDGE_ESTOP,
)

# ------------------------------------------------------------------ joints, frames, statuses
#: Actuated joints: the joint_names of the plans, the layout of every torque array.
PLAN_JOINTS = ("ankle", "knee", "hip")
#: The passive prismatic joint of the torso (its position is the torso height y4, m).
RAIL_JOINT = "rail"
#: Joints of ``/joint_states``, in order.
STATE_JOINTS = (*PLAN_JOINTS, RAIL_JOINT)
#: Frame of the toe wrench and of the markers: the wall line is y = 0.
WALL_FRAME = "wall"
#: ``DiagnosticStatus.hardware_id`` of everything about the leg.
HARDWARE_ID = "kick_leg"


def status_name(node: str) -> str:
    """The ``DiagnosticStatus.name`` a node reports under on ``/diagnostics``."""
    return f"kick_ros/{node}"


SIM_STATUS = status_name(SIM_NODE)
MONITOR_STATUS = status_name(MONITOR_NODE)
OPTIMIZER_STATUS = status_name(OPTIMIZER_NODE)
MOTOR_BRIDGE_STATUS = status_name(MOTOR_BRIDGE_NODE)
