"""The MCAP records kick_ros writes, and the bookkeeping a summary section needs.

Shared by the writer (which keeps a :class:`McapState` while recording) and by recovery
(which rebuilds one by scanning a damaged file). Layout of a file while it is recorded::

    magic | Header(ros2) | Metadata(rosbag2) | Schema.. Channel.. | Chunk MessageIndex.. | ...
          | DataEnd | Footer(summary_start=0) | magic          <- the "open tail"

Every flush overwrites the open tail with the next records plus a new open tail, in one
``pwrite``, so between flushes the file is a complete MCAP without a summary (readers
fall back to a linear scan). Closing writes DataEnd, the summary (schemas, channels,
statistics, chunk indexes, metadata indexes, summary offsets) and the footer instead.
Encoding of each record follows the MCAP specification; the rarely written records use
the ``mcap`` package's record classes, the per-message ones are packed here.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Dict, List, Tuple

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .errors import BagWriteError

__all__ = [
    "MAGIC",
    "COMPRESSIONS",
    "record_bytes",
    "header_bytes",
    "open_tail_bytes",
    "ChunkEntry",
    "McapState",
    "ChunkBuffer",
    "closing_bytes",
    "decompress",
]

MAGIC = b"\x89MCAP0\r\n"
COMPRESSIONS = ("none", "zstd", "lz4")
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_MSG_FIXED = 2 + 4 + 8 + 8
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc


def record_bytes(record: McapRecord) -> bytes:
    """Serialise one record of the ``mcap`` package to bytes."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def header_bytes(*, library: str) -> bytes:
    """Magic plus the Header record with profile ``ros2`` (as rosbag2's plugin writes)."""
    return MAGIC + record_bytes(Header(profile="ros2", library=library))


def open_tail_bytes() -> bytes:
    """DataEnd, a Footer without summary and the closing magic: a valid end of file."""
    return (record_bytes(DataEnd(data_section_crc=0))
            + record_bytes(Footer(summary_start=0, summary_offset_start=0, summary_crc=0))
            + MAGIC)


def _compress(data: bytes, compression: str) -> Tuple[str, bytes]:
    if compression == "none":
        return "", data
    if compression == "zstd":
        import zstandard
        return "zstd", zstandard.ZstdCompressor(level=1).compress(data)
    if compression == "lz4":
        import lz4.frame
        return "lz4", lz4.frame.compress(data)
    raise BagWriteError(f"compression {compression!r}: expected one of {COMPRESSIONS}")


def decompress(data: bytes, compression: str, size: int) -> bytes:
    """Decompress chunk records (``""``, ``zstd`` or ``lz4``) of ``size`` bytes."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


@dataclass
class ChunkEntry:
    """What the summary's ChunkIndex needs to know about one chunk (offsets in bytes)."""

    start_time: int
    end_time: int
    offset: int
    length: int
    message_index_offsets: Dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass
class McapState:
    """Everything the summary section of a file lists, kept up to date while writing."""

    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    chunks: List[ChunkEntry] = field(default_factory=list)
    metadata_indexes: List[MetadataIndex] = field(default_factory=list)
    channel_counts: Dict[int, int] = field(default_factory=dict)
    message_count: int = 0
    start_time: int = 0
    end_time: int = 0

    def count_message(self, channel_id: int, log_time: int) -> None:
        """Account for one message of ``channel_id`` logged at ``log_time`` ns."""
        if self.message_count == 0:
            self.start_time = self.end_time = log_time
        else:
            if log_time < self.start_time:
                self.start_time = log_time
            if log_time > self.end_time:
                self.end_time = log_time
        self.message_count += 1
        self.channel_counts[channel_id] = self.channel_counts.get(channel_id, 0) + 1

    def add_metadata(self, *, name: str, metadata: Dict[str, str], offset: int) -> bytes:
        """Encode a Metadata record placed at ``offset`` and remember its index entry."""
        data = record_bytes(Metadata(name=name, metadata=metadata))
        self.metadata_indexes.append(MetadataIndex(offset=offset, length=len(data), name=name))
        return data


