"""Taking messages directly from a subscription, outside any executor.

A subscription on a private node that no executor spins (:func:`private_node`) is read by
a thread of its owner with :func:`take` (rcl's take, a few microseconds a message here)
instead of one executor callback per message (tens of microseconds, and behind every other
callback of the node). The bag recorder and the monitor's request intake both work so.
"""
from __future__ import annotations

import struct
from typing import Any

from rclpy.node import Node

__all__ = ["clock_ns", "never_called", "private_node", "take"]


def private_node(owner: Node, suffix: str) -> Node:
    """A node named ``<owner>_<suffix>`` in ``owner``'s context, without parameter services
    or rosout: a home for subscriptions taken from directly."""
    return Node(f"{owner.get_name()}_{suffix}", context=owner.context,
                start_parameter_services=False, enable_rosout=False)


def take(sub: Any, *, raw: bool) -> tuple[Any, dict] | None:
    """The next message of ``sub`` and its message info (``source_timestamp``,
    ``received_timestamp`` in ns, ``publication_sequence_number``), or None if none waits;
    ``raw``: the CDR bytes instead of a message object."""
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, raw)


def never_called(*_: Any) -> None:  # pragma: no cover  (no executor spins a private node)
    """The callback of an entity taken from directly."""
    raise AssertionError("this entity is taken from directly, never spun")


def clock_ns(data: bytes) -> int | None:
    """The time in a CDR-serialised rosgraph_msgs/Clock, ns (None if it is not one)."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec
