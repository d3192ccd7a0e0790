"""kick_ros.nodes.f64_cdr against rclpy's own CDR (de)serialiser: every length, layout and
byte order decodes to the same values, and what it encodes rclpy reads back exactly
(bytes are not compared: rclpy leaves alignment padding uninitialised)."""
from __future__ import annotations

import math
import random
import struct

import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout  # noqa: E402

from kick_ros.nodes.f64_cdr import CdrError, decode, encode, encode_after, layout_prefix  # noqa: E402

LAYOUTS = [[], [("joints", 3, 3)], [("a", 2, 6), ("", 3, 3)], [("budget_used,left", 4, 4)],
           [("é", 1, 0), ("xy", 0, 0), ("abc", 7, 1)]]


def _message(values, dims, offset=0):
    return Float64MultiArray(layout=MultiArrayLayout(dim=[
        MultiArrayDimension(label=label, size=size, stride=stride)
        for label, size, stride in dims], data_offset=offset), data=list(values))


@pytest.mark.parametrize("dims", LAYOUTS)
@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 7, 64])
def test_decode_reads_what_rclpy_writes(dims, n):
    rng = random.Random(n)
    values = [rng.uniform(-1e3, 1e3) for _ in range(n)]
    if n:
        values[0] = rng.choice([math.inf, -0.0, 5e-324])
    got = decode(serialize_message(_message(values, dims, offset=n % 3)))
    assert got == (dims, n % 3, tuple(values))


@pytest.mark.parametrize("dims", LAYOUTS)
@pytest.mark.parametrize("n", [0, 1, 3, 5])
def test_rclpy_reads_what_encode_writes(dims, n):
    values = [0.1 * k - 0.25 for k in range(n)]
    for data in (encode(values, dims), encode_after(layout_prefix(dims), values)):
        msg = deserialize_message(data, Float64MultiArray)
        assert list(msg.data) == values and msg.layout.data_offset == 0
        assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == dims
        assert len(data) == len(serialize_message(msg))
        assert decode(data) == (dims, 0, tuple(values))


def test_big_endian_decodes():
    values = (1.5, -2.0, 3.25)
    # one dim: count, label length (with its NUL), label, pad to 4, size, stride;
    # data_offset; data count, pad to 8, the doubles
    body = struct.pack(">I", 1) + struct.pack(">I", 3) + b"ab\0" + b"\0" + \
        struct.pack(">III", 3, 3, 0) + struct.pack(">I", 3) + b"\0" * 4 + struct.pack(">3d", *values)
    assert decode(b"\x00\x00\x00\x00" + body) == ([("ab", 3, 3)], 0, values)


@pytest.mark.parametrize("data, what", [
    (b"", "header"),
    (b"\x01\x01\x00\x00" + bytes(16), "header"),
    (b"\x00\x01\x00\x00" + struct.pack("<I", 5), "count 5 does not fit"),
    (b"\x00\x01\x00\x00" + struct.pack("<II", 1, 2) + b"a\0" + bytes(10), "truncated"),
    (b"\x00\x01\x00\x00" + struct.pack("<III4x", 0, 0, 9) + bytes(16), "data count 9"),
    (b"\x00\x01\x00\x00" + struct.pack("<II", 1, 40) + b"abc" + bytes(20), "label"),
    (b"\x00\x01\x00\x00" + struct.pack("<II", 1, 3) + b"abc" + bytes(13), "label"),
    (b"\x00\x01\x00\x00" + struct.pack("<I", 10**6) + bytes(8), "count"),
])
def test_malformed_bytes_say_what(data, what):
    with pytest.raises(CdrError, match=what):
        decode(data)
