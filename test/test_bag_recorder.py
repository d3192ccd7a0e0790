"""The bag recorder over real DDS: a burst far above the control rate is recorded whole,
in order, while nobody spins the recording node (the recorder takes
from its subscriptions in its own thread); log times are reception times; close drains."""
from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from kick_ros.bag import read_bag, read_bag_raw  # noqa: E402
from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS, BagRecorder, RECORD_DEPTH  # noqa: E402

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("bag_recorder")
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


def _state(ns: int, k: int):
    from geometry_msgs.msg import WrenchStamped
    js = JointState(name=["ankle", "knee", "hip", "rail"], position=[k * 1e-3, 0.0, 0.0, 0.5],
                    velocity=[0.0] * 4, effort=[0.0] * 4)
    js.header.stamp.sec, js.header.stamp.nanosec = divmod(ns, 10**9)
    wr = WrenchStamped()
    wr.header.stamp.sec, wr.header.stamp.nanosec = divmod(ns, 10**9)
    wr.wrench.force.y = float(k)
    return js, wr


def test_sim_time_bag_is_in_log_order_at_every_instant_and_across_a_clock_reset(context, tmp_path):
    """Three topics at once on sim time, two kicks (the clock goes back to 0 between them):
    a copy of the bag taken while recording (what a SIGKILL leaves) opens as it is in
    rosbags and mcap; the closed bag holds every message, in non-decreasing log time, the
    second kick after the first; header stamps keep the sim time."""
    import shutil

    from geometry_msgs.msg import WrenchStamped
    from mcap.reader import make_reader
    from rclpy.parameter import Parameter
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock

    from kick_ros.bag.logtime import clock_segments, place_stamp
    from kick_ros.nodes.messages import stamp_ns

    node = rclpy.create_node("recorder_sim", context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True)])
    talker = rclpy.create_node("sim_talker", context=context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    pubs = {"/clock": talker.create_publisher(Clock, "/clock", qos),
            "/joint_states": talker.create_publisher(JointState, "/joint_states", qos),
            "/toe_force/wrench": talker.create_publisher(WrenchStamped, "/toe_force/wrench", qos)}
    topics = [t for t in CONTRACT_TOPICS if t.name in pubs]
    recorder = BagRecorder(node, tmp_path / "bag", topics=topics, flush_period_s=0.05)
    n = 400
    snapshot = tmp_path / "snapshot"
    try:
        # /clock: the recorder's subscription and the sim-time node's own clock's
        assert _wait(lambda: all(p.get_subscription_count() == (2 if t == "/clock" else 1)
                                 for t, p in pubs.items()))
        assert recorder.timeline.sim_time
        for kick in range(2):
            for k in range(n):
                ns = k * 1_000_000
                js, wr = _state(ns, k)
                pubs["/joint_states"].publish(js)     # the state first, as sim_node does
                pubs["/toe_force/wrench"].publish(wr)
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(ns, 10**9)
                pubs["/clock"].publish(clock)
                if k % 50 == 0:
                    time.sleep(0.02)                   # let the writer flush mid-kick
                if kick == 1 and k == n // 2:
                    shutil.copytree(tmp_path / "bag", snapshot)
        assert _wait(lambda: sum(recorder.counts.values()) == 6 * n), recorder.counts
    finally:
        recorder.close()
        talker.destroy_node()
        node.destroy_node()
    assert recorder.error is None and recorder.timeline.clock_steps_back == 1

    def read(folder):
        with open(next(folder.glob("*.mcap")), "rb") as fh:
            direct = [(ch.topic, m.log_time) for _, ch, m in
                      make_reader(fh).iter_messages(log_time_order=False)]
        with AnyReader([folder]) as reader:       # no default typestore: the bag's own
            via = [(c.topic, t) for c, t, _ in reader.messages()]
        assert via == direct
        logs = [t for _, t in direct]
        assert logs == sorted(logs), "log times go back in the file"
        return direct
    partial = read(snapshot)
    assert n < len(partial) < 6 * n
    full = read(tmp_path / "bag")
    assert len(full) == 6 * n
    msgs = list(read_bag(tmp_path / "bag"))
    clocks = [(m.timestamp_ns, stamp_ns(m.message.clock)) for m in msgs if m.topic == "/clock"]
    segments = clock_segments(clocks)
    assert len(segments) == 2 and segments[0].offset_ns == 0
    assert segments[1].offset_ns >= (n - 2) * 1_000_000  # the second kick after the first
    states = [m for m in msgs if m.topic == "/joint_states"]
    stamps = [stamp_ns(m.message.header.stamp) for m in states]
    assert stamps == [k * 1_000_000 for k in range(n)] * 2
    placed = [place_stamp(segments, s, m.timestamp_ns) for s, m in zip(stamps, states)]
    assert placed == sorted(placed) and placed[n] > placed[n - 1]
    # the log time is the reception's sim time: the state of instant k arrives before
    # the /clock of k, so it is logged within a few ticks (the talker's bursts) of it
    assert max(abs(p - m.timestamp_ns) for p, m in zip(placed, states)) <= 5_000_000
