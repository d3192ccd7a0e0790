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

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Dict, List, Optional, Set, Tuple

import yaml
from mcap.opcode import Opcode
from mcap.records import Channel, MetadataIndex, Schema

from .errors import BagFormatError
from .mcapfile import MAGIC, ChunkBuffer, ChunkEntry, McapState, decompress, record_bytes

__all__ = ["ScanResult", "scan_mcap", "check_header"]

_U8 = struct.Struct("<Q")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_SKIPPABLE = {Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX}


class _Bad(Exception):
    """A record does not parse."""


def _string(buf: bytes, pos: int) -> Tuple[str, int]:
    if pos + 4 > len(buf):
        raise _Bad("string length past end of record")
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise _Bad("string past end of record")
    try:
        return buf[pos:pos + n].decode("utf-8"), pos + n
    except UnicodeDecodeError:
        raise _Bad("string is not UTF-8") from None


def _bytes(buf: bytes, pos: int, width: struct.Struct) -> Tuple[bytes, int]:
    if pos + width.size > len(buf):
        raise _Bad("length past end of record")
    (n,) = width.unpack_from(buf, pos)
    pos += width.size
    if pos + n > len(buf):
        raise _Bad("data past end of record")
    return buf[pos:pos + n], pos + n


def _string_map(buf: bytes, pos: int) -> Tuple[Dict[str, str], int]:
    raw, pos = _bytes(buf, pos, _U32)
    out: Dict[str, str] = {}
    p = 0
    while p < len(raw):
        key, p = _string(raw, p)
        value, p = _string(raw, p)
        out[key] = value
    return out, pos


def _parse_schema(buf: bytes) -> Schema:
    if len(buf) < 2:
        raise _Bad("short schema")
    (sid,) = _U16.unpack_from(buf, 0)
    name, pos = _string(buf, 2)
    encoding, pos = _string(buf, pos)
    data, pos = _bytes(buf, pos, _U32)
    if sid == 0:
        raise _Bad("schema id 0")
    return Schema(id=sid, name=name, encoding=encoding, data=data)


def _parse_channel(buf: bytes) -> Channel:
    if len(buf) < 4:
        raise _Bad("short channel")
    cid, sid = struct.unpack_from("<HH", buf, 0)
    topic, pos = _string(buf, 4)
    encoding, pos = _string(buf, pos)
    metadata, pos = _string_map(buf, pos)
    return Channel(id=cid, schema_id=sid, topic=topic, message_encoding=encoding,
                   metadata=metadata)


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
            if length < _MSG.size:
                raise _Bad("short message")
            cid, seq, log_time, pub_time = _MSG.unpack_from(body, 0)
            pending.append((cid, seq, log_time, pub_time, body[_MSG.size:], pos))
        elif opcode == Opcode.SCHEMA:
            s = _parse_schema(body)
            new_schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = _parse_channel(body)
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


def _parse_chunk(body: bytes) -> Tuple[int, int, int, int, str, bytes]:
    if len(body) < 8 + 8 + 8 + 4:
        raise _Bad("short chunk header")
    start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
    compression, pos = _string(body, 28)
    data, pos = _bytes(body, pos, _U8)
    return start, end, usize, crc, compression, data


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
        if len(body) < 32:
            return
        compression, p = _string(body, 28)
        if compression != "" or p + 8 > len(body):
            return
        records = body[p + 8:]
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
        profile, p = _string(body, 0)
        library, _ = _string(body, p)
    except _Bad as exc:
        raise BagFormatError(f"{path}: MCAP header is malformed ({exc})") from None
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
                    if length < 6:
                        raise _Bad("short message index")
                    (cid,) = _U16.unpack_from(body, 0)
                    entries, _ = _bytes(body, 2, _U32)
                    if cid not in last_chunk_channels or \
                            len(entries) // 16 != len(result.last_chunk_index.get(cid, [])):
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
                        c = _parse_channel(body)
                        if c.schema_id and c.schema_id not in state.schemas:
                            raise _Bad(f"channel {c.id} refers to unknown schema {c.schema_id}")
                        state.channels.setdefault(c.id, c)
                    elif opcode == Opcode.METADATA:
                        name, p = _string(body, 0)
                        meta, _ = _string_map(body, p)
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
                        start, stop, usize, crc, compression, data = _parse_chunk(body)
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
