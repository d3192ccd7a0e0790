"""rosbag2-compatible MCAP bags: crash-safe writer, reader helpers, info and recovery.

* :class:`BagWriter` records raw CDR messages to ``NAME/NAME_0.mcap`` + ``metadata.yaml``
  (rosbag2 metadata version 9, as Jazzy writes; see :mod:`kick_ros.bag.metadata`).
* :func:`read_bag`, :func:`read_bag_raw`, :func:`count_messages` read bags via rosbags.
* :func:`bag_info` / :func:`format_info` and :func:`recover_bag` back ``kick bag info``
  and ``kick bag recover``.

Imports no rclpy; QoS profiles of rclpy are accepted by duck typing.
"""
from .errors import (
    BagError,
    BagExistsError,
    BagFormatError,
    BagNotFoundError,
    BagWriteError,
    LogTimeError,
    MessageTypeError,
    QosError,
    TopicError,
)
from .info import BagInfo, TopicInfo, bag_info, format_info
from .offered_qos import QosProfile
from .reader import BagMessage, RawBagMessage, count_messages, read_bag, read_bag_raw
from .recover import RecoverReport, recover_bag
from .writer import DEFAULT_FLUSH_PERIOD_S, BagWriter

__all__ = [
    "BagWriter", "DEFAULT_FLUSH_PERIOD_S", "QosProfile",
    "read_bag", "read_bag_raw", "count_messages", "BagMessage", "RawBagMessage",
    "bag_info", "format_info", "BagInfo", "TopicInfo", "recover_bag", "RecoverReport",
    "BagError", "BagExistsError", "BagFormatError", "BagNotFoundError", "BagWriteError",
    "LogTimeError", "MessageTypeError", "QosError", "TopicError",
]
