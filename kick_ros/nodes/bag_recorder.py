"""Record the contract's topics to an MCAP rosbag2 bag from ``raw=True`` subscriptions.

A :class:`BagRecorder` lives on a node (the monitor, through its ``recorder_factory``
hook, or any other): it opens a :class:`kick_ros.bag.BagWriter`, registers each topic
with the QoS its publishers offer (the contract's profiles when none is up yet), and
writes every message's CDR bytes as it arrives, with the node's clock as the log time
(sim time under ``use_sim_time``, as ``ros2 bag record --use-sim-time`` does), so the
bag's times are times of the kick. :func:`recorder_factory` makes the monitor's hook.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ..bag import BagWriter
from .common import COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS

__all__ = ["BagRecorder", "CONTRACT_TOPICS", "RecordedTopic", "recorder_factory"]

#: Depth of the recorder's own subscriptions: it must never be the one that drops.
RECORD_DEPTH = 1000
_CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class RecordedTopic:
    """One topic to record: name, ROS type name, message class, the contract's QoS."""

    name: str
    type_name: str
    msg_class: type
    qos: QoSProfile


#: Every topic of shared/design/architecture.md, plus the simulator's markers.
CONTRACT_TOPICS: tuple[RecordedTopic, ...] = (
    RecordedTopic("/kick/plan", "trajectory_msgs/msg/JointTrajectory", JointTrajectory,
                  LATCHED_QOS),
    RecordedTopic("/kick/torque_request", "std_msgs/msg/Float64MultiArray", Float64MultiArray,
                  COMMAND_QOS),
    RecordedTopic("/effort_controller/commands", "std_msgs/msg/Float64MultiArray",
                  Float64MultiArray, COMMAND_QOS),
    RecordedTopic("/joint_states", "sensor_msgs/msg/JointState", JointState, STATE_QOS),
    RecordedTopic("/toe_force/wrench", "geometry_msgs/msg/WrenchStamped", WrenchStamped,
                  STATE_QOS),
    RecordedTopic("/clock", "rosgraph_msgs/msg/Clock", Clock, _CLOCK_QOS),
    RecordedTopic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray,
                  DIAGNOSTICS_QOS),
    RecordedTopic("/sim_node/markers", "visualization_msgs/msg/MarkerArray", MarkerArray,
                  STATE_QOS),
)


def _subscription_qos(topic: RecordedTopic) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST,
                      depth=1 if topic.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      else RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=topic.qos.durability)


class BagRecorder:
    """Records ``topics`` seen by ``node`` into a new bag folder ``path``.

    Args:
        node: the node that owns the subscriptions (its clock stamps the log times).
        path: bag folder to create (must not exist or be empty).
        topics: what to record (default :data:`CONTRACT_TOPICS`).
        **writer_options: passed to :class:`kick_ros.bag.BagWriter`.
    """

    def __init__(self, node: Node, path: str | Path, *,
                 topics: Sequence[RecordedTopic] = CONTRACT_TOPICS,
                 **writer_options: Any) -> None:
        self.node = node
        self.path = Path(path)
        self.writer = BagWriter(self.path, **writer_options)
        self.writer.open()
        self.counts: dict[str, int] = {}
        self._subs: list[Any] = []
        self._closed = False
        for topic in topics:
            offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic.name)]
            self.writer.add_topic(topic.name, topic.type_name, offered_qos=offered or [topic.qos])
            self.counts[topic.name] = 0
            self._subs.append(node.create_subscription(
                topic.msg_class, topic.name, self._callback(topic.name), _subscription_qos(topic),
                raw=True))
        node.get_logger().info(f"recording {len(topics)} topics to {self.path}")

    def _callback(self, name: str) -> Callable[[bytes], None]:
        def write(data: bytes) -> None:
            if self._closed:
                return
            self.writer.write(name, data, log_time_ns=max(
                0, self.node.get_clock().now().nanoseconds))
            self.counts[name] += 1
        return write

    def close(self) -> None:
        """Stop the subscriptions and finish the bag (summary, metadata.yaml). Idempotent."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subs:
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # the node may already be going down
                pass
        self._subs = []
        self.writer.close()
        self.node.get_logger().info(
            f"bag {self.path} closed: {sum(self.counts.values())} messages")


def recorder_factory(path: str | Path, **options: Any) -> Callable[[Node], BagRecorder]:
    """A ``recorder_factory`` for :class:`kick_ros.nodes.monitor_node.MonitorNode`: records
    into ``path`` from the monitor's activation to its deactivation."""
    def make(node: Node) -> BagRecorder:
        return BagRecorder(node, path, **options)
    return make
