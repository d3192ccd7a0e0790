"""``kick bag info``: what a bag holds, printed like ``ros2 bag info``.

The numbers come from the MCAP file itself: its summary (Statistics record) when the
file is complete, otherwise a linear scan of its readable prefix, in which case the
report says that ``kick bag recover`` would complete the file. It also says when
``metadata.yaml`` disagrees with the file (as after a crash).
"""
from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional

from mcap.exceptions import McapError
from mcap.reader import make_reader

from .errors import BagError, BagFormatError
from .locate import locate_bag
from .metadata import read_metadata_yaml
from .recover import summary_from_scan
from .scan import scan_mcap

__all__ = ["TopicInfo", "BagInfo", "bag_info", "format_info"]


@dataclass(frozen=True)
class TopicInfo:
    """One topic: name, ROS type, message count, serialisation format, QoS profiles."""

    name: str
    type: str
    count: int
    serialization_format: str
    qos_profiles: int


@dataclass
class BagInfo:
    """Summary of a bag (sizes in bytes, times in ns).

    Attributes:
        mcap_path: the storage file.
        size_bytes: its size.
        ros_distro: as recorded (``""`` if unknown).
        metadata_version: rosbag2 metadata version (0 if unknown).
        message_count: messages in the file.
        start_ns: first log time (0 without messages).
        end_ns: last log time.
        topics: per-topic information, in channel order.
        complete: the file has a summary (closed cleanly or recovered).
        notes: one-line remarks (incomplete file, stale metadata.yaml).
    """

    mcap_path: Path
    size_bytes: int
    ros_distro: str
    metadata_version: int
    message_count: int
    start_ns: int
    end_ns: int
    topics: List[TopicInfo]
    complete: bool
    notes: List[str] = field(default_factory=list)

    @property
    def duration_ns(self) -> int:
        """Last minus first log time in ns."""
        return self.end_ns - self.start_ns if self.message_count else 0


def _from_summary(path: Path) -> Optional[BagInfo]:
    import yaml
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            header = reader.get_header()
            summary = reader.get_summary()
            if summary is None or summary.statistics is None or header.profile != "ros2":
                return None
            stats = summary.statistics
            distro, version = "", 0
            for meta in reader.iter_metadata():
                if meta.name == "rosbag2" and "serialized_metadata" in meta.metadata:
                    doc = yaml.safe_load(meta.metadata["serialized_metadata"]) or {}
                    distro = str(doc.get("ros_distro", "") or "")
                    version = int(doc.get("version", 0) or 0)
    except (McapError, OSError, ValueError, KeyError, yaml.YAMLError, EOFError):
        return None
    except Exception:  # the mcap reader raises assorted errors on damaged files
        return None
    topics = []
    for cid in sorted(summary.channels):
        ch = summary.channels[cid]
        schema = summary.schemas.get(ch.schema_id)
        qos_text = ch.metadata.get("offered_qos_profiles", "")
        topics.append(TopicInfo(
            name=ch.topic, type=schema.name if schema else "",
            count=stats.channel_message_counts.get(cid, 0),
            serialization_format=ch.message_encoding,
            qos_profiles=qos_text.count("history:")))
    return BagInfo(mcap_path=path, size_bytes=path.stat().st_size, ros_distro=distro,
                   metadata_version=version, message_count=stats.message_count,
                   start_ns=stats.message_start_time if stats.message_count else 0,
                   end_ns=stats.message_end_time if stats.message_count else 0,
                   topics=topics, complete=True)


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Inspect the bag at ``path`` (folder or ``.mcap`` file).

    Raises:
        BagNotFoundError: nothing there; BagFormatError: not an MCAP rosbag2 bag.
    """
    loc = locate_bag(path)
    info = _from_summary(loc.mcap_path)
    if info is None:
        scan = scan_mcap(loc.mcap_path)
        summary = summary_from_scan(scan, file_name=loc.mcap_path.name)
        st = scan.state
        info = BagInfo(
            mcap_path=loc.mcap_path, size_bytes=scan.file_size, ros_distro=summary.ros_distro
            if scan.metadata else "", metadata_version=summary.version if scan.metadata else 0,
            message_count=st.message_count, start_ns=st.start_time if st.message_count else 0,
            end_ns=st.end_time if st.message_count else 0,
            topics=[TopicInfo(name=t.name, type=t.type, count=t.message_count,
                              serialization_format=t.serialization_format,
                              qos_profiles=len(t.offered_qos)) for t in summary.topics],
            complete=False)
        if scan.clean_end:
            info.notes.append("file has no summary (recording did not close); readable as is, "
                              "`kick bag recover` adds the summary")
        else:
            extra = f" plus {scan.salvage.count} salvageable" if scan.salvage.count else ""
            info.notes.append(f"file is cut off ({scan.problem}); counted the readable prefix"
                              f"{extra}; run `kick bag recover` to make it readable")
    if loc.folder == loc.given or loc.metadata_path.is_file():
        try:
            meta = read_metadata_yaml(loc.folder)
            counts = {t.name: t.message_count for t in meta.topics}
            mine = {t.name: t.count for t in info.topics}
            if counts != mine or meta.message_count != info.message_count:
                info.notes.append(f"metadata.yaml is out of date ({meta.message_count} messages "
                                  f"listed, {info.message_count} in the file); `kick bag "
                                  "recover` rewrites it")
        except BagFormatError as exc:
            info.notes.append(f"metadata.yaml unusable: {exc}")
        except BagError:
            pass
    return info


def _fmt_time(ns: int) -> str:
    stamp = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.timezone.utc)
    return f"{stamp:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} UTC ({ns // 10**9}." \
           f"{ns % 10**9:09d})"


def _fmt_size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} B" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"  # pragma: no cover


def format_info(info: BagInfo) -> str:
    """The ``ros2 bag info``-style text of ``info``."""
    width = 19
    lines = [
        f"{'Files:':{width}}{info.mcap_path.name}",
        f"{'Bag size:':{width}}{_fmt_size(info.size_bytes)}",
        f"{'Storage id:':{width}}mcap",
        f"{'ROS Distro:':{width}}{info.ros_distro or 'unknown'}",
        f"{'Duration:':{width}}{info.duration_ns / 1e9:.9f}s",
        f"{'Start:':{width}}{_fmt_time(info.start_ns)}",
        f"{'End:':{width}}{_fmt_time(info.end_ns)}",
        f"{'Messages:':{width}}{info.message_count}",
    ]
    label = "Topic information:"
    if not info.topics:
        lines.append(f"{label:{width}}(none)")
    for i, t in enumerate(info.topics):
        lines.append(f"{label if i == 0 else '':{width}}Topic: {t.name} | Type: {t.type} | "
                     f"Count: {t.count} | Serialization Format: {t.serialization_format}")
    for note in info.notes:
        lines.append(f"{'Note:':{width}}{note}")
    return "\n".join(lines)
