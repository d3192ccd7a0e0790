"""The actuator side's 1 kHz state messages as CDR bytes, without message objects.

``/joint_states`` (``sensor_msgs/JointState``: the contract's four joints) and
``/toe_force/wrench`` (``geometry_msgs/WrenchStamped`` in the wall frame) go out once a
control period from the motor bridge. A generated message object costs tens of
microseconds to build and convert here (its setters check every value); these layouts are
fixed but for the stamp and the numbers, so each is one ``struct.pack`` of a precomputed
format (plain CDR, XCDR1, little endian, as rmw_fastrtps_cpp writes it: see
:mod:`kick_ros.nodes.f64_cdr`). Publish the bytes with ``Publisher.publish``; subscribers
see the ordinary messages. test/test_state_cdr.py checks them against rclpy's serialiser.
"""
from __future__ import annotations

import struct
from typing import Sequence

from ..contract import STATE_JOINTS, WALL_FRAME

__all__ = ["joint_state_bytes", "wrench_bytes"]

_HEADER_LE = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


class _Layout:
    """A payload's format built field by field, alignment counted from the payload's start."""

    def __init__(self) -> None:
        self.fmt, self.at = "<", 0
        self.fixed: list[bytes] = []

    def _pad(self, align: int) -> str:
        pad = -self.at % align
        self.at += pad
        return f"{pad}x" if pad else ""

    def number(self, code: str, size: int) -> None:
        self.fmt += self._pad(size) + code
        self.at += size

    def constant(self, raw: bytes) -> None:
        """Bytes that never change (strings, counts), as one ``s`` field."""
        self.fmt += f"{len(raw)}s"
        self.fixed.append(raw)
        self.at += len(raw)

    def string(self, text: str) -> bytes:
        pad = bytes(-self.at % 4)
        raw = text.encode("utf-8") + b"\0"
        return pad + struct.pack("<I", len(raw)) + raw

    def fixed_strings(self, *texts: str, count: bool = False) -> None:
        out = bytearray()
        if count:
            pad = bytes(-self.at % 4)
            out += pad + struct.pack("<I", len(texts))
            self.at += len(pad) + 4
        for text in texts:
            piece = self.string(text)
            out += piece
            self.at += len(piece)
        self.at -= len(out)
        self.constant(bytes(out))

    def doubles(self, n: int, *, counted: bool) -> None:
        if counted:
            self.number("I", 4)
        self.fmt += self._pad(8) + f"{n}d"
        self.at += 8 * n


def _joint_state_layout(names: Sequence[str]) -> tuple[struct.Struct, tuple[bytes, ...]]:
    lay = _Layout()
    lay.number("i", 4)  # header.stamp.sec
    lay.number("I", 4)  # header.stamp.nanosec
    lay.fixed_strings("")  # header.frame_id
    lay.fixed_strings(*names, count=True)
    for _ in range(3):  # position, velocity, effort
        lay.doubles(len(names), counted=True)
    return struct.Struct(lay.fmt), tuple(lay.fixed)


def _wrench_layout(frame_id: str) -> tuple[struct.Struct, tuple[bytes, ...]]:
    lay = _Layout()
    lay.number("i", 4)
    lay.number("I", 4)
    lay.fixed_strings(frame_id)
    lay.doubles(6, counted=False)  # force x y z, torque x y z
    return struct.Struct(lay.fmt), tuple(lay.fixed)


_JS, _JS_FIXED = _joint_state_layout(STATE_JOINTS)
_N = len(STATE_JOINTS)
_WRENCH, _WRENCH_FIXED = _wrench_layout(WALL_FRAME)


def joint_state_bytes(ns: int, theta: Sequence[float], rail: float, dtheta: Sequence[float],
                      drail: float, tau: Sequence[float]) -> bytes:
    """The CDR bytes of :func:`kick_ros.nodes.messages.joint_state_msg`'s message: stamp
    ``ns`` (ns, >= 0), names ankle, knee, hip, rail, angles (rad) and y4 (m), their rates,
    efforts = the applied torques (N m) and 0 for the rail."""
    ns = int(ns)
    return _HEADER_LE + _JS.pack(
        ns // _NS, ns % _NS, *_JS_FIXED,
        _N, float(theta[0]), float(theta[1]), float(theta[2]), float(rail),
        _N, float(dtheta[0]), float(dtheta[1]), float(dtheta[2]), float(drail),
        _N, float(tau[0]), float(tau[1]), float(tau[2]), 0.0)


def wrench_bytes(ns: int, f_t: float, f_n: float) -> bytes:
    """The CDR bytes of :func:`kick_ros.nodes.messages.wrench_msg`'s message (frame wall,
    force.x = f_T, force.y = f_N in N, no moment)."""
    ns = int(ns)
    return _HEADER_LE + _WRENCH.pack(ns // _NS, ns % _NS, *_WRENCH_FIXED,
                                     float(f_t), float(f_n), 0.0, 0.0, 0.0, 0.0)
