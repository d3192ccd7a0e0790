"""Record the contract's topics to an MCAP rosbag2 bag from ``raw=True`` subscriptions.

A :class:`BagRecorder` lives on a node (the monitor, through its ``recorder_factory``
hook, the ``recorder`` executable, or any other): it opens a :class:`kick_ros.bag.BagWriter`,
registers each topic with the QoS its publishers offer (the contract's profiles when none
is up yet), and writes every message's CDR bytes in the order of reception, with log
times from :class:`kick_ros.bag.logtime.LogTimeline`: under ``use_sim_time`` the sim time
of the last ``/clock`` received before the message (as ``ros2 bag record --use-sim-time``
reads the node clock), continued across a clock that goes back, so the bag's times are
times of the kick and never go back. :func:`recorder_factory` makes the monitor's hook.
"""
from __future__ import annotations

import bisect
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag import BagWriter
from ..bag.logtime import LogTimeline
from ..contract import CLOCK, RECORDED_TOPICS
from .common import qos_profile
from .messages import message_class
from .taking import clock_ns, never_called, private_node, take

__all__ = ["BagRecorder", "CONTRACT_TOPICS", "RecordedTopic", "recorder_factory"]

#: Depth of the recorder's own subscriptions: it must never be the one that drops.
RECORD_DEPTH = 1000


@dataclass(frozen=True)
class RecordedTopic:
    """One topic to record: name, ROS type name, message class, the contract's QoS."""

    name: str
    type_name: str
    msg_class: type
    qos: QoSProfile


#: The topics of a kick's bag (:data:`kick_ros.contract.RECORDED_TOPICS`).
CONTRACT_TOPICS: tuple[RecordedTopic, ...] = tuple(
    RecordedTopic(t.name, t.type, message_class(t.type), qos_profile(t))
    for t in RECORDED_TOPICS)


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
    keep the monitor's executor thread busy and the recorder's queues overflowed.

    Order: each pass notes the system time, takes every queue empty, and writes the
    messages received before that instant sorted by reception time (DDS's reception
    timestamp); later ones wait for the next pass. Every message received before the
    instant was in a queue by then, so the bag holds messages in reception order, and
    their log times (:class:`~kick_ros.bag.logtime.LogTimeline`: ``node``'s clock type
    decides sim time or reception time) never go back.

    Args:
        node: the node whose clock decides the log times (sim time under use_sim_time).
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
        self._taker = private_node(node, "recorder")
        self._subs: list[tuple[str, Any]] = []
        for topic in topics:
            offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic.name)]
            self.writer.add_topic(topic.name, topic.type_name, offered_qos=offered or [topic.qos])
            self.counts[topic.name] = 0
            self._subs.append((topic.name, self._taker.create_subscription(
                topic.msg_class, topic.name, never_called, _subscription_qos(topic),
                raw=True)))
        self._await_matches(match_timeout_s)
        self.timeline = LogTimeline(sim_time=node.get_clock().ros_time_is_active)
        # taken but received after the last pass's instant: (received ns, n, topic, cdr)
        self._held: list[tuple[int, int, str, bytes]] = []
        self._taken = 0
        self._thread = threading.Thread(target=self._run, name="bag_recorder", daemon=True)
        self._thread.start()
        node.get_logger().info(f"recording {len(topics)} topics to {self.path} (log times: "
                               f"{'sim time' if self.timeline.sim_time else 'reception time'})")

    def unmatched(self, topics: Sequence[str]) -> list[str]:
        """Those of ``topics`` that no publisher is matched with yet (a recorder started
        before its publishers would miss their first messages)."""
        counts = {name: sub.get_publisher_count() for name, sub in self._subs}
        return [t for t in topics if counts.get(t, 0) < 1]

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

    def _pass(self, *, final: bool = False) -> int:
        """Take every waiting message, write those received before this pass began (all
        of them if ``final``) in reception order; how many were taken."""
        instant = time.time_ns()
        batch = self._held
        taken = 0
        for name, sub in self._subs:
            while True:
                got = take(sub, raw=True)
                if got is None:
                    break
                data, info = got
                received = int(info.get("received_timestamp") or 0) or time.time_ns()
                self._taken += 1
                batch.append((received, self._taken, name, data))
                taken += 1
        batch.sort()
        cut = len(batch) if final else bisect.bisect_left(batch, (instant,))
        ready, self._held = batch[:cut], batch[cut:]
        timeline, clock = self.timeline, self.node.get_clock()
        for received, _, name, data in ready:
            if name == CLOCK.name:
                sim_ns = clock_ns(data)
                if sim_ns is not None:
                    timeline.clock(sim_ns)
            fallback = max(0, clock.now().nanoseconds) if timeline.waiting_for_clock else 0
            self.writer.write(name, data, log_time_ns=timeline.log_time(
                received, fallback_ns=fallback))
            self.counts[name] += 1
        return taken

    def _run(self) -> None:
        try:
            while not self._closed.is_set():
                if not self._pass():
                    self._closed.wait(self.poll_period_s)
            self._pass(final=True)  # what arrived before close()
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
        tl = self.timeline
        notes = [f"{tl.clock_steps_back} step(s) back of /clock continued on the bag's "
                 "timeline"] if tl.clock_steps_back else []
        if tl.held_back:
            notes.append(f"{tl.held_back} message(s) logged at the previous message's time")
        self.node.get_logger().info(
            f"bag {self.path} closed: {sum(self.counts.values())} messages"
            + (f" ({'; '.join(notes)})" if notes else ""))


def recorder_factory(path: str | Path, **options: Any) -> Callable[[Node], BagRecorder]:
    """A ``recorder_factory`` for :class:`kick_ros.nodes.monitor_node.MonitorNode`: records
    into ``path`` from the monitor's activation to its deactivation."""
    def make(node: Node) -> BagRecorder:
        return BagRecorder(node, path, **options)
    return make
