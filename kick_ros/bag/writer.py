"""BagWriter: a rosbag2 bag (MCAP storage) from raw CDR messages, safe against SIGKILL.

A bag is a folder ``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml``, as written by
``ros2 bag record -s mcap`` on Jazzy: MCAP profile ``ros2``; one schema per type with
encoding ``ros2msg`` and the full concatenated ``.msg`` definition
(:mod:`kick_ros.bag.msgdefs`); one channel per topic with message encoding ``cdr`` and
metadata ``offered_qos_profiles`` and ``topic_type_hash``; a ``rosbag2`` Metadata record;
``metadata.yaml`` of rosbag2 metadata version 9 by default (see
:mod:`kick_ros.bag.metadata` for why, and ``metadata_version=8`` for Humble readers).

Crash safety. Messages are collected in a chunk that is closed and handed to the
operating system (one ``pwrite``) when it is ``flush_period_s`` old (default 0.2 s of
wall time on the steady clock), when it reaches ``chunk_size_bytes``, or at close. The
age is checked on every :meth:`BagWriter.write` and by a background thread every
``flush_period_s / 4``, so a message is in the file at most ``1.25 * flush_period_s``
(0.25 s by default) plus scheduling delay after ``write`` was called. Each flush also
rewrites the end of the file as DataEnd + Footer (no summary) + magic, so at every
instant between flushes the file is a complete MCAP that rosbags, the ``mcap`` reader
and ``ros2 bag info`` read as it is (by a linear scan), and ``metadata.yaml`` (rewritten
atomically after each flush) lists every topic with the counts flushed so far. A
linear scan yields messages in file order, and rosbags refuses a file without a summary
whose messages are not in log-time order, so :meth:`BagWriter.write` takes messages in
non-decreasing log time only (:class:`LogTimeError` otherwise; the recorder orders them).
``metadata.yaml`` describes the file at every instant: :meth:`BagWriter.add_topic` writes
the topic's schema and channel to the file at once and then lists the topic in the yaml
(rosbags needs the schema of every listed topic), and the yaml's counts, start and
duration are those of the messages already in the file; only between a flush's
``pwrite`` and the yaml's rename does it describe the file as it was before that flush
(its prefix: the same topics, fewer messages, which rosbags reads as well). A SIGKILL therefore loses only the
chunk in progress. Only a kill inside the ``pwrite``
itself (microseconds per flush) or a power loss (no fsync unless ``fsync=True``) can
leave a cut file; ``kick bag recover PATH`` (:mod:`kick_ros.bag.recover`) then rebuilds
a valid file with a full summary from the readable prefix and rewrites
``metadata.yaml`` with exact counts, start and duration. At :meth:`BagWriter.close` the
summary (statistics, chunk and metadata indexes) is written, as rosbag2 does.
Measured (``python test/bag_kill_trial.py --trials 20``: 1 kHz x 3 topics, SIGKILL
at random moments, default period): loss 8-195 ms, mean 110 ms; 20/20 bags readable
without recovery, no message older than the loss missing or altered. ``write`` costs
about 3 us per message (JointState, this machine).

Usage (inside a recorder with ``raw=True`` subscriptions)::

    with BagWriter(run_dir / "bag") as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", offered_qos=[qos])
        bag.write("/joint_states", raw_cdr, log_time_ns=receive_time_ns)
"""
from __future__ import annotations

import os
import re
import threading
import time
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional

from kick_ros import __version__ as _kick_version

from .errors import BagExistsError, BagWriteError, LogTimeError, TopicError
from .mcapfile import (
    COMPRESSIONS,
    ChunkBuffer,
    McapState,
    closing_bytes,
    header_bytes,
    open_tail_bytes,
    record_bytes,
)
from .metadata import (
    METADATA_VERSIONS,
    BagSummary,
    TopicRecord,
    serialized_metadata,
    write_metadata_yaml,
)
from .msgdefs import message_definition, normalize_type_name
from .offered_qos import QosProfile, coerce_qos, dump_qos_string

