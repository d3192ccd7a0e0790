"""Record the contract's topics to an MCAP rosbag2 bag from ``raw=True`` subscriptions.

A :class:`BagRecorder` lives on a node (the monitor, through its ``recorder_factory``
hook, or any other): it opens a :class:`kick_ros.bag.BagWriter`, registers each topic
with the QoS its publishers offer (the contract's profiles when none is up yet), and
writes every message's CDR bytes as it arrives, with the node's clock as the log time
(sim time under ``use_sim_time``, as ``ros2 bag record --use-sim-time`` does), so the
bag's times are times of the kick. :func:`recorder_factory` makes the monitor's hook.
"""
from __future__ import annotations

import bisect
import struct
import threading
import time
from collections import deque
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

CLOCK_TOPIC = "/clock"
CLOCK_HISTORY = 10_000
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


#: Every topic of shared/design/architecture.md, plus the simulator's markers and the
#: monitor's budget numbers.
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
    RecordedTopic("/monitor/budget", "std_msgs/msg/Float64MultiArray", Float64MultiArray,
                  COMMAND_QOS),
)


def _subscription_qos(topic: RecordedTopic) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST,
                      depth=1 if topic.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      else RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=topic.qos.durability)


class BagRecorder:
    """Records ``topics`` seen by ``node`` into a new bag folder ``path``.

    The subscriptions live on a private node of the same context that no executor spins:
    a thread of the recorder takes their messages directly (``take_message``, about 3 us a
    message here) every millisecond and writes them, instead of one executor callback per
    message (about 80 us here): at 1 kHz on every contract topic the callbacks alone would
    keep the monitor's executor thread busy and the recorder's queues overflowed (issue 5's
    load run lost 68 % of the state messages that way). Log times are ``node``'s clock.

    Args:
        node: the node whose clock stamps the log times (sim time under use_sim_time).
        path: bag folder to create (must not exist or be empty).
        topics: what to record (default :data:`CONTRACT_TOPICS`).
        poll_period_s: how long the thread sleeps when every queue is empty, s.
        match_timeout_s: how long to wait, at most, for every subscription to be matched
            with the publishers already in the graph, s (what they publish before the match
            -- the owner's own diagnostics at activation -- would not be recorded).
        **writer_options: passed to :class:`kick_ros.bag.BagWriter`.
    """

    def __init__(self, node: Node, path: str | Path, *,
                 topics: Sequence[RecordedTopic] = CONTRACT_TOPICS,
                 poll_period_s: float = 0.001, match_timeout_s: float = 1.0,
                 **writer_options: Any) -> None:
        self.node = node
        self.path = Path(path)
        self.poll_period_s = float(poll_period_s)
        self.writer = BagWriter(self.path, **writer_options)
        self.writer.open()
        self.counts: dict[str, int] = {}
        self.error: BaseException | None = None
        self._closed = threading.Event()
        self._taker = Node(f"{node.get_name()}_recorder", context=node.context,
                           start_parameter_services=False, enable_rosout=False)
        self._subs: list[tuple[str, Any]] = []
        for topic in topics:
            offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic.name)]
            self.writer.add_topic(topic.name, topic.type_name, offered_qos=offered or [topic.qos])
            self.counts[topic.name] = 0
            self._subs.append((topic.name, self._taker.create_subscription(
                topic.msg_class, topic.name, _never_called, _subscription_qos(topic),
                raw=True)))
        self._await_matches(match_timeout_s)
        self._clock_sub = dict(self._subs).get(CLOCK_TOPIC)
        # reception time -> sim time of each /clock received (ns), for the log times; ten
        # seconds of history at 1 kHz are far more than the take thread ever lags
        self._clock_received: deque[int] = deque(maxlen=CLOCK_HISTORY)
        self._clock_sim: deque[int] = deque(maxlen=CLOCK_HISTORY)
        self._thread = threading.Thread(target=self._run, name="bag_recorder", daemon=True)
        self._thread.start()
        node.get_logger().info(f"recording {len(topics)} topics to {self.path}")

    def _await_matches(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            late = [name for name, sub in self._subs
                    if sub.get_publisher_count() < self.node.count_publishers(name)]
            if not late:
                return
            if time.monotonic() >= deadline:
                self.node.get_logger().warning(
                    f"bag {self.path}: not yet matched with every publisher of "
                    f"{', '.join(late)} after {timeout_s:g} s; recording anyway")
                return
            time.sleep(0.002)

    def _drain(self) -> int:
        """Take and write every message waiting on every subscription; how many."""
        taken = self._drain_clock()
        for name, sub in self._subs:
            if name == CLOCK_TOPIC:
                continue
            while True:
                got = _take(sub)
                if got is None:
                    break
                self.writer.write(name, got[0], log_time_ns=self._log_time(got[1]))
                self.counts[name] += 1
                taken += 1
        return taken

    def _drain_clock(self) -> int:
        """Take /clock first: its receptions map reception times to sim time."""
        if self._clock_sub is None:
            return 0
        taken = 0
        while True:
            got = _take(self._clock_sub)
            if got is None:
                return taken
            data, info = got
            received = int(info.get("received_timestamp") or 0)
            sim_ns = _clock_ns(data)
            if received and sim_ns is not None and (
                    not self._clock_received or received >= self._clock_received[-1]):
                self._clock_received.append(received)
                self._clock_sim.append(sim_ns)
            self.writer.write(CLOCK_TOPIC, data, log_time_ns=self._log_time(info))
            self.counts[CLOCK_TOPIC] += 1
            taken += 1

    def _log_time(self, info: dict) -> int:
        """The node's clock at the message's reception, ns (what a callback run at once
        would read): under sim time the sim time of the last /clock received before it;
        else the reception time itself."""
        received = int(info.get("received_timestamp") or 0)
        clock = self.node.get_clock()
        if not received:
            return max(0, clock.now().nanoseconds)
        if not clock.ros_time_is_active:
            return received
        if self._clock_sub is not None and (
                not self._clock_received or received > self._clock_received[-1]):
            self._drain_clock()  # a /clock may have come in since the last drain
        k = bisect.bisect_right(self._clock_received, received)
        if k:
            return self._clock_sim[k - 1]
        if self._clock_received:  # before the oldest /clock known: the nearest estimate
            return self._clock_sim[0]
        return max(0, clock.now().nanoseconds)

    def _run(self) -> None:
        try:
            while not self._closed.is_set():
                if not self._drain():
                    self._closed.wait(self.poll_period_s)
            self._drain()  # what arrived before close()
        except BaseException as exc:  # noqa: BLE001  (reported, and the bag stays readable)
            self.error = exc
            if not self._closed.is_set():
                self.node.get_logger().error(f"bag {self.path}: recording stopped: {exc}")

    def close(self) -> None:
        """Take what is waiting, stop, and finish the bag (summary, metadata.yaml). Idempotent."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._thread.join()
        try:
            self._taker.destroy_node()
        except Exception:  # the context may already be going down
            pass
        self._subs = []
        self.writer.close()
        self.node.get_logger().info(
            f"bag {self.path} closed: {sum(self.counts.values())} messages")


def _take(sub: Any) -> tuple[bytes, dict] | None:
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, True)


def _clock_ns(data: bytes) -> int | None:
    """The time in a CDR-serialised rosgraph_msgs/Clock, ns (None if it is not one)."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def _never_called(_: bytes) -> None:  # pragma: no cover  (no executor spins the taker)
    raise AssertionError("the recorder's subscriptions are taken from, not spun")


def recorder_factory(path: str | Path, **options: Any) -> Callable[[Node], BagRecorder]:
    """A ``recorder_factory`` for :class:`kick_ros.nodes.monitor_node.MonitorNode`: records
    into ``path`` from the monitor's activation to its deactivation."""
    def make(node: Node) -> BagRecorder:
        return BagRecorder(node, path, **options)
    return make
