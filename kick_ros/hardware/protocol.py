"""The MIT-mode CAN protocol of mini-cheetah motor drivers and CubeMars AK actuators.

Frames (standard 11-bit ids, classic CAN):

* **special frames** to the motor's id, 8 bytes ``FF FF FF FF FF FF FF xx``: ``FC`` enter
  motor mode, ``FD`` exit motor mode, ``FE`` set the current position as zero. The motor
  answers each with a status reply.
* **command** to the motor's id, 8 bytes: position 16 bit, velocity 12, kp 12, kd 12,
  feed-forward torque 12, most significant bits first::

      byte 0: p[15-8]            byte 4: kp[7-0]
      byte 1: p[7-0]             byte 5: kd[11-4]
      byte 2: v[11-4]            byte 6: kd[3-0] t[11-8]
      byte 3: v[3-0] kp[11-8]    byte 7: t[7-0]

  The driver applies ``kp (p_des - p) + kd (v_des - v) + t_ff`` (clamped to its torque
  range); kick_ros sends kp = kd = 0: pure torque.
* **reply** (to the master's id, 0 on the AK series), 6 bytes: motor id, position 16,
  velocity 12, torque 12::

      byte 0: motor id           byte 3: v[11-4]
      byte 1: p[15-8]            byte 4: v[3-0] t[11-8]
      byte 2: p[7-0]             byte 5: t[7-0]

Each quantity maps linearly from its range ``[x_min, x_max]`` onto ``0 .. 2^bits - 1``,
truncating (the firmware's ``float_to_uint``: ``int((x - x_min) (2^bits - 1) / span)``);
decoding is ``x_min + code span / (2^bits - 1)``. Position, velocity and torque ranges are
symmetric (``[-p_max, p_max]``...), kp ``[0, kp_max]``, kd ``[0, kd_max]``. One
consequence: with 2^bits - 1 steps over a symmetric range, **zero is not a code**; a
torque of 0 N m encodes to code 2047, which decodes to ``-t_max / 4095`` (-2.9 mN m at
t_max 12 N m).

Sources: B. Katz, mini-cheetah motor controller firmware, ``CAN_com.cpp`` (the packet
comments ``/// CAN Command Packet Structure ///`` and ``/// CAN Reply Packet Structure
///``) and ``math_ops.cpp`` (``float_to_uint`` / ``uint_to_float``),
https://os.mbed.com/users/benkatz/code/HKC_MiniCheetah/; the same layout in the CubeMars
AK series manual (MIT mode, "Servo mode / MIT mode control") and in the DFKI driver
``mini-cheetah-tmotor-python-can`` (``canmotorlib.py``: ``decode_motor_status``,
enable ``...FC``, disable ``...FD``, set zero ``...FE``). Units: rad, rad/s, N m at the
motor's shaft as the driver reports it.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from ..core.errors import FrameError

__all__ = [
    "COMMAND_LENGTH", "ENTER_MOTOR_MODE", "EXIT_MOTOR_MODE", "REPLY_LENGTH", "SET_ZERO",
    "Command", "MotorRanges", "Reply", "Special", "decode_command", "decode_reply",
    "encode_command", "encode_reply", "encode_torque_command", "float_to_uint", "special_frame", "uint_to_float",
]

COMMAND_LENGTH = 8
REPLY_LENGTH = 6
_SPECIAL_PREFIX = b"\xff" * 7


class Special(bytes, Enum):
    """The three special frames (8 bytes each)."""

    ENTER = _SPECIAL_PREFIX + b"\xfc"
    EXIT = _SPECIAL_PREFIX + b"\xfd"
    ZERO = _SPECIAL_PREFIX + b"\xfe"


_SPECIALS = {s.value: s for s in Special}  # a lookup: Special(x) raises for every command
ENTER_MOTOR_MODE = Special.ENTER.value
EXIT_MOTOR_MODE = Special.EXIT.value
SET_ZERO = Special.ZERO.value


@dataclass(frozen=True)
class MotorRanges:
    """The ranges a driver maps its fields over (firmware constants P_MAX, V_MAX...).

    Attributes:
        p_max: position range [-p_max, p_max], rad.
        v_max: velocity range [-v_max, v_max], rad/s.
        t_max: torque range [-t_max, t_max], N m.
        kp_max: kp range [0, kp_max], N m/rad.
        kd_max: kd range [0, kd_max], N m s/rad.
    """

    p_max: float = 12.5
    v_max: float = 250.0
    t_max: float = 12.0
    kp_max: float = 500.0
    kd_max: float = 5.0

    def torque_step(self) -> float:
        """One torque code, N m."""
        return 2.0 * self.t_max / 4095.0


@dataclass(frozen=True)
class Command:
    """A decoded command (what the driver applies)."""

    p_des: float
    v_des: float
    kp: float
    kd: float
    t_ff: float

    def torque(self, p: float, v: float, t_max: float) -> float:
        """The driver's torque at motor position ``p`` and velocity ``v``, N m."""
        tau = self.kp * (self.p_des - p) + self.kd * (self.v_des - v) + self.t_ff
        return min(max(tau, -t_max), t_max)


