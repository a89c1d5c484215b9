"""Write rosbag2 bags (MCAP storage) from serialized messages, without rclpy.

A bag is a folder ``<name>/`` with ``<name>_0.mcap`` (``_1``, ``_2`` … when split) and
``metadata.yaml`` (version 9, as rosbag2 Jazzy/Kilted writes it). Inside each MCAP:
profile ``ros2``; one ``ros2msg`` schema per type (definition plus dependencies); one
``cdr`` channel per topic carrying the offered QoS profiles and the type hash; message
log time = receive time, publish time = source time; a ``rosbag2`` metadata record with
the bag metadata as known when that file was closed.

Crash safety: the open MCAP chunk lives in memory until it is finished, so a killed
process loses at most that chunk. A chunk is finished when it reaches ``chunk_size``
bytes or, on the first write after ``flush_interval_s`` of wall time, whichever comes
first; every finished chunk goes straight to the operating system (no user-space
buffer), so it survives SIGKILL. See docs/bags.md for the measured loss.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import yaml
from mcap.opcode import Opcode
from mcap.writer import CompressionType, IndexType, Writer

from flapping_sil.bags.schemas import schema_text, type_hash

ROS_DISTRO = "kilted"
INFINITE = {"sec": 9223372036, "nsec": 854775807}   # rmw's "infinite" duration

# At the SIL graph's rates (≈ 4 300 messages, ≈ 1.0 MB per real-time second) a 256 KiB
# chunk closes every ≈ 0.25 s; the 0.5 s flush bounds the loss when data is slower.
DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_FLUSH_INTERVAL_S = 0.5
COMPRESSIONS = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
_CHUNK_OPCODE = bytes([Opcode.CHUNK])
_MESSAGE_OVERHEAD = 31   # bytes of an MCAP message record besides its data (opcode, length, header)


class BagWriteError(RuntimeError):
    """Writing the bag failed (disk full, file too large, impossible path, ...).

    ``path`` is the file or folder, ``reason`` the operating system's words, ``errno``
    its code (None when not an OS error) and ``unwritten`` how many accepted messages
    are not in the file because of this failure (the caller must account for them).
    """

    def __init__(self, path: Path, reason: str, advice: str, errno: int | None = None, unwritten: int = 0):
        self.path = Path(path)
        self.reason = reason
        self.errno = errno
        self.unwritten = unwritten
        lost = f"; {unwritten} message(s) not written" if unwritten else ""
        super().__init__(f"{path}: {reason}{lost}. {advice}")


def qos_profile(history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
                durability: str = "volatile") -> dict[str, Any]:
    """One offered QoS profile in rosbag2's metadata form (enum values by name)."""
    return {"history": history, "depth": depth, "reliability": reliability, "durability": durability,
            "deadline": dict(INFINITE), "lifespan": dict(INFINITE), "liveliness": "automatic",
            "liveliness_lease_duration": dict(INFINITE), "avoid_ros_namespace_conventions": False}


@dataclass
class TopicInfo:
    """A topic as metadata.yaml lists it."""

    name: str
    type: str
    qos: list[dict[str, Any]]
    hash: str
    count: int = 0


@dataclass
class FileInfo:
    """One storage file as metadata.yaml lists it (times in ns of log time)."""

    path: str
    start: int | None = None
    end: int = 0
    count: int = 0

    def add(self, log_time: int) -> None:
        self.start = log_time if self.start is None else min(self.start, log_time)
        self.end = max(self.end, log_time)
        self.count += 1


