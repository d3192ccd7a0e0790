"""Linear scan of an MCAP file: every complete, valid record up to the first bad byte.

Used by recovery and by ``kick bag info`` on files without a summary. The scan checks
the magic and Header, then reads records in order. A Chunk is accepted only if it is
complete, decompresses to its stated size, matches its CRC (when one is stored) and
every record inside it parses; the MessageIndex records following a chunk are accepted
if they are complete. The scan stops at DataEnd (a clean end), or at the first record
that is cut off or invalid; everything before that point is the *readable prefix*.
Complete messages of a cut-off uncompressed chunk are kept as *salvaged* messages.
"""
from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Callable, Dict, List, Optional, Set, Tuple, TypeVar

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, Header, Message, MessageIndex, Metadata, MetadataIndex,
                          Schema)

from .errors import BagFormatError
from .mcapfile import MAGIC, ChunkBuffer, ChunkEntry, McapState, decompress, record_bytes

__all__ = ["ScanResult", "scan_mcap", "check_header"]

_U8 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MESSAGE_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log and publish time
_CHUNK_HEADER = 8 + 8 + 8 + 4    # start and end time, uncompressed size and CRC
_SKIPPABLE = {Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX}
_R = TypeVar("_R")


class _Bad(Exception):
    """A record does not parse."""