__all__ = ["BagWriter", "DEFAULT_FLUSH_PERIOD_S", "library_string", "default_ros_distro",
           "lock_file"]

DEFAULT_FLUSH_PERIOD_S = 0.2
_TOPIC_RE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_U64 = 2**64


def lock_file(fd: int) -> bool:
    """Take an exclusive advisory lock on ``fd`` without waiting; False if another holds it.

    The writer holds it while recording (the kernel drops it when the process dies, even
    by SIGKILL), so recovery can refuse to touch a bag that is still being written.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def library_string() -> str:
    """The MCAP Header ``library`` field of files written here."""
    try:
        from importlib.metadata import version
        mcap_version = version("mcap")
    except Exception:  # pragma: no cover - metadata missing in odd installs
        mcap_version = "unknown"
    return f"kick_ros/{_kick_version} mcap-python/{mcap_version}"


def default_ros_distro() -> str:
    """``$ROS_DISTRO`` if set, else ``jazzy`` (the distribution of the ROS wheels used)."""
    return os.environ.get("ROS_DISTRO") or "jazzy"


class BagWriter:
    """Write a rosbag2 MCAP bag from raw CDR messages; see the module docstring.

    Args:
        path: the bag folder to create (it must not exist, or be empty).
        metadata_version: rosbag2 metadata version, 9 (Jazzy, default) or 8 (Humble).
        flush_period_s: wall-clock age in s at which the chunk in progress is flushed.
        chunk_size_bytes: size at which a chunk is flushed regardless of age.
        compression: chunk compression, ``none`` (rosbag2's default), ``zstd`` or ``lz4``.
        ros_distro: written as ``ros_distro``; default ``$ROS_DISTRO`` or ``jazzy``.
        custom_data: string key/values for ``custom_data`` in ``metadata.yaml``.
        background_flush: run a thread that flushes old chunks when no writes arrive.
        fsync: ``fsync`` after each flush (survives power loss, costs disk latency).
        clock_ns: steady clock for the flush age, ns (tests inject a fake clock).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata_version: int = 9,
        flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
        chunk_size_bytes: int = 1 << 20,
        compression: str = "none",
        ros_distro: Optional[str] = None,
        custom_data: Optional[Mapping[str, str]] = None,
        background_flush: bool = True,
        fsync: bool = False,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if metadata_version not in METADATA_VERSIONS:
            raise BagWriteError(f"metadata_version: expected one of {METADATA_VERSIONS}, got "
                                f"{metadata_version!r}")
        if isinstance(flush_period_s, bool) or not isinstance(flush_period_s, (int, float)) \
                or not 0.001 <= flush_period_s <= 60.0:
            raise BagWriteError(f"flush_period_s: expected a number in [0.001, 60] s, got "
                                f"{flush_period_s!r}")
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int) \
                or chunk_size_bytes < 1024:
            raise BagWriteError(f"chunk_size_bytes: expected an integer >= 1024, got "
                                f"{chunk_size_bytes!r}")
        if compression not in COMPRESSIONS:
            raise BagWriteError(f"compression: expected one of {COMPRESSIONS}, got "
                                f"{compression!r}")
        custom = dict(custom_data or {})
        for key, value in custom.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagWriteError(f"custom_data: keys and values must be strings, got "
                                    f"{key!r}: {value!r}")
        self.path = Path(path)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self.metadata_version = metadata_version
        self.flush_period_s = float(flush_period_s)
        self.chunk_size_bytes = chunk_size_bytes
        self.compression = compression
        self.ros_distro = ros_distro if ros_distro is not None else default_ros_distro()
        self.custom_data = custom
        self.fsync = fsync
        self._background = background_flush
        self._clock = clock_ns
        self._period_ns = int(self.flush_period_s * 1e9)
        self._lock = threading.Lock()
        self._fd: Optional[int] = None
        self._closed = False
        self._offset = 0
        self._tail = open_tail_bytes()
        self._state = McapState()
        self._chunk = ChunkBuffer()
        self._chunk_opened_ns = 0
        self._schema_ids: Dict[str, int] = {}
        self._channel_ids: Dict[str, int] = {}
        self._topics: Dict[str, TopicRecord] = {}
        self._durable_count = 0
        # what metadata.yaml counts: the messages handed to the OS (in all, per channel id)
        self._durable_total = 0
        self._durable_counts: Dict[int, int] = {}
        self._durable_span = (0, 0)
        self._last_log_time = 0
        self._flush_count = 0
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._thread_error: Optional[BaseException] = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "BagWriter":
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        """Create the folder, the MCAP file (already valid) and ``metadata.yaml``."""
        if self._fd is not None or self._closed:
            raise BagWriteError(f"bag {self.path}: open() called twice")
        if self.path.exists():
            if not self.path.is_dir():
                raise BagExistsError(f"bag {self.path}: exists and is not a folder")
            if any(self.path.iterdir()):
                raise BagExistsError(f"bag {self.path}: folder exists and is not empty")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except OSError as exc:
            raise BagWriteError(f"bag {self.path}: cannot create: {exc.strerror}") from None
        if not lock_file(self._fd):
            # another process opened the file we just created and locked it first
            os.close(self._fd)
            self._fd = None
            self._closed = True
            raise BagWriteError(f"bag {self.mcap_path}: locked by another process")
        head = header_bytes(library=library_string())
        meta = self._state.add_metadata(name="rosbag2", metadata={
            "serialized_metadata": serialized_metadata(self._summary())}, offset=len(head))
        self._offset = len(head) + len(meta)
        self._pwrite(head + meta + self._tail, 0)
        self._write_yaml()
        if self._background:
            self._thread = threading.Thread(target=self._run, name=f"bag-flush:{self.path.name}",
                                            daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Flush, write the summary and footer, and rewrite ``metadata.yaml``. Idempotent."""
        if self._closed or self._fd is None:
            self._closed = True
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            blob = self._take_pending()
            meta = self._state.add_metadata(name="rosbag2", metadata={
                "serialized_metadata": serialized_metadata(self._summary(durable=False))},
                offset=self._offset + len(blob))
            blob += meta
            end = closing_bytes(self._state, offset=self._offset + len(blob))
            self._pwrite(blob + end, self._offset)
            self._offset += len(blob)
            try:
                os.ftruncate(self._fd, self._offset + len(end))
                if self.fsync:
                    os.fsync(self._fd)
                os.close(self._fd)
            except OSError as exc:
                raise BagWriteError(f"bag {self.mcap_path}: cannot close: {exc.strerror}") \
                    from None
            self._fd = None
            self._closed = True
            self._mark_durable()
            self._write_yaml()
            self._durable_count = self._durable_total

    # ------------------------------------------------------------------ topics and messages
    def add_topic(self, topic: str, msgtype: str, *,
                  offered_qos: Iterable[QosProfile | Any] = ()) -> None:
        """Register ``topic`` of ROS type ``msgtype`` with its publishers' offered QoS.

        Args:
            topic: fully qualified topic name, e.g. ``/joint_states``.
            msgtype: ``pkg/msg/Name`` (or ``pkg/Name``).
            offered_qos: one profile per publisher (:class:`QosProfile` or rclpy QoSProfile).
        """
        if not isinstance(topic, str) or not _TOPIC_RE.match(topic):
            raise TopicError(f"topic {topic!r}: expected a fully qualified name like "
                             "'/joint_states'")
        type_name = normalize_type_name(msgtype)
        profiles = [coerce_qos(q) for q in offered_qos]
        definition = message_definition(type_name)
        with self._lock:
            self._check_open()
            if topic in self._channel_ids:
                raise TopicError(f"topic {topic}: added twice")
            records: List[bytes] = []
            schema_id = self._schema_ids.get(type_name)
            if schema_id is None:
                from mcap.records import Schema
                schema_id = len(self._schema_ids) + 1
                schema = Schema(id=schema_id, name=type_name, encoding=definition.encoding,
                                data=definition.text.encode("utf-8"))
                self._schema_ids[type_name] = schema_id
                self._state.schemas[schema_id] = schema
                records.append(record_bytes(schema))
            from mcap.records import Channel
            channel_id = len(self._channel_ids) + 1
            channel = Channel(id=channel_id, topic=topic, message_encoding="cdr",
                              schema_id=schema_id, metadata={
                                  "offered_qos_profiles": dump_qos_string(
                                      profiles, version=self.metadata_version),
                                  "topic_type_hash": definition.type_hash})
            self._channel_ids[topic] = channel_id
            self._state.channels[channel_id] = channel
            self._state.channel_counts.setdefault(channel_id, 0)
            records.append(record_bytes(channel))
            # the schema and channel reach the file at once, then metadata.yaml lists the
            # topic: a rosbags reader of the folder needs the schema of every listed topic
            blob = b"".join(records)
            self._pwrite(blob + self._tail, self._offset)
            self._offset += len(blob)
            self._topics[topic] = TopicRecord(name=topic, type=type_name, offered_qos=profiles,
                                              type_description_hash=definition.type_hash)
            self._write_yaml()

    def write(self, topic: str, data: bytes | bytearray | memoryview, *, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """Record one serialised (CDR) message.

        Args:
            topic: a topic registered with :meth:`add_topic`.
            data: the raw CDR bytes (as delivered by an rclpy ``raw=True`` subscription).
            log_time_ns: receive time in ns (rosbag2's ``recv_timestamp``), >= 0.
            publish_time_ns: send time in ns; defaults to ``log_time_ns``.
            sequence: publisher sequence number, 0 if unknown.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagWriteError(f"topic {topic}: data must be bytes (raw CDR), got "
                                f"{type(data).__name__}")
        if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int) or \
                not 0 <= log_time_ns < _U64:
            raise BagWriteError(f"topic {topic}: log_time_ns must be an integer in [0, 2^64), "
                                f"got {log_time_ns!r}")
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if isinstance(publish, bool) or not isinstance(publish, int) or not 0 <= publish < _U64:
            raise BagWriteError(f"topic {topic}: publish_time_ns must be an integer in "
                                f"[0, 2^64), got {publish_time_ns!r}")
        if isinstance(sequence, bool) or not isinstance(sequence, int) or \
                not 0 <= sequence < 2**32:
            raise BagWriteError(f"topic {topic}: sequence must be an integer in [0, 2^32), got "
                                f"{sequence!r}")
        with self._lock:
            self._check_open()
            channel_id = self._channel_ids.get(topic)
            if channel_id is None:
                raise TopicError(f"topic {topic!r}: write() before add_topic()")
            if log_time_ns < self._last_log_time:
                raise LogTimeError(f"topic {topic}: log_time_ns {log_time_ns} is before the "
                                   f"previous message's {self._last_log_time}; messages must "
                                   "be written in log-time order")
            self._last_log_time = log_time_ns
            now = self._clock()
            if self._chunk.count == 0:
                self._chunk_opened_ns = now
            self._chunk.add_message(channel_id, sequence, log_time_ns, publish, data)
            self._state.count_message(channel_id, log_time_ns)
            if len(self._chunk) >= self.chunk_size_bytes or \
                    now - self._chunk_opened_ns >= self._period_ns:
                self._flush_locked()

    @property
    def last_log_time_ns(self) -> int:
        """Log time of the newest message written, ns (0 before the first): the next
        :meth:`write` must not be earlier."""
        return self._last_log_time

    def flush(self) -> None:
        """Hand everything written so far to the operating system now."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def poll(self) -> bool:
        """Flush if the chunk in progress is ``flush_period_s`` old; True if it flushed."""
        with self._lock:
            if self._fd is None:
                return False
            if self._chunk.count and self._clock() - self._chunk_opened_ns >= self._period_ns:
                self._flush_locked()
                return True
            return False

    # ------------------------------------------------------------------ introspection
    @property
    def message_count(self) -> int:
        """Messages written so far (flushed or not)."""
        return self._state.message_count

    @property
    def durable_message_count(self) -> int:
        """Messages already handed to the operating system (survive a SIGKILL) and counted
        in metadata.yaml."""
        return self._durable_count

    @property
    def flush_count(self) -> int:
        """Number of flushes so far."""
        return self._flush_count

    def counts(self) -> Dict[str, int]:
        """Messages written per topic."""
        return {t: self._state.channel_counts.get(c, 0) for t, c in self._channel_ids.items()}

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._thread_error is not None:
            raise BagWriteError(f"bag {self.path}: background flush failed: "
                                f"{self._thread_error}")
        if self._fd is None:
            raise BagWriteError(f"bag {self.path}: not open" if not self._closed
                                else f"bag {self.path}: already closed")

    def _run(self) -> None:
        interval = self.flush_period_s / 4.0
        while not self._stop.wait(interval):
            try:
                self.poll()
            except Exception as exc:  # surfaced on the next write()
                self._thread_error = exc
                return

    def _take_pending(self) -> bytes:
        """The chunk in progress as file bytes (empty if it holds nothing); a new chunk."""
        if not self._chunk.count:
            return b""
        chunk, entry = self._chunk.encode(offset=self._offset, compression=self.compression)
        self._state.chunks.append(entry)
        self._chunk.reset()
        return chunk

    def _flush_locked(self) -> None:
        blob = self._take_pending()
        if not blob:
            return
        self._pwrite(blob + self._tail, self._offset)
        self._offset += len(blob)
        if self.fsync:
            os.fsync(self._fd)  # type: ignore[arg-type]
        self._flush_count += 1
        self._mark_durable()
        self._write_yaml()
        # published last: a reader that sees the count finds metadata.yaml saying it too
        self._durable_count = self._durable_total

    def _mark_durable(self) -> None:
        """Everything written so far is in the file: metadata.yaml may now count it."""
        st = self._state
        self._durable_total = st.message_count
        self._durable_counts = dict(st.channel_counts)
        self._durable_span = (st.start_time, st.end_time)

    def _pwrite(self, data: bytes, offset: int) -> None:
        view = memoryview(data)
        try:
            while view:
                n = os.pwrite(self._fd, view, offset)  # type: ignore[arg-type]
                view = view[n:]
                offset += n
        except OSError as exc:
            raise BagWriteError(f"bag {self.mcap_path}: write failed: {exc.strerror}") from None

    def _summary(self, *, durable: bool = True) -> BagSummary:
        """The bag's rosbag2 metadata: of the messages already in the file (``durable``,
        what metadata.yaml says, so that it never counts more than the file holds), or of
        every message written."""
        st = self._state
        channel_counts = self._durable_counts if durable else st.channel_counts
        total = self._durable_total if durable else st.message_count
        start, end = self._durable_span if durable else (st.start_time, st.end_time)
        counts = {t: channel_counts.get(c, 0) for t, c in self._channel_ids.items()}
        topics = [TopicRecord(name=t.name, type=t.type, offered_qos=t.offered_qos,
                              type_description_hash=t.type_description_hash,
                              message_count=counts.get(t.name, 0))
                  for t in self._topics.values()]
        return BagSummary(
            version=self.metadata_version, file_name=self.mcap_path.name, topics=topics,
            message_count=total, starting_time_ns=start if total else 0,
            duration_ns=(end - start) if total else 0,
            ros_distro=self.ros_distro, custom_data=self.custom_data)

    def _write_yaml(self) -> None:
        try:
            write_metadata_yaml(self.path, self._summary())
        except OSError as exc:
            raise BagWriteError(f"bag {self.path}: cannot write metadata.yaml: "
                                f"{exc.strerror}") from None
