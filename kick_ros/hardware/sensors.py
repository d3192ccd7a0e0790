"""The rail encoder and the toe force sensor as CAN devices (kick_ros's frame format).

Neither has a standard CAN protocol: these are the frames the emulated rig sends and the
bridge reads when ``rail_source`` / ``toe_force_source`` is ``can``; a lab whose devices
speak another format converts here (one function each way) or publishes them on a topic
instead (the bridge's ``topic`` sources). Both are 8-byte frames on the sensor's own id,
two big-endian signed 32-bit integers, sent by the device at its own rate:

* rail encoder: torso height y4 in um, its rate in um/s (1 um resolution, +-2147 m);
* toe force sensor: the force on the toe ``(f_x, f_y)`` in mN in the sensor's frame
  (1 mN resolution, +-2.1 MN; the paper's impact peaks near 12 kN). In the ``wall`` frame
  that is ``(f_T, f_N)``.
"""
from __future__ import annotations

import struct

from ..core.errors import FrameError

__all__ = ["RAIL_UNIT_M", "FORCE_UNIT_N", "decode_rail", "decode_toe_force", "encode_rail",
           "encode_toe_force"]

RAIL_UNIT_M = 1e-6
FORCE_UNIT_N = 1e-3
_FMT = ">ii"
_LO, _HI = -(1 << 31), (1 << 31) - 1


def _int32(x: float, unit: float) -> int:
    return min(max(int(round(x / unit)), _LO), _HI)


def _unpack(data: bytes | bytearray, what: str) -> tuple[int, int]:
    if len(data) != 8:
        raise FrameError(f"{what}: {len(data)} bytes, expected 8")
    return struct.unpack(_FMT, bytes(data))


def encode_rail(y_m: float, dy_mps: float) -> bytes:
    """The rail encoder's frame for height ``y_m`` (m) and rate ``dy_mps`` (m/s)."""
    return struct.pack(_FMT, _int32(y_m, RAIL_UNIT_M), _int32(dy_mps, RAIL_UNIT_M))


def decode_rail(data: bytes | bytearray) -> tuple[float, float]:
    """``(y4 in m, dy4/dt in m/s)``; FrameError unless 8 bytes."""
    y, dy = _unpack(data, "rail encoder")
    return y * RAIL_UNIT_M, dy * RAIL_UNIT_M


def encode_toe_force(fx_n: float, fy_n: float) -> bytes:
    """The force sensor's frame for ``(fx, fy)`` in N (sensor frame)."""
    return struct.pack(_FMT, _int32(fx_n, FORCE_UNIT_N), _int32(fy_n, FORCE_UNIT_N))


def decode_toe_force(data: bytes | bytearray) -> tuple[float, float]:
    """``(fx, fy)`` in N in the sensor's frame; FrameError unless 8 bytes."""
    fx, fy = _unpack(data, "toe force sensor")
    return fx * FORCE_UNIT_N, fy * FORCE_UNIT_N