class ChunkBuffer:
    """Message records of the chunk in progress and their per-channel index."""

    def __init__(self) -> None:
        self.records = bytearray()
        self.index: Dict[int, List[Tuple[int, int]]] = {}
        self.start_time = 0
        self.end_time = 0
        self.count = 0

    def __len__(self) -> int:
        return len(self.records)

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                    data: bytes | bytearray | memoryview) -> None:
        """Append one Message record (times in ns)."""
        offset = len(self.records)
        self.records += _MSG_HEAD.pack(Opcode.MESSAGE, _MSG_FIXED + len(data), channel_id,
                                       sequence, log_time, publish_time)
        self.records += data
        entries = self.index.get(channel_id)
        if entries is None:
            self.index[channel_id] = [(log_time, offset)]
        else:
            entries.append((log_time, offset))
        if self.count == 0:
            self.start_time = self.end_time = log_time
        else:
            if log_time < self.start_time:
                self.start_time = log_time
            if log_time > self.end_time:
                self.end_time = log_time
        self.count += 1

    def add_raw_record(self, record: bytes) -> None:
        """Append an already encoded non-message record (Schema or Channel)."""
        self.records += record

    def encode(self, *, offset: int, compression: str) -> Tuple[bytes, ChunkEntry]:
        """The Chunk record and its MessageIndex records, to be placed at file ``offset``."""
        raw = bytes(self.records)
        name, payload = _compress(raw, compression)
        crc = zlib.crc32(raw)
        name_b = name.encode()
        body = (_CHUNK_HEAD.pack(Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(name_b) + 8 + len(payload),
                                 self.start_time, self.end_time, len(raw), crc)
                + struct.pack("<I", len(name_b)) + name_b + struct.pack("<Q", len(payload)))
        chunk = body + payload
        parts = [chunk]
        mi_offsets: Dict[int, int] = {}
        pos = offset + len(chunk)
        for channel_id in sorted(self.index):
            entries = self.index[channel_id]
            packed = b"".join(struct.pack("<QQ", t, o) for t, o in
                              sorted(entries, key=lambda e: e[0]))
            mi = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(packed), channel_id,
                             len(packed)) + packed
            mi_offsets[channel_id] = pos
            pos += len(mi)
            parts.append(mi)
        entry = ChunkEntry(start_time=self.start_time, end_time=self.end_time, offset=offset,
                           length=len(chunk), message_index_offsets=mi_offsets,
                           message_index_length=pos - offset - len(chunk), compression=name,
                           compressed_size=len(payload), uncompressed_size=len(raw))
        return b"".join(parts), entry

    def reset(self) -> None:
        """Start a new, empty chunk."""
        self.records = bytearray()
        self.index = {}
        self.count = 0
        self.start_time = self.end_time = 0


def closing_bytes(state: McapState, *, offset: int) -> bytes:
    """DataEnd, summary, summary offsets, footer and magic, to be placed at file ``offset``."""
    data_end = record_bytes(DataEnd(data_section_crc=0))
    summary_start = offset + len(data_end)
    groups: List[Tuple[Opcode, List[McapRecord]]] = [
        (Opcode.SCHEMA, list(state.schemas.values())),
        (Opcode.CHANNEL, list(state.channels.values())),
        (Opcode.STATISTICS, [Statistics(
            message_count=state.message_count,
            schema_count=len(state.schemas),
            channel_count=len(state.channels),
            attachment_count=0,
            metadata_count=len(state.metadata_indexes),
            chunk_count=len(state.chunks),
            message_start_time=state.start_time,
            message_end_time=state.end_time,
            channel_message_counts=dict(sorted(state.channel_counts.items())),
        )]),
        (Opcode.CHUNK_INDEX, [ChunkIndex(
            message_start_time=c.start_time, message_end_time=c.end_time,
            chunk_start_offset=c.offset, chunk_length=c.length,
            message_index_offsets=c.message_index_offsets,
            message_index_length=c.message_index_length, compression=c.compression,
            compressed_size=c.compressed_size, uncompressed_size=c.uncompressed_size)
            for c in state.chunks]),
        (Opcode.METADATA_INDEX, list(state.metadata_indexes)),
    ]
    summary = bytearray()
    offsets: List[SummaryOffset] = []
    for opcode, records in groups:
        if not records:
            continue
        start = len(summary)
        for rec in records:
            summary += record_bytes(rec)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                     group_length=len(summary) - start))
    summary_offset_start = summary_start + len(summary)
    for so in offsets:
        summary += record_bytes(so)
    crc = zlib.crc32(bytes(summary))
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                 summary_offset_start), crc)
    footer = record_bytes(Footer(summary_start=summary_start,
                                 summary_offset_start=summary_offset_start, summary_crc=crc))
    return data_end + bytes(summary) + footer + MAGIC
