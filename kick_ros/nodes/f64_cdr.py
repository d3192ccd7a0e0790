"""``std_msgs/msg/Float64MultiArray`` to and from its CDR bytes, without message objects.

The monitor's 1 kHz path takes each request raw and publishes each command as bytes: a
generated message object costs 10-40 us to build or to fill from the wire here (its
field setters check every value), the bytes about 2 us. Layout (plain CDR, XCDR1, as
rmw_fastrtps_cpp writes it): the 4-byte encapsulation header (``00 01``: little endian,
``00 00``: big endian, then two option bytes), then, aligned from the end of the header,
``layout.dim`` (count, then each dimension's label as a NUL-terminated string with its
length, size and stride), ``layout.data_offset``, and ``data`` (count, 8-byte aligned
doubles).
"""
from __future__ import annotations

import struct
from typing import Sequence

__all__ = ["CdrError", "decode", "encode", "encode_after", "layout_prefix"]

_HEADER_LE = b"\x00\x01\x00\x00"


class CdrError(ValueError):
    """The bytes are not a well-formed CDR ``Float64MultiArray``."""


def encode(values: Sequence[float], dims: Sequence[tuple[str, int, int]] = ()) -> bytes:
    """The CDR bytes of a ``Float64MultiArray`` with ``data = values``, ``layout.dim =
    dims`` (each ``(label, size, stride)``) and ``layout.data_offset = 0``."""
    n = len(values)
    if not dims:
        # dim count 0, data_offset 0, data count n: 12 bytes, then 4 of padding to align
        # the doubles at 8 from the end of the header
        return _HEADER_LE + struct.pack(f"<III4x{n}d", 0, 0, n, *values)
    return encode_after(layout_prefix(dims), values)


def layout_prefix(dims: Sequence[tuple[str, int, int]]) -> bytes:
    """The payload up to ``data``: ``layout.dim`` = ``dims`` and ``data_offset`` 0 (the
    part of :func:`encode`'s output that a fixed layout keeps; pass it to
    :func:`encode_after`)."""
    out = bytearray(struct.pack("<I", len(dims)))
    for label, size, stride in dims:
        raw = label.encode("utf-8") + b"\0"
        out += struct.pack("<I", len(raw)) + raw
        out += bytes(-len(out) % 4) + struct.pack("<II", size, stride)
    out += bytes(-len(out) % 4) + struct.pack("<I", 0)
    return bytes(out)


def encode_after(prefix: bytes, values: Sequence[float]) -> bytes:
    """:func:`encode` for a layout given as its :func:`layout_prefix`."""
    return _HEADER_LE + prefix + _data(values, len(prefix))


def _data(values: Sequence[float], at: int) -> bytes:
    pad = -(at + 4) % 8
    return struct.pack(f"<I{pad}x{len(values)}d", len(values), *values)


def decode(data: bytes) -> tuple[list[tuple[str, int, int]], int, tuple[float, ...]]:
    """``(dims, data_offset, values)`` of the CDR bytes ``data`` (``dims``: each
    dimension's ``(label, size, stride)``); :class:`CdrError` naming what is malformed."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f"not a plain CDR encapsulation (header {bytes(data[:4]).hex() or 'none'})")
    e = "<" if data[1] == 1 else ">"
    body = memoryview(data)[4:]
    if len(body) >= 12:
        n_dims, data_offset, n = struct.unpack_from(e + "III", body, 0)
        if n_dims == 0 and (n == 0 or 16 + 8 * n <= len(body)):   # no layout: the common case
            return [], data_offset, struct.unpack_from(f"{e}{n}d", body, 16) if n else ()
    pos = 0

    def u32() -> int:
        nonlocal pos
        pos += -pos % 4
        if pos + 4 > len(body):
            raise CdrError(f"truncated at byte {pos + 4} of the payload ({len(body)} bytes)")
        (v,) = struct.unpack_from(e + "I", body, pos)
        pos += 4
        return v

    n_dims = u32()
    if n_dims > len(body) // 12:
        raise CdrError(f"layout.dim count {n_dims} does not fit in {len(body)} bytes")
    dims = []
    for _ in range(n_dims):
        length = u32()
        if length < 1 or pos + length > len(body) or body[pos + length - 1] != 0:
            raise CdrError(f"layout.dim label of {length} bytes malformed or truncated")
        try:
            label = bytes(body[pos:pos + length - 1]).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CdrError(f"layout.dim label is not UTF-8: {exc.reason}") from None
        pos += length
        dims.append((label, u32(), u32()))
    data_offset = u32()
    n = u32()
    if n == 0:                     # no doubles, no alignment padding before them
        return dims, data_offset, ()
    pos += -pos % 8
    if pos + 8 * n > len(body):
        raise CdrError(f"data count {n} does not fit in the {len(body) - pos} bytes left")
    values = struct.unpack_from(f"{e}{n}d", body, pos)
    return dims, data_offset, values