@dataclass(frozen=True)
class Reply:
    """A decoded status reply."""

    motor_id: int
    position: float
    velocity: float
    torque: float
    #: a raw field sat at 0 or at its largest code: the value is at (or past) a range edge
    saturated: bool = False


def float_to_uint(x: float, x_min: float, x_max: float, bits: int) -> int:
    """``x`` clamped to ``[x_min, x_max]`` and mapped onto ``0 .. 2^bits - 1`` (truncated)."""
    top = (1 << bits) - 1
    x = min(max(float(x), x_min), x_max)
    return min(top, max(0, int((x - x_min) * top / (x_max - x_min))))


def uint_to_float(code: int, x_min: float, x_max: float, bits: int) -> float:
    """The value of ``code`` on ``[x_min, x_max]`` with ``bits`` bits."""
    return x_min + int(code) * (x_max - x_min) / ((1 << bits) - 1)


def encode_command(*, p_des: float, v_des: float, kp: float, kd: float, t_ff: float,
                   ranges: MotorRanges) -> bytes:
    """The 8-byte command; each value is clamped to its range first."""
    r = ranges
    p = float_to_uint(p_des, -r.p_max, r.p_max, 16)
    v = float_to_uint(v_des, -r.v_max, r.v_max, 12)
    kp_i = float_to_uint(kp, 0.0, r.kp_max, 12)
    kd_i = float_to_uint(kd, 0.0, r.kd_max, 12)
    t = float_to_uint(t_ff, -r.t_max, r.t_max, 12)
    return bytes((p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp_i >> 8), kp_i & 0xFF,
                  kd_i >> 4, ((kd_i & 0xF) << 4) | (t >> 8), t & 0xFF))


def encode_torque_command(t_ff: float, ranges: MotorRanges) -> bytes:
    """:func:`encode_command` of a pure-torque command (``p_des = v_des = kp = kd = 0``),
    the same bytes: only the torque field is computed each time."""
    head = _TORQUE_HEADS.get(ranges)
    if head is None:
        zero = encode_command(p_des=0.0, v_des=0.0, kp=0.0, kd=0.0, t_ff=0.0, ranges=ranges)
        head = _TORQUE_HEADS[ranges] = (zero[:6], zero[6] & 0xF0)
    t = float_to_uint(t_ff, -ranges.t_max, ranges.t_max, 12)
    return head[0] + bytes((head[1] | (t >> 8), t & 0xFF))


_TORQUE_HEADS: dict[MotorRanges, tuple[bytes, int]] = {}


def _check(data: bytes | bytearray, length: int, what: str) -> bytes:
    data = bytes(data)
    if len(data) != length:
        raise FrameError(f"{what}: {len(data)} bytes, expected {length}")
    return data


def decode_command(data: bytes | bytearray, ranges: MotorRanges) -> Command:
    """A command frame's fields (the motor's side); FrameError unless 8 bytes and not a
    special frame."""
    d = _check(data, COMMAND_LENGTH, "command")
    if d[:7] == _SPECIAL_PREFIX and d[7] in (0xFC, 0xFD, 0xFE):
        raise FrameError("command: a special frame, not a command")
    r = ranges
    p = (d[0] << 8) | d[1]
    v = (d[2] << 4) | (d[3] >> 4)
    kp = ((d[3] & 0xF) << 8) | d[4]
    kd = (d[5] << 4) | (d[6] >> 4)
    t = ((d[6] & 0xF) << 8) | d[7]
    return Command(p_des=uint_to_float(p, -r.p_max, r.p_max, 16),
                   v_des=uint_to_float(v, -r.v_max, r.v_max, 12),
                   kp=uint_to_float(kp, 0.0, r.kp_max, 12),
                   kd=uint_to_float(kd, 0.0, r.kd_max, 12),
                   t_ff=uint_to_float(t, -r.t_max, r.t_max, 12))


def encode_reply(motor_id: int, *, position: float, velocity: float, torque: float,
                 ranges: MotorRanges) -> bytes:
    """The 6-byte status reply (the motor's side); values clamped to their ranges."""
    r = ranges
    p = float_to_uint(position, -r.p_max, r.p_max, 16)
    v = float_to_uint(velocity, -r.v_max, r.v_max, 12)
    t = float_to_uint(torque, -r.t_max, r.t_max, 12)
    return bytes((int(motor_id) & 0xFF, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8),
                  t & 0xFF))


def decode_reply(data: bytes | bytearray, ranges: MotorRanges) -> Reply:
    """A status reply's fields; FrameError unless 6 bytes."""
    d = _check(data, REPLY_LENGTH, "reply")
    r = ranges
    p = (d[1] << 8) | d[2]
    v = (d[3] << 4) | (d[4] >> 4)
    t = ((d[4] & 0xF) << 8) | d[5]
    saturated = p in (0, 0xFFFF) or v in (0, 0xFFF) or t in (0, 0xFFF)
    return Reply(motor_id=d[0], position=uint_to_float(p, -r.p_max, r.p_max, 16),
                 velocity=uint_to_float(v, -r.v_max, r.v_max, 12),
                 torque=uint_to_float(t, -r.t_max, r.t_max, 12), saturated=saturated)


def special_frame(data: bytes | bytearray) -> Special | None:
    """Which special frame ``data`` is, None for anything else."""
    return _SPECIALS.get(bytes(data))
