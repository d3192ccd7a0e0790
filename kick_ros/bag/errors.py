"""One exception class per kind of failure of the bag tools (recording, reading, recovery).

Every message is one line that names the path, topic or value that is wrong.
"""
from __future__ import annotations

from kick_ros.core.errors import KickError

__all__ = [
    "BagError",
    "BagNotFoundError",
    "BagExistsError",
    "BagFormatError",
    "BagWriteError",
    "TopicError",
    "MessageTypeError",
    "QosError",
    "LogTimeError",
]


class BagError(KickError):
    """Base class of every error of :mod:`kick_ros.bag`."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag folder or its MCAP file does not exist."""


class BagExistsError(BagError, FileExistsError):
    """A writer was asked to create a bag where a non-empty folder already exists."""


class BagFormatError(BagError, ValueError):
    """A file is not an MCAP rosbag2 bag, or is damaged beyond what recovery can read."""


class BagWriteError(BagError, RuntimeError):
    """The writer is not open, or the operating system refused a write."""


class TopicError(BagError, ValueError):
    """A topic name is malformed, registered twice, or written before it was added."""


class MessageTypeError(BagError, ValueError):
    """A ROS type name is malformed or no message definition can be found for it."""


class QosError(BagError, ValueError):
    """A QoS profile has a wrong type or an out-of-range value."""


class LogTimeError(BagError, ValueError):
    """A message's log time is before the previous message's: a bag's messages are kept in
    log-time order (readers scan a bag without a summary in file order)."""
