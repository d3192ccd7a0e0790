"""BagWriter: real rclpy-serialised messages read back by rosbags and by the mcap reader."""
from __future__ import annotations

import array
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from rclpy.serialization import serialize_message  # noqa: E402

from kick_ros.bag import (  # noqa: E402
    BagExistsError,
    BagWriteError,
    BagWriter,
    MessageTypeError,
    QosError,
    QosProfile,
    TopicError,
    count_messages,
    read_bag,
    read_bag_raw,
)
from kick_ros.bag.msgdefs import DELIMITER, message_definition  # noqa: E402
from kick_ros.bag.offered_qos import DURATION_INFINITE_NS  # noqa: E402

TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
    "/toe_force/wrench": "geometry_msgs/msg/WrenchStamped",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/kick/plan": "trajectory_msgs/msg/JointTrajectory",
}
RELIABLE = QosProfile(history=1, depth=10, reliability=1, durability=2)
LATCHED = QosProfile(history=1, depth=1, reliability=1, durability=1)
BEST_EFFORT_INF = QosProfile(history=3, depth=0, reliability=2, durability=2,
                             deadline_ns=DURATION_INFINITE_NS, lifespan_ns=DURATION_INFINITE_NS,
                             liveliness=1, liveliness_lease_duration_ns=DURATION_INFINITE_NS)
QOS = {"/kick/plan": [LATCHED], "/clock": [BEST_EFFORT_INF],
       "/joint_states": [RELIABLE, BEST_EFFORT_INF]}


def _stamp(msg_stamp, t_ns: int) -> None:
    msg_stamp.sec, msg_stamp.nanosec = divmod(t_ns, 1_000_000_000)


def make_message(topic: str, rng: random.Random, t_ns: int):
    """A message of ``topic``'s type with seeded random content (rclpy objects)."""
    from builtin_interfaces.msg import Duration
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    def vec(n):
        return [rng.uniform(-10, 10) for _ in range(n)]

    if topic == "/joint_states":
        m = JointState(name=["ankle", "knee", "hip", "rail"], position=vec(4), velocity=vec(4),
                       effort=vec(3) + [0.0])
        _stamp(m.header.stamp, t_ns)
    elif topic == "/effort_controller/commands":
        m = Float64MultiArray(data=vec(3))
    elif topic == "/toe_force/wrench":
        m = WrenchStamped()
        _stamp(m.header.stamp, t_ns)
        m.header.frame_id = "wall"
        m.wrench.force.x, m.wrench.force.y = rng.uniform(-50, 50), rng.uniform(0, 500)
        m.wrench.torque.z = rng.uniform(-1, 1)
    elif topic == "/diagnostics":
        m = DiagnosticArray()
        _stamp(m.header.stamp, t_ns)
        m.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name="monitor: budget",
                                     message="budget used 42 %", hardware_id="leg",
                                     values=[KeyValue(key="J_used", value=f"{rng.random():.6f}"),
                                             KeyValue(key="fault", value="")])]
    elif topic == "/clock":
        m = Clock()
        _stamp(m.clock, t_ns)
    else:
        m = JointTrajectory(joint_names=["ankle", "knee", "hip"])
        _stamp(m.header.stamp, t_ns)
        for k in range(4):
            p = JointTrajectoryPoint(positions=vec(3), velocities=vec(3), effort=vec(3))
            p.time_from_start = Duration(sec=0, nanosec=20_000_000 * k)
            m.points.append(p)
    return m


