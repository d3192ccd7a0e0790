"""The bag recorder over real DDS: a burst far above the control rate is recorded whole,
in order, while nobody spins the recording node (the recorder takes
from its subscriptions in its own thread); log times are reception times; close drains."""
from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from kick_ros.bag import read_bag, read_bag_raw  # noqa: E402
from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS, BagRecorder, RECORD_DEPTH  # noqa: E402

DOMAIN_ID = 230 + os.getpid() % 3
BURST = 3 * RECORD_DEPTH  # more than one subscription queue can hold


@pytest.fixture()
def context(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def _wait(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_a_burst_is_recorded_whole_without_an_executor(context, tmp_path):
    node = rclpy.create_node("recorder_host", context=context)
    talker = rclpy.create_node("talker", context=context)
    topic = next(t for t in CONTRACT_TOPICS if t.name == "/joint_states")
    pub = talker.create_publisher(JointState, topic.name, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=BURST, reliability=ReliabilityPolicy.RELIABLE))
    recorder = BagRecorder(node, tmp_path / "bag", topics=[topic])
    try:
        assert _wait(lambda: pub.get_subscription_count() == 1), "no discovery"
        sent = []
        t0 = time.time_ns()
        for k in range(BURST):
            msg = JointState(name=["ankle", "knee", "hip", "rail"],
                             position=[k * 1e-3, 0.0, 0.0, 0.5], velocity=[0.0] * 4,
                             effort=[0.0] * 4)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            pub.publish(msg)
            sent.append(serialize_message(msg))
        t1 = time.time_ns()
        assert _wait(lambda: recorder.counts[topic.name] == BURST), recorder.counts
    finally:
        recorder.close()
        talker.destroy_node()
        node.destroy_node()
    assert recorder.error is None
    decoded = list(read_bag(tmp_path / "bag"))
    assert len(decoded) == BURST
    assert [m.message.position[0] for m in decoded] == [k * 1e-3 for k in range(BURST)]
    # the bytes as they came, decoded, are the messages sent (compared decoded: CDR padding
    # bytes are not defined -- serialize_message itself was seen to leave a 0x01 in one)
    raw = [deserialize_message(m.data, JointState) for m in read_bag_raw(tmp_path / "bag")]
    assert raw == [deserialize_message(data, JointState) for data in sent]
    # log times: the reception (wall clock here: no sim time), within the burst's window
    stamps = [m.timestamp_ns for m in decoded]
    assert t0 <= stamps[0] and stamps[-1] <= t1 + 5 * 10**9
    assert stamps == sorted(stamps)


def test_close_is_idempotent_and_finishes_the_bag(context, tmp_path):
    node = rclpy.create_node("recorder_host2", context=context)
    recorder = BagRecorder(node, tmp_path / "bag")
    recorder.close()
    recorder.close()
    node.destroy_node()
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    assert recorder.error is None
