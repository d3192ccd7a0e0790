"""``kick bag recover``: make a bag cut off by a crash complete again.

The MCAP file is scanned (:mod:`kick_ros.bag.scan`) for its readable prefix: every
complete, valid record from the start up to the first cut-off or corrupt byte. Recovery
then, in place and without touching the prefix,

1. cuts the file at the end of the prefix (only bytes that no reader could use go),
2. writes fresh MessageIndex records for the last chunk if its indexes were cut,
3. re-packs the complete messages of a cut-off uncompressed chunk into a new chunk,
4. appends a ``rosbag2`` Metadata record, DataEnd, the summary (schemas, channels,
   statistics, chunk and metadata indexes, summary offsets), the footer and magic,
5. rewrites ``metadata.yaml`` with the topics, exact counts, start and duration.

A bag that is already complete (summary present and ``metadata.yaml`` consistent) is
left as it is. A bag still held by a running writer (advisory lock) is refused.
Recovery is itself crash-safe: killed half-way, it can simply be run again.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List

from mcap.opcode import Opcode

from .errors import BagError, BagWriteError
from .locate import locate_bag
from .mcapfile import closing_bytes
from .metadata import (
    BagSummary,
    TopicRecord,
    read_metadata_yaml,
    serialized_metadata,
    write_metadata_yaml,
)
from .offered_qos import parse_qos
from .scan import ScanResult, scan_mcap
from .writer import default_ros_distro, lock_file

__all__ = ["RecoverReport", "recover_bag", "summary_from_scan"]


@dataclass
class RecoverReport:
    """What recovery did (sizes in bytes, times in ns).

    Attributes:
        mcap_path: the file examined.
        status: ``complete`` (nothing to do) or ``recovered``.
        problem: why the file was incomplete ("" if it was not).
        message_count: messages in the bag afterwards.
        salvaged: of those, messages re-packed from a cut-off chunk.
        bytes_dropped: bytes cut from the end (unreadable remains).
        counts: messages per topic afterwards.
        duration_ns: last minus first log time.
        changes: one line per kind of repair, ``kind: what`` (empty if ``complete``).
    """

    mcap_path: Path
    status: str
    problem: str
    message_count: int
    salvaged: int
    bytes_dropped: int
    counts: Dict[str, int] = field(default_factory=dict)
    duration_ns: int = 0
    changes: List[str] = field(default_factory=list)


def summary_from_scan(scan: ScanResult, *, file_name: str) -> BagSummary:
    """The ``metadata.yaml`` content implied by a scanned file."""
    doc = scan.metadata or {}
    version = doc.get("version") if doc.get("version") in (8, 9) else 9
    ros_distro = str(doc.get("ros_distro") or default_ros_distro())
    custom = doc.get("custom_data") or {}
    st = scan.state
    topics: List[TopicRecord] = []
    for cid in sorted(st.channels):
        ch = st.channels[cid]
        schema = st.schemas.get(ch.schema_id)
        try:
            qos = parse_qos(ch.metadata.get("offered_qos_profiles"))
        except BagError:
            qos = []
        topics.append(TopicRecord(
            name=ch.topic, type=schema.name if schema else "",
            serialization_format=ch.message_encoding, offered_qos=qos,
            type_description_hash=ch.metadata.get("topic_type_hash", ""),
            message_count=st.channel_counts.get(cid, 0)))
    return BagSummary(
        version=version, file_name=file_name, topics=topics, message_count=st.message_count,
        starting_time_ns=st.start_time if st.message_count else 0,
        duration_ns=(st.end_time - st.start_time) if st.message_count else 0,
        ros_distro=ros_distro,
        custom_data={str(k): str(v) for k, v in dict(custom).items()} if isinstance(
            custom, dict) else {})


def _yaml_consistent(folder: Path, summary: BagSummary) -> bool:
    try:
        on_disk = read_metadata_yaml(folder)
    except BagError:
        return False
    mine = {t.name: (t.type, t.message_count) for t in summary.topics}
    theirs = {t.name: (t.type, t.message_count) for t in on_disk.topics}
    return (mine == theirs and on_disk.message_count == summary.message_count
            and on_disk.starting_time_ns == summary.starting_time_ns
            and on_disk.duration_ns == summary.duration_ns
            and on_disk.file_name == summary.file_name)


def _message_indexes(index: Dict[int, list], offset: int) -> tuple[bytes, Dict[int, int]]:
    parts = []
    offsets: Dict[int, int] = {}
    pos = offset
    for cid in sorted(index):
        packed = b"".join(struct.pack("<QQ", t, o) for t, o in sorted(index[cid],
                                                                      key=lambda e: e[0]))
        rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(packed), cid,
                          len(packed)) + packed
        offsets[cid] = pos
        pos += len(rec)
        parts.append(rec)
    return b"".join(parts), offsets


def recover_bag(path: str | os.PathLike[str]) -> RecoverReport:
    """Recover the bag at ``path`` (folder or ``.mcap`` file) in place; see module doc.

    Raises:
        BagNotFoundError: no bag at ``path``.
        BagFormatError: not an MCAP rosbag2 file (bad magic, header or profile).
        BagWriteError: the bag is still being written, or it cannot be rewritten.
    """
    loc = locate_bag(path)
    try:
        fd = os.open(loc.mcap_path, os.O_RDWR)
    except OSError as exc:
        raise BagWriteError(f"{loc.mcap_path}: cannot open for recovery: {exc.strerror}") \
            from None
    try:
        if not lock_file(fd):
            raise BagWriteError(f"{loc.mcap_path}: bag is still being written by a running "
                                "process")
        scan = scan_mcap(loc.mcap_path)
        st = scan.state
        summary = summary_from_scan(scan, file_name=loc.mcap_path.name)
        if scan.clean_end and scan.has_summary and _yaml_consistent(loc.folder, summary):
            return RecoverReport(mcap_path=loc.mcap_path, status="complete", problem="",
                                 message_count=st.message_count, salvaged=0, bytes_dropped=0,
                                 counts={t.name: t.message_count for t in summary.topics},
                                 duration_ns=summary.duration_ns)
        cut = scan.prefix_end
        changes: List[str] = []
        if not scan.clean_end:
            changes.append(f"cut: {scan.file_size - cut} bytes from offset {cut} that no "
                           f"reader can use ({scan.problem})")
        blob = b""
        if scan.regenerate_last_index and st.chunks:
            changes.append("message indexes: rewritten for the last chunk (theirs were cut)")
            mi, offsets = _message_indexes(scan.last_chunk_index, cut)
            last = st.chunks[-1]
            last.message_index_offsets = offsets
            last.message_index_length = len(mi)
            blob += mi
        salvaged = scan.salvage.count
        if salvaged:
            for rec in scan.salvage_records:
                blob += rec
            index = dict(scan.salvage.index)
            chunk, entry = scan.salvage.encode(offset=cut + len(blob), compression="none")
            st.chunks.append(entry)
            blob += chunk
            for cid, entries in index.items():
                for log_time, _ in entries:
                    st.count_message(cid, log_time)
            summary = summary_from_scan(scan, file_name=loc.mcap_path.name)
            changes.append(f"salvaged: {salvaged} complete messages of a cut-off chunk "
                           "re-packed into a new chunk")
        if not scan.has_summary:
            changes.append(f"summary: written ({st.message_count} messages, "
                           f"{len(st.chunks)} chunk indexes, statistics)")
        yaml_ok = _yaml_consistent(loc.folder, summary)
        if not yaml_ok:
            try:
                was = f"it counted {read_metadata_yaml(loc.folder).message_count}"
            except BagError:
                was = "it was missing or unreadable"
            changes.append(f"metadata.yaml: rewritten with {summary.message_count} messages "
                           f"in {len(summary.topics)} topics ({was})")
        meta = st.add_metadata(name="rosbag2", metadata={
            "serialized_metadata": serialized_metadata(summary)}, offset=cut + len(blob))
        blob += meta
        end = closing_bytes(st, offset=cut + len(blob))
        try:
            os.ftruncate(fd, cut)
            data = memoryview(blob + end)
            pos = cut
            while data:
                n = os.pwrite(fd, data, pos)
                data = data[n:]
                pos += n
            os.fsync(fd)
        except OSError as exc:
            raise BagWriteError(f"{loc.mcap_path}: cannot rewrite: {exc.strerror}") from None
        try:
            write_metadata_yaml(loc.folder, summary)
        except OSError as exc:
            raise BagWriteError(f"{loc.folder}: cannot write metadata.yaml: {exc.strerror}") \
                from None
        return RecoverReport(
            mcap_path=loc.mcap_path, status="recovered",
            problem=scan.problem or ("summary missing" if not scan.has_summary
                                     else "metadata.yaml out of date"),
            message_count=st.message_count, salvaged=salvaged,
            bytes_dropped=0 if scan.clean_end else scan.file_size - cut,
            counts={t.name: t.message_count for t in summary.topics},
            duration_ns=summary.duration_ns, changes=changes)
    finally:
        os.close(fd)