def same(ours, theirs) -> bool:
    """Field-by-field equality of an rclpy message and a rosbags/mcap_ros2 decoded one."""
    if hasattr(ours, "get_fields_and_field_types"):
        return all(same(getattr(ours, f), getattr(theirs, f))
                   for f in ours.get_fields_and_field_types())
    if isinstance(ours, bytes) and len(ours) == 1 and isinstance(theirs, int):
        return ours[0] == theirs  # rclpy's `byte` is bytes, the decoders give an int
    if isinstance(ours, (list, tuple, array.array, np.ndarray)):
        a, b = list(ours), list(theirs)
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return ours == theirs


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A bag of all six contract types, with its messages kept as written."""
    rng = random.Random(7)
    bag = tmp_path_factory.mktemp("bags") / "run_042"
    expected = []  # (topic, msgtype, t_ns, rclpy message, raw bytes)
    t = 1_700_000_000_000_000_000
    with BagWriter(bag, custom_data={"run": "run_042"}) as w:
        for topic, msgtype in TOPICS.items():
            w.add_topic(topic, msgtype, offered_qos=QOS.get(topic, [RELIABLE]))
        names = list(TOPICS)
        for i in range(600):
            topic = names[rng.randrange(len(names))]
            t += rng.choice([0, 1000, 1_000_000])  # ties included, never backwards
            msg = make_message(topic, rng, t)
            raw = serialize_message(msg)
            w.write(topic, raw, log_time_ns=t, sequence=i)
            expected.append((topic, TOPICS[topic], t, msg, bytes(raw)))
    return bag, expected


def test_rosbags_reads_everything_in_order(written):
    from rosbags.highlevel import AnyReader

    from kick_ros.bag.reader import deserialize
    bag, expected = written
    with AnyReader([bag]) as reader:
        got = [(c.topic, c.msgtype, ts, deserialize(reader.typestore, raw, c.msgtype),
                bytes(raw)) for c, ts, raw in reader.messages()]
        assert reader.message_count == len(expected)
        assert reader.start_time == expected[0][2]
        assert reader.end_time == expected[-1][2] + 1  # rosbags' end is exclusive
    assert len(got) == len(expected)
    # log-time order; ties keep write order inside a chunk, so compare sorted streams
    assert [g[2] for g in got] == sorted(e[2] for e in expected)
    key = lambda r: (r[2], r[4])  # noqa: E731
    for g, e in zip(sorted(got, key=key), sorted(expected, key=key)):
        assert (g[0], g[1], g[2], g[4]) == (e[0], e[1], e[2], e[4])
        assert same(e[3], g[3]), f"{e[0]} content differs"


def test_mcap_reader_sees_rosbag2_records(written):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag, expected = written
    with open(bag / "run_042_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(expected)
        per_topic = {}
        for e in expected:
            per_topic[e[0]] = per_topic.get(e[0], 0) + 1
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == per_topic
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr"
            assert schema.encoding == "ros2msg" and schema.name == TOPICS[ch.topic]
            definition = message_definition(schema.name)
            assert schema.data.decode() == definition.text
            assert ch.metadata["topic_type_hash"] == definition.type_hash
            assert definition.type_hash.startswith("RIHS01_")
            profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert len(profiles) == len(QOS.get(ch.topic, [RELIABLE]))
        plan = next(c for c in summary.channels.values() if c.topic == "/kick/plan")
        assert yaml.safe_load(plan.metadata["offered_qos_profiles"]) == [{
            "history": "keep_last", "depth": 1, "reliability": "reliable",
            "durability": "transient_local", "deadline": {"sec": 0, "nsec": 0},
            "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "system_default",
            "liveliness_lease_duration": {"sec": 0, "nsec": 0},
            "avoid_ros_namespace_conventions": False}]
        rosbag2 = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(rosbag2) == 2  # one at open (for crashed files), one at close
        final = yaml.safe_load(rosbag2[-1].metadata["serialized_metadata"])
        assert final["version"] == 9 and final["message_count"] == len(expected)
        decoded = [(ch.topic, msg.log_time, bytes(msg.data), dec, msg.sequence)
                   for _, ch, msg, dec in reader.iter_decoded_messages(log_time_order=False)]
    # file order is write order: raw bytes identical, decoded content equal
    assert [(d[0], d[1], d[2], d[4]) for d in decoded] == \
        [(e[0], e[2], e[4], i) for i, e in enumerate(expected)]
    for d, e in zip(decoded, expected):
        assert same(e[3], d[3])


def test_schema_text_is_rosbag2_concatenation():
    text = message_definition("sensor_msgs/msg/JointState").text
    share = Path(message_definition("sensor_msgs/msg/JointState").source)
    assert text.startswith((share / "JointState.msg").read_text())
    assert text.count(DELIMITER) == 2
    assert "\n" + DELIMITER + "MSG: std_msgs/Header\n" in text
    assert "\n" + DELIMITER + "MSG: builtin_interfaces/Time\n" in text
    diag = message_definition("diagnostic_msgs/DiagnosticArray").text
    blocks = [b.split("\n", 1)[0] for b in diag.split(DELIMITER)[1:]]
    # depth-first, sorted, each dependency once (Header's Time before DiagnosticStatus)
    assert blocks == ["MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
                      "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


def test_qos_and_metadata_yaml_version_9(written):
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2 import Reader
    bag, expected = written
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["version"] == 9 and doc["storage_identifier"] == "mcap"
    assert doc["relative_file_paths"] == ["run_042_0.mcap"]
    assert doc["message_count"] == len(expected)
    assert doc["starting_time"]["nanoseconds_since_epoch"] == expected[0][2]
    assert doc["duration"]["nanoseconds"] == expected[-1][2] - expected[0][2]
    assert doc["ros_distro"] and doc["custom_data"] == {"run": "run_042"}
    assert doc["files"][0]["message_count"] == len(expected)
    topics = {t["topic_metadata"]["name"]: t for t in doc["topics_with_message_count"]}
    assert set(topics) == set(TOPICS)
    assert sum(t["message_count"] for t in topics.values()) == len(expected)
    js = topics["/joint_states"]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(js, list) and [p["reliability"] for p in js] == ["reliable", "best_effort"]
    assert js[1]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    with Reader(bag) as reader:
        conn = {c.topic: c for c in reader.connections}
        plan_qos = conn["/kick/plan"].ext.offered_qos_profiles[0]
        assert plan_qos.durability == QosDurability.TRANSIENT_LOCAL and plan_qos.depth == 1
        clock_qos = conn["/clock"].ext.offered_qos_profiles[0]
        assert clock_qos.reliability == QosReliability.BEST_EFFORT
        assert clock_qos.history == QosHistory.UNKNOWN
        assert reader.ros_distro == doc["ros_distro"]


def test_metadata_version_8_for_humble(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability
    from std_msgs.msg import Float64MultiArray
    bag = tmp_path / "humble"
    with BagWriter(bag, metadata_version=8) as w:
        w.add_topic("/kick/plan", "std_msgs/Float64MultiArray", offered_qos=[LATCHED])
        w.write("/kick/plan", serialize_message(Float64MultiArray(data=[1.0])), log_time_ns=5)
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["version"] == 8
    qos_text = doc["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(qos_text, str)
    assert yaml.safe_load(qos_text)[0]["durability"] == 1  # ints before version 9
    with AnyReader([bag]) as reader:
        [conn] = reader.connections
        assert conn.ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
        [(c, t, raw)] = list(reader.messages())
        assert list(reader.deserialize(raw, c.msgtype).data) == [1.0]


def test_rclpy_qos_profile_accepted(tmp_path):
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     deadline=Duration(seconds=1, nanoseconds=5))
    with BagWriter(tmp_path / "q") as w:
        w.add_topic("/x", "std_msgs/msg/Float64MultiArray", offered_qos=[qos])
    doc = yaml.safe_load((tmp_path / "q" / "metadata.yaml").read_text())
    [p] = doc["rosbag2_bagfile_information"]["topics_with_message_count"][0]["topic_metadata"][
        "offered_qos_profiles"]
    assert (p["depth"], p["reliability"], p["durability"]) == (5, "best_effort",
                                                               "transient_local")
    assert p["deadline"] == {"sec": 1, "nsec": 5}


def test_metadata_yaml_exists_from_open_and_tracks_flushes(tmp_path):
    from std_msgs.msg import Float64MultiArray
    now = [0]
    bag = tmp_path / "live"
    w = BagWriter(bag, background_flush=False, clock_ns=lambda: now[0])
    w.open()
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == 0 and doc["topics_with_message_count"] == []
    w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
    assert not w.poll()  # a new topic is in the file and the yaml at once, before any message
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert [t["topic_metadata"]["name"] for t in doc["topics_with_message_count"]] == ["/c"]
    raw = serialize_message(Float64MultiArray(data=[2.0]))
    for i in range(10):
        w.write("/c", raw, log_time_ns=100 + i)
    now[0] = 200_000_000  # the open chunk is now 0.2 s old
    assert w.poll()
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == 10 and doc["duration"]["nanoseconds"] == 9
    w.close()
    w.close()  # idempotent


def test_flush_bound_with_steady_clock(tmp_path):
    """No message stays only in memory longer than flush_period_s of the writer's clock."""
    from std_msgs.msg import Float64MultiArray
    rng = random.Random(3)
    now = [0]
    period = 200_000_000
    w = BagWriter(tmp_path / "bound", background_flush=False, clock_ns=lambda: now[0])
    w.open()
    w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
    raw = serialize_message(Float64MultiArray(data=[1.0, 2.0, 3.0]))
    written_at = []
    for _ in range(3000):
        now[0] += rng.choice([10_000, 1_000_000, 3_000_000, 60_000_000])
        if rng.random() < 0.2:
            w.poll()  # the background thread's call
        else:
            w.write("/c", raw, log_time_ns=now[0])
            written_at.append(now[0])
        old = sum(1 for t in written_at if t <= now[0] - period)
        assert w.durable_message_count >= old
        assert w.durable_message_count <= w.message_count == len(written_at)
    assert w.flush_count > 10
    w.close()
    assert w.durable_message_count == len(written_at)


def test_file_is_readable_while_recording(tmp_path):
    """A snapshot of the file between flushes (what SIGKILL leaves) reads as it is."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import Float64MultiArray
    now = [0]
    bag = tmp_path / "open"
    w = BagWriter(bag, background_flush=False, clock_ns=lambda: now[0])
    w.open()
    w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
    w.add_topic("/d", "std_msgs/msg/Float64MultiArray")
    for i in range(50):
        w.write("/c" if i % 2 else "/d",
                serialize_message(Float64MultiArray(data=[float(i)])), log_time_ns=i)
        now[0] += 10_000_000
    durable = w.durable_message_count
    assert 0 < durable < 50
    snap = tmp_path / "snap"
    shutil.copytree(bag, snap)
    (snap / "open_0.mcap").rename(snap / "snap_0.mcap")
    meta = (snap / "metadata.yaml").read_text().replace("open_0.mcap", "snap_0.mcap")
    (snap / "metadata.yaml").write_text(meta)
    with AnyReader([snap]) as reader:
        values = [reader.deserialize(raw, c.msgtype).data[0] for c, _, raw in reader.messages()]
    assert values == [float(i) for i in range(durable)]
    with open(snap / "snap_0.mcap", "rb") as fh:
        assert len(list(make_reader(fh).iter_messages())) == durable
    w.close()


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_round_trip(tmp_path, compression):
    from std_msgs.msg import Float64MultiArray
    bag = tmp_path / compression
    with BagWriter(bag, compression=compression, chunk_size_bytes=4096) as w:
        w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
        for i in range(500):
            w.write("/c", serialize_message(Float64MultiArray(data=[float(i)] * 8)),
                    log_time_ns=i)
    got = [m.message.data[0] for m in read_bag(bag)]
    assert got == [float(i) for i in range(500)]
    assert count_messages(bag) == {"/c": 500}


def test_read_helpers(written):
    bag, expected = written
    rows = list(read_bag(bag, topics=["/toe_force/wrench"]))
    wrench = [e for e in expected if e[0] == "/toe_force/wrench"]
    assert len(rows) == len(wrench) > 0
    topic, msgtype, t, msg = rows[0]
    assert (topic, msgtype, t) == (wrench[0][0], wrench[0][1], wrench[0][2])
    assert msg.wrench.force.y == wrench[0][3].wrench.force.y and msg.header.frame_id == "wall"
    raw = list(read_bag_raw(bag, topics=["/kick/plan"]))
    assert [r.data for r in raw] == [e[4] for e in expected if e[0] == "/kick/plan"]
    counts = count_messages(bag)
    assert sum(counts.values()) == len(expected) and set(counts) == set(TOPICS)


def test_bad_input_is_rejected(tmp_path):
    from std_msgs.msg import Float64MultiArray
    raw = serialize_message(Float64MultiArray(data=[1.0]))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(BagExistsError, match="not empty"):
        BagWriter(tmp_path / "full").open()
    with pytest.raises(BagWriteError, match="metadata_version"):
        BagWriter(tmp_path / "v", metadata_version=7)
    with pytest.raises(BagWriteError, match="flush_period_s"):
        BagWriter(tmp_path / "v", flush_period_s=0)
    with pytest.raises(BagWriteError, match="compression"):
        BagWriter(tmp_path / "v", compression="gzip")
    w = BagWriter(tmp_path / "ok")
    with pytest.raises(BagWriteError, match="not open"):
        w.write("/c", raw, log_time_ns=0)
    with w:
        with pytest.raises(TopicError, match="fully qualified"):
            w.add_topic("joint_states", "sensor_msgs/msg/JointState")
        with pytest.raises(MessageTypeError, match="pkg/msg/Name"):
            w.add_topic("/a", "JointState")
        with pytest.raises(MessageTypeError, match="no .msg file"):
            w.add_topic("/a", "nosuch_msgs/msg/Thing")
        with pytest.raises(QosError, match="reliability"):
            w.add_topic("/a", "std_msgs/msg/Float64MultiArray",
                        offered_qos=[QosProfile(reliability=9)])
        with pytest.raises(QosError, match="expected QosProfile"):
            w.add_topic("/a", "std_msgs/msg/Float64MultiArray", offered_qos=["reliable"])
        w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
        with pytest.raises(TopicError, match="added twice"):
            w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
        with pytest.raises(TopicError, match="before add_topic"):
            w.write("/nope", raw, log_time_ns=0)
        with pytest.raises(BagWriteError, match="raw CDR"):
            w.write("/c", Float64MultiArray(data=[1.0]), log_time_ns=0)
        with pytest.raises(BagWriteError, match="log_time_ns"):
            w.write("/c", raw, log_time_ns=-1)
        with pytest.raises(BagWriteError, match="log_time_ns"):
            w.write("/c", raw, log_time_ns=1.5)
        w.write("/c", raw, log_time_ns=1)
    with pytest.raises(BagWriteError, match="already closed"):
        w.write("/c", raw, log_time_ns=2)
    for exc in (BagExistsError, BagWriteError, TopicError, MessageTypeError, QosError):
        assert "\n" not in str(exc("x"))


def test_background_thread_flushes_an_idle_chunk(tmp_path):
    """With no further writes, the flush thread still hands the last chunk to the OS."""
    import time

    from std_msgs.msg import Float64MultiArray
    now = [0]
    with BagWriter(tmp_path / "idle", flush_period_s=0.05, clock_ns=lambda: now[0]) as w:
        w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
        for i in range(5):
            w.write("/c", serialize_message(Float64MultiArray(data=[float(i)])),
                    log_time_ns=i)
        assert w.durable_message_count == 0  # the chunk is 0 s old on the writer's clock
        now[0] = 10**9  # it is now older than the period: only the thread can flush it
        deadline = time.monotonic() + 30.0  # liveness only; typically < 0.02 s
        while w.durable_message_count < 5 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert w.durable_message_count == 5
        doc = yaml.safe_load((tmp_path / "idle" / "metadata.yaml").read_text())
        assert doc["rosbag2_bagfile_information"]["message_count"] == 5


def test_write_refuses_a_log_time_before_the_previous_one(tmp_path):
    """rosbags reads a bag without a summary in file order and refuses one whose log times
    go back, so the writer takes messages in log-time order only; what was written stays."""
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import Float64MultiArray

    from kick_ros.bag import LogTimeError
    raw = serialize_message(Float64MultiArray(data=[1.0]))
    with BagWriter(tmp_path / "order") as w:
        w.add_topic("/a", "std_msgs/msg/Float64MultiArray")
        w.add_topic("/b", "std_msgs/msg/Float64MultiArray")
        w.write("/a", raw, log_time_ns=100)
        w.write("/b", raw, log_time_ns=100)  # equal times are in order
        with pytest.raises(LogTimeError, match=r"topic /a: log_time_ns 99 is before the "
                                               r"previous message's 100"):
            w.write("/a", raw, log_time_ns=99)
        w.write("/a", raw, log_time_ns=101)
        assert w.last_log_time_ns == 101 and w.message_count == 3
    with AnyReader([tmp_path / "order"]) as reader:
        assert [t for _, t, _ in reader.messages()] == [100, 100, 101]


def test_metadata_yaml_never_describes_more_than_the_file(tmp_path, monkeypatch):
    """At every instant a reader can see (before and after each write of the file or of the
    yaml), metadata.yaml lists every topic the file holds, with the file's type and QoS,
    and counts no more messages than the file holds: rosbags (folder) reads it as it is."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import Float64MultiArray

    import kick_ros.bag.writer as writer_mod
    bag = tmp_path / "consistent"
    mcap_path = bag / "consistent_0.mcap"
    seen = []

    def check(when: str) -> None:
        if not (bag / "metadata.yaml").exists():
            return
        doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        listed = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in doc["topics_with_message_count"]}
        with open(mcap_path, "rb") as fh:
            reader = make_reader(fh)
            msgs = [(ch.topic, m.log_time) for _, ch, m in
                    reader.iter_messages(log_time_order=False)]
            channels = {c.topic for c in reader.get_summary().channels.values()} \
                if reader.get_summary() else {t for t, _ in msgs}
        held = {t: sum(1 for x, _ in msgs if x == t) for t in channels}
        assert set(held) <= set(listed), f"{when}: file topics {held} not in yaml {listed}"
        assert all(listed[t] <= held.get(t, 0) for t in listed), f"{when}: {listed} > {held}"
        assert doc["message_count"] == sum(listed.values()) <= len(msgs)
        with AnyReader([bag]) as r:
            got = [(c.topic, t) for c, t, _ in r.messages()]
        assert sorted(got) == sorted(msgs), when
        seen.append((when, sum(listed.values()), len(msgs)))

    real_pwrite, real_yaml = BagWriter._pwrite, writer_mod.write_metadata_yaml

    def pwrite(self, data, offset):
        check("before pwrite")
        real_pwrite(self, data, offset)
        check("after pwrite")

    def write_yaml(path, summary):
        check("before yaml")
        real_yaml(path, summary)
        check("after yaml")
    monkeypatch.setattr(BagWriter, "_pwrite", pwrite)
    monkeypatch.setattr(writer_mod, "write_metadata_yaml", write_yaml)
    now = [0]
    raw = serialize_message(Float64MultiArray(data=[3.0]))
    w = BagWriter(bag, background_flush=False, clock_ns=lambda: now[0])
    w.open()
    w.add_topic("/a", "std_msgs/msg/Float64MultiArray")
    for i in range(30):
        if i == 12:
            w.add_topic("/b", "std_msgs/msg/Float64MultiArray")  # a topic added mid-way
        w.write("/b" if i > 12 and i % 2 else "/a", raw, log_time_ns=1000 + i)
        now[0] += 50_000_000
    w.close()
    check("closed")
    # the yaml lagged the file somewhere (between a flush and its yaml) and caught up
    assert any(n < m for _, n, m in seen) and seen[-1][1] == seen[-1][2] == 30