class _RecordStream(ReadDataStream):
    """mcap's reader over one record's body that refuses a field running past the body
    (mcap's own returns the bytes there are)."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise _Bad("field past end of record")
        return data


def _read(body: bytes, read: Callable[[ReadDataStream], _R]) -> _R:
    """``read`` (an mcap record class's ``read``) on ``body``; _Bad if it does not parse."""
    try:
        return read(_RecordStream(io.BytesIO(body)))
    except EndOfFile:
        raise _Bad("field past end of record") from None
    except UnicodeDecodeError:
        raise _Bad("string is not UTF-8") from None


def _parse_schema(body: bytes) -> Schema:
    schema = _read(body, Schema.read)
    if schema.id == 0:
        raise _Bad("schema id 0")
    return schema


def _parse_message(body: bytes) -> Message:
    if len(body) < _MESSAGE_HEADER:
        raise _Bad("short message")
    return _read(body, lambda st: Message.read(st, len(body)))


@dataclass
class ScanResult:
    """What a linear scan found (offsets in bytes, times in ns).

    Attributes:
        library: the Header's library string.
        state: schemas, channels, accepted chunks, metadata indexes and message counts.
        metadata: the ``serialized_metadata`` mapping of the last ``rosbag2`` record, if any.
        prefix_end: end of the readable prefix (where DataEnd is, or the first bad byte).
        file_size: size of the file.
        clean_end: the scan reached a DataEnd record.
        has_summary: a valid Footer with a summary offset closes the file.
        problem: why the scan stopped early ("" for a clean end).
        regenerate_last_index: the last chunk's MessageIndex records are incomplete, so
            the prefix is cut right after that chunk and its indexes must be rewritten.
        salvage: complete messages of a cut-off uncompressed chunk (not in ``state``).
    """

    library: str
    state: McapState
    metadata: Optional[dict]
    prefix_end: int
    file_size: int
    clean_end: bool
    has_summary: bool
    problem: str
    regenerate_last_index: bool = False
    salvage: ChunkBuffer = field(default_factory=ChunkBuffer)
    salvage_records: List[bytes] = field(default_factory=list)
    last_chunk_index: Dict[int, List[Tuple[int, int]]] = field(default_factory=dict)


def _read_exact(fh: BinaryIO, n: int) -> bytes:
    data = fh.read(n)
    return data if data is not None else b""


def _parse_chunk_records(records: bytes, state: McapState, *, partial: bool,
                         salvage: Optional[ChunkBuffer]) -> Dict[int, List[Tuple[int, int]]]:
    """Parse the records inside a chunk; count messages into ``state`` (or ``salvage``)."""
    index: Dict[int, List[Tuple[int, int]]] = {}
    pos = 0
    pending: List[Tuple[int, int, int, int, bytes, int]] = []
    new_schemas: Dict[int, Schema] = {}
    new_channels: Dict[int, Channel] = {}
    while pos < len(records):
        if pos + 9 > len(records):
            if partial:
                break
            raise _Bad("record header cut inside chunk")
        opcode, length = _REC.unpack_from(records, pos)
        end = pos + 9 + length
        if end > len(records):
            if partial:
                break
            raise _Bad("record cut inside chunk")
        body = records[pos + 9:end]
        if opcode == Opcode.MESSAGE:
            m = _parse_message(body)
            pending.append((m.channel_id, m.sequence, m.log_time, m.publish_time, m.data, pos))
        elif opcode == Opcode.SCHEMA:
            s = _parse_schema(body)
            new_schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = _read(body, Channel.read)
            new_channels[c.id] = c
        else:
            raise _Bad(f"record 0x{opcode:02x} not allowed inside a chunk")
        pos = end
    for sid, s in new_schemas.items():
        state.schemas.setdefault(sid, s)
    for cid, c in new_channels.items():
        state.channels.setdefault(cid, c)
    for cid, seq, log_time, pub_time, data, offset in pending:
        if cid not in state.channels:
            raise _Bad(f"message on unknown channel {cid}")
        if salvage is not None:
            salvage.add_message(cid, seq, log_time, pub_time, data)
        else:
            state.count_message(cid, log_time)
            index.setdefault(cid, []).append((log_time, offset))
    return index


def _try_salvage(fh: BinaryIO, pos: int, available: int, state: McapState,
                 result: ScanResult) -> None:
    """Keep the complete messages of a cut-off, uncompressed chunk starting at ``pos``.

    Schemas and channels defined only inside that chunk are added to ``state`` and, as
    top-level records, to ``result.salvage_records``.
    """
    salvage = result.salvage
    known_schemas, known_channels = set(state.schemas), set(state.channels)
    fh.seek(pos + 9)
    body = _read_exact(fh, available)
    try:
        if len(body) < _CHUNK_HEADER + 4:
            return

        def chunk_head(st: ReadDataStream) -> str:
            st.read(_CHUNK_HEADER)
            compression = st.read_prefixed_string()
            st.read8()  # the records' length, past the end of the cut-off file
            return compression

        if _read(body, chunk_head) != "":
            return
        records = body[_CHUNK_HEADER + 4 + 8:]
        _parse_chunk_records(records, state, partial=True, salvage=salvage)
    except _Bad:
        salvage.reset()
    for sid in sorted(set(state.schemas) - known_schemas):
        result.salvage_records.append(record_bytes(state.schemas[sid]))
    for cid in sorted(set(state.channels) - known_channels):
        result.salvage_records.append(record_bytes(state.channels[cid]))


def _footer_has_summary(fh: BinaryIO, size: int) -> bool:
    if size < 8 + 9 + 20 + 8:
        return False
    fh.seek(size - 37)
    tail = _read_exact(fh, 37)
    if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER:
        return False
    summary_start = _U8.unpack_from(tail, 9)[0]
    return summary_start != 0 and summary_start < size


def _open(path: Path) -> BinaryIO:
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise BagFormatError(f"{path}: no such file") from None
    except OSError as exc:
        raise BagFormatError(f"{path}: cannot open: {exc.strerror}") from None


def _header(fh: BinaryIO, path: Path, size: int) -> Tuple[str, int]:
    """Check magic, Header and profile; return (library, offset after the Header)."""
    if size == 0:
        raise BagFormatError(f"{path}: file is empty")
    magic = _read_exact(fh, 8)
    if magic != MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (wrong magic bytes)")
    head = _read_exact(fh, 9)
    if len(head) < 9:
        raise BagFormatError(f"{path}: MCAP header is cut off")
    opcode, length = _REC.unpack(head)
    if opcode != Opcode.HEADER or 17 + length > size:
        raise BagFormatError(f"{path}: MCAP header record is missing or cut off")
    body = _read_exact(fh, length)
    try:
        header = _read(body, Header.read)
    except _Bad as exc:
        raise BagFormatError(f"{path}: MCAP header is malformed ({exc})") from None
    profile, library = header.profile, header.library
    if profile != "ros2":
        raise BagFormatError(f"{path}: MCAP profile is {profile!r}, not 'ros2' (not a "
                             "rosbag2 bag)")
    return library, 17 + length


def check_header(path: Path) -> None:
    """Raise :class:`BagFormatError` unless ``path`` starts as an MCAP rosbag2 file."""
    with _open(path) as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(0)
        _header(fh, path, size)


def scan_mcap(path: Path) -> ScanResult:
    """Scan ``path``; raises :class:`BagFormatError` unless it starts like an MCAP file."""
    with _open(path) as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(0)
        library, pos = _header(fh, path, size)
        state = McapState()
        result = ScanResult(library=library, state=state, metadata=None, prefix_end=0,
                            file_size=size, clean_end=False, has_summary=False, problem="")
        last_chunk: Optional[ChunkEntry] = None
        last_chunk_channels: Set[int] = set()
        last_chunk_end = 0
        indexed: Set[int] = set()

        def close_group(at_stop: bool) -> None:
            nonlocal last_chunk
            if last_chunk is None:
                return
            if indexed != last_chunk_channels:
                last_chunk.message_index_offsets = {}
                if at_stop:
                    result.regenerate_last_index = True
                    result.prefix_end = last_chunk_end
                    last_chunk.message_index_length = 0
            last_chunk = None

        while True:
            result.prefix_end = pos
            if pos == size:
                result.problem = "file ends without DataEnd and footer"
                close_group(True)
                break
            fh.seek(pos)
            head = _read_exact(fh, 9)
            if len(head) < 9:
                result.problem = f"record header cut off at offset {pos}"
                close_group(True)
                break
            opcode, length = _REC.unpack(head)
            end = pos + 9 + length
            if opcode not in Opcode._value2member_map_:
                result.problem = f"invalid record opcode 0x{opcode:02x} at offset {pos}"
                close_group(True)
                break
            if end > size:
                result.problem = (f"record 0x{opcode:02x} at offset {pos} is cut off "
                                  f"({size - pos - 9} of {length} bytes)")
                close_group(True)
                if opcode == Opcode.CHUNK:
                    _try_salvage(fh, pos, size - pos - 9, state, result)
                break
            if opcode == Opcode.DATA_END:
                close_group(False)
                result.clean_end = True
                result.has_summary = _footer_has_summary(fh, size)
                break
            if opcode in (Opcode.FOOTER, Opcode.CHUNK_INDEX, Opcode.STATISTICS,
                          Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET, Opcode.HEADER):
                result.problem = f"unexpected record 0x{opcode:02x} at offset {pos}"
                close_group(True)
                break
            body = _read_exact(fh, length)
            try:
                if opcode == Opcode.MESSAGE_INDEX:
                    if last_chunk is None:
                        raise _Bad("message index without a chunk")
                    mi = _read(body, MessageIndex.read)
                    cid = mi.channel_id
                    if cid not in last_chunk_channels or \
                            len(mi.records) != len(result.last_chunk_index.get(cid, [])):
                        raise _Bad("message index does not match its chunk")
                    last_chunk.message_index_offsets[cid] = pos
                    last_chunk.message_index_length = end - last_chunk_end
                    indexed.add(cid)
                else:
                    close_group(False)
                    if opcode == Opcode.SCHEMA:
                        s = _parse_schema(body)
                        state.schemas.setdefault(s.id, s)
                    elif opcode == Opcode.CHANNEL:
                        c = _read(body, Channel.read)
                        if c.schema_id and c.schema_id not in state.schemas:
                            raise _Bad(f"channel {c.id} refers to unknown schema {c.schema_id}")
                        state.channels.setdefault(c.id, c)
                    elif opcode == Opcode.METADATA:
                        record = _read(body, Metadata.read)
                        name, meta = record.name, record.metadata
                        state.metadata_indexes.append(
                            MetadataIndex(offset=pos, length=9 + length, name=name))
                        if name == "rosbag2" and "serialized_metadata" in meta:
                            try:
                                doc = yaml.safe_load(meta["serialized_metadata"])
                                if isinstance(doc, dict):
                                    result.metadata = doc
                            except yaml.YAMLError:
                                pass
                    elif opcode == Opcode.CHUNK:
                        chunk = _read(body, Chunk.read)
                        start, stop = chunk.message_start_time, chunk.message_end_time
                        usize, crc = chunk.uncompressed_size, chunk.uncompressed_crc
                        compression, data = chunk.compression, chunk.data
                        try:
                            records = decompress(data, compression, usize)
                        except Exception as exc:
                            raise _Bad(f"chunk does not decompress ({exc})") from None
                        if len(records) != usize:
                            raise _Bad("chunk size does not match")
                        if crc and zlib.crc32(records) != crc:
                            raise _Bad("chunk CRC mismatch")
                        snapshot = (state.message_count, dict(state.channel_counts),
                                    state.start_time, state.end_time)
                        try:
                            index = _parse_chunk_records(records, state, partial=False,
                                                         salvage=None)
                        except _Bad:
                            (state.message_count, state.channel_counts, state.start_time,
                             state.end_time) = snapshot
                            raise
                        entry = ChunkEntry(start_time=start, end_time=stop, offset=pos,
                                           length=9 + length, message_index_offsets={},
                                           message_index_length=0, compression=compression,
                                           compressed_size=len(data), uncompressed_size=usize)
                        state.chunks.append(entry)
                        last_chunk = entry
                        last_chunk_end = end
                        last_chunk_channels = set(index)
                        result.last_chunk_index = index
                        indexed = set()
                    elif opcode == Opcode.MESSAGE:
                        raise BagFormatError(f"{path}: message outside a chunk at offset {pos}; "
                                             "only chunked MCAP files can be recovered")
                    elif opcode in _SKIPPABLE:
                        pass
            except _Bad as exc:
                result.problem = f"invalid record 0x{opcode:02x} at offset {pos} ({exc})"
                close_group(True)
                break
            except (struct.error, ValueError) as exc:
                result.problem = f"invalid record 0x{opcode:02x} at offset {pos} ({exc})"
                close_group(True)
                break
            pos = end
        return result
