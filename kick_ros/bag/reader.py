"""Reading bags back: raw CDR or deserialised messages, in log-time order, via rosbags.

Used by playback and by plots. Messages are deserialised by rosbags' ``AnyReader`` with
the types defined by the bag's own schemas, so they are rosbags dataclasses (fields as
in the ``.msg``), not rclpy objects; to republish, use :func:`read_bag_raw` and publish
the bytes with an rclpy ``publish`` of a serialized message.

rclpy's ``serialize_message`` (Fast DDS's size estimate) can return a few bytes beyond
the end of the CDR data (seen for ``trajectory_msgs/JointTrajectory``); rosbags rejects
such buffers as a "size mismatch", so :func:`deserialize` decodes the message and
ignores trailing bytes, as the ROS 2 deserialisers do.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, Optional

from .errors import BagFormatError, BagNotFoundError
from .locate import locate_bag
from .scan import check_header

__all__ = ["BagMessage", "RawBagMessage", "read_bag", "read_bag_raw", "count_messages",
           "deserialize"]


@dataclass(frozen=True)
class BagMessage:
    """One message: topic, ROS type, log (receive) time in ns, deserialised message."""

    topic: str
    msgtype: str
    timestamp_ns: int
    message: Any

    def __iter__(self) -> Iterator[Any]:  # lets callers unpack (topic, type, t, msg)
        return iter((self.topic, self.msgtype, self.timestamp_ns, self.message))


@dataclass(frozen=True)
class RawBagMessage:
    """One message as stored: topic, ROS type, log time in ns, raw CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes

    def __iter__(self) -> Iterator[Any]:
        return iter((self.topic, self.msgtype, self.timestamp_ns, self.data))


def deserialize(typestore: Any, raw: bytes | memoryview, msgtype: str) -> Any:
    """Decode CDR ``raw`` of ``msgtype`` with a rosbags typestore, ignoring trailing bytes."""
    from rosbags.serde import SerdeError
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise
    msgdef = typestore.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    message, _ = func(memoryview(raw)[4:], 0, msgdef.cls, typestore)
    return message


def _open_reader(path: str | os.PathLike[str]) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    loc = locate_bag(path)
    check_header(loc.mcap_path)
    target = loc.folder if (loc.given.is_dir() and loc.metadata_path.is_file()) else \
        loc.mcap_path
    reader = AnyReader([Path(target)], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError/AnyReaderError/others
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BagFormatError(f"{target}: cannot read bag ({text}); if it was cut off by a "
                             "crash, run `kick bag recover`") from None
    return reader


def _iterate(path: str | os.PathLike[str], topics: Optional[Iterable[str]],
             decode: bool) -> Iterator[Any]:
    reader = _open_reader(path)
    try:
        wanted = None if topics is None else set(topics)
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None:
            missing = wanted - {c.topic for c in reader.connections}
            if missing:
                raise BagNotFoundError(f"{path}: topics not in bag: {sorted(missing)}")
        if not conns:
            return
        for conn, timestamp, raw in reader.messages(connections=conns):
            if decode:
                yield BagMessage(conn.topic, conn.msgtype, timestamp,
                                 deserialize(reader.typestore, raw, conn.msgtype))
            else:
                yield RawBagMessage(conn.topic, conn.msgtype, timestamp, bytes(raw))
    except (BagFormatError, BagNotFoundError):
        raise
    except Exception as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BagFormatError(f"{path}: cannot read messages ({text})") from None
    finally:
        reader.close()


def read_bag(path: str | os.PathLike[str], *,
             topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
    """Yield ``(topic, msgtype, timestamp_ns, message)`` in log-time order.

    Args:
        path: bag folder or ``.mcap`` file.
        topics: only these topics (all if None); unknown names raise BagNotFoundError.
    """
    return _iterate(path, topics, decode=True)


def read_bag_raw(path: str | os.PathLike[str], *,
                 topics: Optional[Iterable[str]] = None) -> Iterator[RawBagMessage]:
    """Yield ``(topic, msgtype, timestamp_ns, cdr_bytes)`` in log-time order."""
    return _iterate(path, topics, decode=False)


def count_messages(path: str | os.PathLike[str]) -> Dict[str, int]:
    """Messages per topic, read from the bag's index (every topic, zeros included)."""
    reader = _open_reader(path)
    try:
        counts: Dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        return counts
    finally:
        reader.close()