def test_open_refuses_a_file_another_process_locked(tmp_path, monkeypatch):
    # the window between O_EXCL create and flock cannot be hit on purpose: force the loss
    import kick_ros.bag.writer as writer_mod
    monkeypatch.setattr(writer_mod, "lock_file", lambda fd: False)
    w = BagWriter(tmp_path / "raced")
    with pytest.raises(BagWriteError, match="locked by another process"):
        w.open()
    w.close()  # nothing left open: close is a no-op
    with pytest.raises(BagWriteError, match="already closed"):
        w.write("/c", b"\x00\x01\x00\x00", log_time_ns=1)


@pytest.mark.parametrize("version", [8, 9])
def test_offered_qos_strings_parse_back_in_rosbags(version):
    # what rosbags reads from the channel metadata is the profile written, for every policy
    from rosbags.rosbag2.metadata import parse_qos as rosbags_parse_qos

    from kick_ros.bag.offered_qos import dump_qos_string, parse_qos
    profiles = [QosProfile(), QosProfile(history=2, depth=0, reliability=2, durability=1,
                                         liveliness=3, deadline_ns=1_500_000_000,
                                         lifespan_ns=DURATION_INFINITE_NS,
                                         liveliness_lease_duration_ns=7,
                                         avoid_ros_namespace_conventions=True),
                QosProfile(history=0, reliability=4, durability=4, liveliness=5)]
    text = dump_qos_string(profiles, version=version)
    assert rosbags_parse_qos(text) == [p.to_rosbags() for p in profiles]
    assert parse_qos(text) == profiles
