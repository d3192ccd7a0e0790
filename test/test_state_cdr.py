"""The bridge's state messages as bytes (kick_ros/nodes/state_cdr.py) are the messages
rclpy would serialise: same length, and rclpy's deserialiser reads back every field
exactly (the bytes differ only in CDR's padding, which rclpy's serialiser leaves
uninitialised)."""
import random

import pytest

rclpy_serialization = pytest.importorskip("rclpy.serialization")

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from kick_ros.nodes.messages import joint_state_msg, wrench_msg  # noqa: E402
from kick_ros.nodes.state_cdr import joint_state_bytes, wrench_bytes  # noqa: E402

serialize, deserialize = rclpy_serialization.serialize_message, \
    rclpy_serialization.deserialize_message


def _cases(n=200, seed=3):
    rng = random.Random(seed)
    edge = [0, 1, 10**9 - 1, 10**9, 2**31 * 10**9 - 1]
    for i in range(n):
        ns = edge[i] if i < len(edge) else rng.randrange(0, 2**31 * 10**9)
        vals = [rng.choice([0.0, -0.0, 1e-300, -1e300, rng.uniform(-50, 50)]) for _ in range(11)]
        yield ns, vals


def test_joint_state_bytes_read_back_as_the_message():
    for ns, vals in _cases():
        theta, dtheta, tau = vals[0:3], vals[3:6], vals[6:9]
        rail, drail = vals[9], vals[10]
        expected = joint_state_msg(ns, theta, rail, dtheta, drail, tau)
        raw = joint_state_bytes(ns, theta, rail, dtheta, drail, tau)
        assert len(raw) == len(serialize(expected)), (ns, vals)
        got = deserialize(raw, JointState)
        assert got == expected, (ns, vals)
        assert list(got.name) == ["ankle", "knee", "hip", "rail"]


def test_wrench_bytes_read_back_as_the_message():
    for ns, vals in _cases(60):
        expected = wrench_msg(ns, vals[0], vals[1])
        raw = wrench_bytes(ns, vals[0], vals[1])
        assert len(raw) == len(serialize(expected)), (ns, vals)
        got = deserialize(raw, WrenchStamped)
        assert got == expected and got.header.frame_id == "wall", (ns, vals)