def bag_metadata(topics: Sequence[TopicInfo], files: Sequence[FileInfo],
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``metadata.yaml`` content (rosbag2 v9) of a bag with these topics and files."""
    starts = [f.start for f in files if f.start is not None]
    start = min(starts) if starts else 0
    end = max((f.end for f in files if f.start is not None), default=0)
    return {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start)}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(t.count for t in topics),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                # a deep copy per topic: shared dicts would make PyYAML emit anchors
                                "offered_qos_profiles": copy.deepcopy(t.qos), "type_description_hash": t.hash},
             "message_count": t.count} for t in topics],
        # MCAP chunk compression is storage-level: rosbag2 leaves its own (file/message)
        # compression fields empty for it, and readers must not try to decompress.
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start or 0},
                   "duration": {"nanoseconds": max(0, f.end - (f.start or 0)) if f.start is not None else 0},
                   "message_count": f.count} for f in files],
        "custom_data": dict(custom_data or {}), "ros_distro": ROS_DISTRO}}


def dump_metadata(metadata: Mapping[str, Any]) -> str:
    return yaml.safe_dump(dict(metadata), sort_keys=False)


def write_metadata_yaml(folder: Path, text: str) -> None:
    """Write ``folder/metadata.yaml`` atomically (a crash leaves the old one or the new one)."""
    tmp = folder / "metadata.yaml.tmp"
    try:
        tmp.write_text(text)
        os.replace(tmp, folder / "metadata.yaml")
    except OSError as exc:
        raise BagWriteError(folder / "metadata.yaml", exc.strerror or str(exc),
                            "Free space or fix the folder, then run 'flapping-sil recover "
                            f"{folder}' to regenerate it", exc.errno) from exc


class _Sink:
    """An unbuffered, append-only file for mcap's Writer: every record it is given goes
    to the OS at once (so it survives SIGKILL) and the byte count is exact. A write the OS
    refuses part-way is cut back off, so the file always ends at a record boundary, and
    ``chunks`` counts the chunk records that are completely in the file."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.size = 0
        self.chunks = 0

    def write(self, data: bytes) -> int:
        start = self.size
        view = memoryview(data)
        try:
            while view:
                n = os.write(self.fd, view)
                self.size += n
                view = view[n:]
        except OSError:
            os.ftruncate(self.fd, start)   # shrinking needs no space
            self.size = start
            raise
        if data[:1] == _CHUNK_OPCODE:       # mcap's Writer hands over each chunk record in one write
            self.chunks += 1
        return len(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class McapFile:
    """One rosbag2 storage file: an MCAP with profile ``ros2`` written through a :class:`_Sink`.

    Raises OSError as the operating system reports it; :class:`BagWriter` and
    :func:`flapping_sil.bags.recover.recover` turn that into :class:`BagWriteError`.
    """

    def __init__(self, path: Path, chunk_size: int, compression: str):
        self.path = path
        self.sink = _Sink(path)
        # data-section CRC too: damage outside the chunks (message indexes) is then detectable
        self.writer = Writer(self.sink, chunk_size=chunk_size, compression=COMPRESSIONS[compression],
                             index_types=IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA,
                             enable_data_crcs=True)
        try:
            self.writer.start(profile="ros2", library="flapping_sil")
        except OSError:
            self.sink.close()
            raise
        self.info = FileInfo(path.name)
        self.schema_ids: dict[str, int] = {}    # type name -> schema id in this file
        self.open_chunk_bytes = 0     # estimate of the in-memory chunk, for size splitting
        self.open_chunk_messages = 0  # messages accepted but not yet in the file
        self.open_chunk_channels: dict[int, int] = {}   # the same, per channel id

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        return self.writer.register_schema(name=name, encoding=encoding, data=data)

    def add_channel(self, topic: str, schema_id: int, metadata: Mapping[str, str]) -> int:
        return self.writer.register_channel(topic=topic, message_encoding="cdr", schema_id=schema_id,
                                            metadata=dict(metadata))

    def add_message(self, channel_id: int, data: bytes, log_time: int, publish_time: int, sequence: int) -> None:
        self.open_chunk_messages += 1
        self.open_chunk_channels[channel_id] = self.open_chunk_channels.get(channel_id, 0) + 1
        self.open_chunk_bytes += len(data) + _MESSAGE_OVERHEAD
        self.info.add(log_time)
        self._tracking(lambda: self.writer.add_message(channel_id=channel_id, log_time=log_time, data=data,
                                                       publish_time=publish_time, sequence=sequence))

    def size(self) -> int:
        """Bytes in the file plus the (uncompressed) open chunk."""
        return self.sink.size + self.open_chunk_bytes

    def flush(self) -> None:
        """Finish the open chunk and put it in the file."""
        self._tracking(self.writer.flush)

    def finish(self, metadata_text: str) -> None:
        """The ``rosbag2`` metadata record, then the summary and footer; closes the file."""
        def end() -> None:
            self.writer.add_metadata("rosbag2", {"serialized_metadata": metadata_text})
            self.writer.finish()
        try:
            self._tracking(end)
        finally:
            self.sink.close()

    def _tracking(self, action: Callable[[], None]) -> None:
        """Run a writer call; once the open chunk is in the file (even if a later record of
        the same call failed) its messages no longer count as pending."""
        chunks = self.sink.chunks
        try:
            action()
        finally:
            if self.sink.chunks != chunks:
                self.open_chunk_messages = 0
                self.open_chunk_channels = {}
                self.open_chunk_bytes = 0


@dataclass
class _Topic:
    info: TopicInfo
    schema: str
    channel_metadata: dict[str, str]
    channel_id: int = 0


class BagWriter:
    """Open a new bag folder for writing; :meth:`add_topic`, :meth:`write`, then :meth:`close`.

    ``chunk_size`` (bytes) and ``flush_interval_s`` (wall seconds, 0 = only by size) bound
    what a crash can lose; ``max_bag_size`` (bytes) and ``max_bag_duration_s`` (log-time
    seconds) split the bag into ``<name>_0.mcap``, ``<name>_1.mcap`` … (0 = never), the
    split happening before the first message that would exceed them, as rosbag2 does;
    ``compression`` is the MCAP chunk compression: ``none``, ``zstd`` or ``lz4``;
    ``custom_data`` (strings) goes to metadata.yaml's ``custom_data``.

    Any failure to write raises :class:`BagWriteError`; after one, every further
    :meth:`write` raises too (nothing is dropped silently) and :attr:`unwritten` counts the
    messages that are not in the bag. What reached the file before stays recoverable with
    ``flapping-sil recover``. Not thread-safe: call it from one thread.
    """

    def __init__(self, path: str | Path, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S, max_bag_size: int = 0,
                 max_bag_duration_s: float = 0.0, compression: str = "none",
                 custom_data: Mapping[str, str] | None = None):
        self.path = Path(path)
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        for name, value, least in (("chunk_size", chunk_size, 1), ("max_bag_size", max_bag_size, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"{name} must be an integer number of bytes >= {least}, got {value!r}")
        for name, value in (("flush_interval_s", flush_interval_s), ("max_bag_duration_s", max_bag_duration_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number of seconds >= 0 (0 = off), got {value!r}")
        self.chunk_size = chunk_size
        self.flush_interval_s = float(flush_interval_s)
        self.max_bag_size = max_bag_size
        self.max_bag_duration_ns = int(round(max_bag_duration_s * 1e9))
        self.compression = compression
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.unwritten = 0                        # accepted or offered messages not in the bag
        self._topics: dict[str, _Topic] = {}
        self._files: list[FileInfo] = []
        self._failure: BagWriteError | None = None
        self._closed = False
        if self.path.exists():
            raise BagWriteError(self.path, "already exists",
                                "Choose a new bag folder (rosbag2 never overwrites a bag)")
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagWriteError(self.path, f"cannot create the bag folder ({exc.strerror or exc})",
                                "Choose a bag path in a writable folder", exc.errno) from exc
        try:
            self._file = self._open_file()
        except OSError as exc:
            with contextlib.suppress(OSError):   # leave nothing half-made: the same path can be retried
                for leftover in self.path.iterdir():
                    leftover.unlink()
                self.path.rmdir()
            raise BagWriteError(self.path, f"cannot create its first file ({exc.strerror or exc})",
                                "Free space or choose another bag folder", exc.errno) from exc
        self._last_flush = time.monotonic()

    # -- public API --------------------------------------------------------------------------

    @property
    def file_name(self) -> str:
        """Name of the storage file being written."""
        return self._file.path.name

    @property
    def files(self) -> list[Path]:
        """The bag's storage files so far."""
        return [self.path / f.path for f in self._files]

    @property
    def pending(self) -> int:
        """Messages accepted but still in memory (what a crash now would lose)."""
        return self._file.open_chunk_messages

    @property
    def counts(self) -> dict[str, int]:
        """Messages per topic in the bag: in its files, or still in memory if no write has
        failed (after a failure, exactly those in the files)."""
        return {name: t.info.count for name, t in self._topics.items()}

    def add_topic(self, name: str, type_name: str, qos: Sequence[Mapping[str, Any]]) -> None:
        """Register a topic (idempotent for the same type; a different type is an error)."""
        self._check_open()
        if self._failure is not None:
            raise self._failure
        if name in self._topics:
            if self._topics[name].info.type != type_name:
                raise ValueError(f"topic {name} is already in the bag as {self._topics[name].info.type}, "
                                 f"not {type_name}; one topic has one type")
            return
        profiles = [copy.deepcopy(dict(q)) for q in qos]
        digest = type_hash(type_name)
        topic = _Topic(TopicInfo(name, type_name, profiles, digest), schema_text(type_name),
                       {"offered_qos_profiles": yaml.safe_dump(profiles, sort_keys=False),
                        "topic_type_hash": digest})
        self._topics[name] = topic
        self._guarded(lambda: self._register(topic))

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Append one serialized (CDR) message: log time = receive time, publish time = source time."""
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise ValueError(f"topic {topic} is not in the bag; call add_topic({topic!r}, type, qos) first")
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"{topic}: data must be the serialized (CDR) bytes, got {type(data).__name__}; "
                            "serialize it first (rclpy.serialization.serialize_message)")
        for name, value in (("log_time_ns", log_time_ns), ("publish_time_ns", publish_time_ns)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << 64:
                raise ValueError(f"{topic}: {name} must be an integer number of ns in [0, 2**64), got {value!r}")
        if self._failure is not None:
            self.unwritten += 1
            raise BagWriteError(self._failure.path, self._failure.reason,
                                "The bag stopped at an earlier write error; this message was not written. "
                                "Close the writer and run 'flapping-sil recover " + str(self.path) + "'",
                                self._failure.errno, 1)
        if self._should_split(log_time_ns):
            self._guarded(self._split)
        sequence = t.info.count
        t.info.count += 1        # counted as in the chunk at once: a failure takes it back off (_guarded)
        self._guarded(lambda: self._file.add_message(t.channel_id, data, log_time_ns, publish_time_ns, sequence))
        if self.flush_interval_s and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Finish the open chunk and hand it to the OS (it then survives a crash of this process)."""
        self._check_open()
        if self._failure is not None:
            raise self._failure
        self._guarded(self._file.flush)
        self._last_flush = time.monotonic()

    def metadata(self) -> dict[str, Any]:
        """The bag's metadata.yaml content as of now."""
        return bag_metadata([t.info for t in self._topics.values()], self._files, self.custom_data)

    def close(self) -> Path:
        """Finish the MCAP (the rosbag2 record, summary) and write metadata.yaml.

        After a write error the file is left as it is (recoverable) and the error is raised
        again, so a caller that only closes still learns of it.
        """
        if self._closed:
            if self._failure is not None:
                raise self._failure
            return self.path
        self._closed = True
        if self._failure is not None:
            self._file.sink.close()
            raise self._failure
        text = dump_metadata(self.metadata())
        self._guarded(lambda: self._file.finish(text))
        try:
            write_metadata_yaml(self.path, text)
        except BagWriteError as exc:
            self._failure = exc
            raise
        return self.path

    # -- internals ---------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed; open a new BagWriter to record more")

    def _open_file(self) -> McapFile:
        file = McapFile(self.path / f"{self.path.name}_{len(self._files)}.mcap", self.chunk_size, self.compression)
        self._files.append(file.info)
        return file

    def _register(self, topic: _Topic) -> None:
        ids = self._file.schema_ids
        if topic.info.type not in ids:
            ids[topic.info.type] = self._file.add_schema(topic.info.type, "ros2msg", topic.schema.encode())
        topic.channel_id = self._file.add_channel(topic.info.name, ids[topic.info.type], topic.channel_metadata)

    def _should_split(self, log_time: int) -> bool:
        info = self._file.info
        if info.count == 0:
            return False
        if self.max_bag_size and self._file.size() >= self.max_bag_size:
            return True
        return bool(self.max_bag_duration_ns) and info.start is not None and \
            log_time - info.start > self.max_bag_duration_ns

    def _split(self) -> None:
        """Close the current file (with the metadata so far) and continue in the next one."""
        self._file.finish(dump_metadata(self.metadata()))
        self._file = self._open_file()
        for topic in self._topics.values():
            self._register(topic)

    def _guarded(self, action: Callable[[], None]) -> None:
        """Run a file operation; an OS error becomes a BagWriteError that counts what it lost."""
        try:
            action()
        except OSError as exc:
            lost = self._file.open_chunk_messages
            self.unwritten += lost
            by_channel = {t.channel_id: t for t in self._topics.values()}
            for channel_id, n in self._file.open_chunk_channels.items():
                by_channel[channel_id].info.count -= n
            self._file.open_chunk_messages = 0
            self._file.open_chunk_channels = {}
            self._failure = BagWriteError(
                self._file.path, exc.strerror or str(exc),
                "Messages written before are kept: close the writer, free space or fix the path, and run "
                f"'flapping-sil recover {self.path}' to make a valid bag of them", exc.errno, lost)
            raise self._failure from exc
