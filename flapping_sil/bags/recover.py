"""Rebuild a valid rosbag2 bag from a crashed recording.

A recording killed mid-way (SIGKILL, power cut, full disk) leaves MCAP files without
summary and footer — seeking readers, rosbags and ``mcap info`` refuse them — and no or a
stale ``metadata.yaml``. Every record before the cut is intact, so :func:`recover` reads
each damaged file front to back (``mcap.stream_reader.StreamReader``, which raises at the
cut), writes its schemas, channels (with their QoS and type-hash metadata) and messages
(original log time, publish time and sequence) into a new MCAP with summary, indexes and
the ``rosbag2`` record, and regenerates ``metadata.yaml`` from what the files hold.

A complete file whose CRCs show damage (:mod:`flapping_sil.bags.integrity`) is rebuilt
too: every intact chunk is taken (located through the chunk indexes, so damage in one
chunk does not hide the rest), a damaged chunk is dropped whole (a failed CRC says some
byte is wrong, not which message), and the report says what was lost — per topic, how
many messages and over which log-time span (the file's statistics and the chunk's
message indexes say).

Nothing is deleted: a damaged ``<file>.mcap`` is rebuilt next to itself and only then
renamed, the original kept as ``<file>.mcap.crashed`` (an old metadata.yaml as
``metadata.yaml.crashed``). Complete, intact files of a split bag are kept as they are.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Message, MessageIndex, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary

from flapping_sil.bags.integrity import DECODE_ERRORS, Damage, find_damage
from flapping_sil.bags.reader import BagError
from flapping_sil.bags.writer import (DEFAULT_CHUNK_SIZE, BagWriteError, FileInfo, McapFile, TopicInfo,
                                      bag_metadata, dump_metadata, write_metadata_yaml)

MAGIC = b"\x89MCAP0\r\n"
_COMPRESSION_NAMES = {"": "none", "zstd": "zstd", "lz4": "lz4"}


@dataclass
class Loss:
    """Messages of one topic in damaged chunks: how many, and their log-time span [ns]."""

    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, count: int, first_ns: int, last_ns: int) -> None:
        self.count += count
        self.first_ns = first_ns if self.first_ns is None else min(self.first_ns, first_ns)
        self.last_ns = last_ns if self.last_ns is None else max(self.last_ns, last_ns)


@dataclass
class RecoveryReport:
    """What :func:`recover` did: per topic, messages taken from damaged files (``recovered``),
    in the whole bag (``total``) and lost in damaged chunks (``lost``); which files were
    rebuilt, kept or set aside, and each damaged chunk (``damaged``, one line each)."""

    bag: Path
    rebuilt: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)
    set_aside: list[str] = field(default_factory=list)      # damaged files with no message
    recovered: dict[str, int] = field(default_factory=dict)
    total: dict[str, int] = field(default_factory=dict)
    cut_bytes: int = 0                                     # bytes after the last complete record
    damaged: list[str] = field(default_factory=list)
    lost: dict[str, Loss] = field(default_factory=dict)
    start_ns: int = 0                                      # the bag's first log time, for spans in s
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"recovered {self.bag}: rebuilt {', '.join(self.rebuilt) or 'no file'}"
                 + (f"; kept {', '.join(self.kept)}" if self.kept else "")
                 + (f"; set aside {', '.join(self.set_aside)} (no messages)" if self.set_aside else "")]
        lines += [f"  {topic}: {self.recovered.get(topic, 0)} recovered, {n} in the bag"
                  for topic, n in self.total.items()]
        lines.append(f"  {sum(self.total.values())} messages in the bag"
                     + (f"; {self.cut_bytes} bytes of an unfinished last record dropped" if self.cut_bytes else ""))
        lines += [f"  damaged: {d}" for d in self.damaged]
        for topic, loss in self.lost.items():
            span = "" if loss.first_ns is None else (f", log time {(loss.first_ns - self.start_ns) / 1e9:.3f}–"
                                                      f"{(loss.last_ns - self.start_ns) / 1e9:.3f} s after the "
                                                      "bag's start")
            lines.append(f"  lost {topic}: {loss.count} messages in damaged chunks{span}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


@dataclass
class _Scan:
    """What one storage file holds."""

    path: Path
    complete: bool
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)    # channel id -> messages
    info: FileInfo = field(init=False)
    compression: str = "none"
    cut_bytes: int = 0
    damage: list[Damage] = field(default_factory=list)      # of a complete file: rebuilt from the rest
    lost: dict[int, Loss] = field(default_factory=dict)     # channel id -> messages in damaged chunks
    summary: Summary | None = None                          # a complete file's, to find its chunks

    def __post_init__(self) -> None:
        self.info = FileInfo(self.path.name)


def recover(bag: str | Path) -> RecoveryReport:
    """Make ``bag`` (a rosbag2 folder with MCAP storage) a valid bag again; see the module doc.

    Raises :class:`BagError` for a path that is not a bag, a bag that needs no recovery,
    and files with nothing to recover; :class:`BagWriteError` if the rebuilt files cannot
    be written (the originals are then untouched).
    """
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag folder")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag folder; pass the folder that holds the .mcap file(s)")
    _finish_interrupted_swaps(bag)
    files = sorted(bag.glob("*.mcap"), key=_file_order)
    if not files:
        raise BagError(f"{bag}: no .mcap file; not a rosbag2 bag folder (MCAP storage)")
    if all(path.stat().st_size == 0 for path in files):
        raise BagError(f"{bag}: {', '.join(p.name for p in files)} empty (0 bytes); the recording "
                       "stopped before writing anything, there is nothing to recover")
    scans = [_scan(path) for path in files]
    with_messages = [s for s in scans if sum(s.counts.values())]
    if not with_messages:
        damage = [str(d) for s in scans for d in s.damage]
        raise BagError(f"{bag}: the recording holds no complete message "
                       f"({', '.join(s.path.name for s in scans)}); there is nothing to recover"
                       + "".join(f"\n{line}" for line in damage))
    if all(s.complete for s in scans) and _metadata_matches(bag, scans):
        raise BagError(f"{bag}: every file is complete and intact (CRCs checked) and metadata.yaml "
                       "matches them; the bag needs no recovery")

    report = RecoveryReport(bag)
    custom = _custom_data(bag, scans)
    topics: dict[str, TopicInfo] = {}
    infos: list[FileInfo] = []
    plans: list[tuple[_Scan, Path, str]] = []
    for scan in scans:
        report.damaged += map(str, scan.damage)
        for channel_id, loss in scan.lost.items():
            channel = scan.channels.get(channel_id)
            report.lost.setdefault(channel.topic if channel else f"channel {channel_id}", Loss()).add(
                loss.count, loss.first_ns, loss.last_ns)
        if not sum(scan.counts.values()):
            report.set_aside.append(scan.path.name)
            continue
        for channel_id, n in scan.counts.items():
            channel = scan.channels[channel_id]
            topics.setdefault(channel.topic, _topic_info(scan, channel)).count += n
            if not scan.complete:
                report.recovered[channel.topic] = report.recovered.get(channel.topic, 0) + n
        for channel in scan.channels.values():   # topics registered but still silent
            topics.setdefault(channel.topic, _topic_info(scan, channel))
        infos.append(scan.info)
        if scan.complete:
            report.kept.append(scan.path.name)
        else:
            report.rebuilt.append(scan.path.name)
            report.cut_bytes += scan.cut_bytes
            # its rosbag2 record holds what is known up to this file, as rosbag2 writes it
            so_far = [TopicInfo(t.name, t.type, t.qos, t.hash, t.count) for t in topics.values()]
            plans.append((scan, scan.path.with_name(scan.path.name + ".recovering"),
                          dump_metadata(bag_metadata(so_far, list(infos), custom))))
    try:
        for scan, tmp, text in plans:
            _rebuild(scan, tmp, text)
    except BagWriteError:
        for _, tmp, _ in plans:          # the ones rebuilt before: leave nothing behind
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise
    for scan, tmp, _ in plans:
        os.replace(scan.path, scan.path.with_name(scan.path.name + ".crashed"))
        os.replace(tmp, scan.path)
    for name in report.set_aside:
        os.replace(bag / name, bag / (name + ".crashed"))
    if (bag / "metadata.yaml").exists():
        os.replace(bag / "metadata.yaml", bag / "metadata.yaml.crashed")
        report.notes.append("the old metadata.yaml is kept as metadata.yaml.crashed")
    write_metadata_yaml(bag, dump_metadata(bag_metadata(list(topics.values()), infos, custom)))
    report.total = {name: t.count for name, t in topics.items()}
    report.start_ns = min([i.start for i in infos if i.start is not None]
                          + [loss.first_ns for loss in report.lost.values() if loss.first_ns is not None])
    for name in report.total:
        report.recovered.setdefault(name, 0)
    return report


def _finish_interrupted_swaps(bag: Path) -> None:
    """A recovery stopped between its two renames leaves X.mcap.crashed and a complete
    X.mcap.recovering but no X.mcap: put the rebuilt file in place."""
    for tmp in bag.glob("*.mcap.recovering"):
        target = tmp.with_suffix("")
        if not target.exists() and target.with_name(target.name + ".crashed").exists():
            os.replace(tmp, target)


def _file_order(path: Path) -> tuple[int, str]:
    """rosbag2 order: <bag>_0.mcap, <bag>_1.mcap, ... (then anything else by name)."""
    head, _, index = path.stem.rpartition("_")
    return (int(index), path.name) if head and index.isdigit() else (1 << 62, path.name)


def _topic_info(scan: _Scan, channel: Channel) -> TopicInfo:
    schema = scan.schemas.get(channel.schema_id)
    if schema is None:
        raise BagError(f"{scan.path}: channel {channel.topic} refers to schema {channel.schema_id}, "
                       "which the file does not have; not a bag this tool can recover")
    try:
        qos = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "")) or []
    except yaml.YAMLError as exc:
        raise BagError(f"{scan.path}: channel {channel.topic}: offered_qos_profiles is not YAML ({exc})") from None
    return TopicInfo(channel.topic, schema.name, qos, channel.metadata.get("topic_type_hash", ""))


def _scan(path: Path) -> _Scan:
    size = path.stat().st_size
    if size == 0:
        return _Scan(path, complete=False)
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise BagError(f"{path}: not an MCAP file (no MCAP magic); not a rosbag2 MCAP bag")
        f.seek(-8, os.SEEK_END)
        if size >= 16 and f.read(8) == MAGIC:
            f.seek(0)
            try:
                summary = make_reader(f).get_summary()
            except DECODE_ERRORS:
                summary = None
            if summary is not None and summary.statistics is not None:
                damage = find_damage(path)
                if not damage:
                    return _complete(path, summary)
                if all(d.part != "summary" for d in damage) and summary.chunk_indexes:
                    return _salvage(path, f, summary, damage)
        f.seek(0)
        return _stream(path, f, size)


def _complete(path: Path, summary: Summary) -> _Scan:
    stats = summary.statistics
    scan = _Scan(path, complete=True, schemas=dict(summary.schemas), channels=dict(summary.channels),
                 counts={cid: n for cid, n in stats.channel_message_counts.items() if n})
    scan.info = FileInfo(path.name, stats.message_start_time if stats.message_count else None,
                         stats.message_end_time if stats.message_count else 0, stats.message_count)
    return scan


def _salvage(path: Path, f: BinaryIO, summary: Summary, damage: list[Damage], out: McapFile | None = None) -> _Scan:
    """A complete file with damaged chunks: every message of its intact chunks (in file
    order; with ``out``, written there), and per channel what the damaged ones held."""
    scan = _Scan(path, complete=False, schemas=dict(summary.schemas), channels=dict(summary.channels),
                 damage=damage, summary=summary)
    schema_ids = {0: 0}
    channel_ids: dict[int, int] = {}
    if out is not None:
        for sid, schema in sorted(summary.schemas.items()):
            schema_ids[sid] = out.add_schema(schema.name, schema.encoding, schema.data)
        for cid, channel in sorted(summary.channels.items()):
            channel_ids[cid] = out.add_channel(channel.topic, schema_ids.get(channel.schema_id, 0), channel.metadata)
    bad = {d.offset for d in damage if d.part == "chunk"}
    for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
        if index.chunk_start_offset in bad:
            continue
        f.seek(index.chunk_start_offset + 1 + 8)
        chunk = Chunk.read(ReadDataStream(f))
        scan.compression = _COMPRESSION_NAMES.get(chunk.compression, "none")
        for r in breakup_chunk(chunk, validate_crc=True):
            if isinstance(r, Message):
                scan.counts[r.channel_id] = scan.counts.get(r.channel_id, 0) + 1
                scan.info.add(r.log_time)
                if out is not None:
                    out.add_message(channel_ids[r.channel_id], r.data, r.log_time, r.publish_time, r.sequence)
    _account_losses(scan, f, [i for i in summary.chunk_indexes if i.chunk_start_offset in bad])
    return scan


def _account_losses(scan: _Scan, f: BinaryIO, damaged: list[ChunkIndex]) -> None:
    """Per channel, the messages the damaged chunks held: as many as the file's statistics
    count beyond what was salvaged, over the span their message indexes give (else the
    chunks' spans)."""
    stats = scan.summary.statistics
    for cid, n in stats.channel_message_counts.items():
        missing = n - scan.counts.get(cid, 0)
        if missing <= 0:
            continue
        times = [t for index in damaged for t in _indexed_times(f, index, cid)]
        if len(times) != missing:       # indexes damaged too: the chunks' spans bound it
            holders = [i for i in damaged if cid in i.message_index_offsets] or damaged
            times = [min(i.message_start_time for i in holders), max(i.message_end_time for i in holders)]
        scan.lost.setdefault(cid, Loss()).add(missing, min(times), max(times))


def _indexed_times(f: BinaryIO, index: ChunkIndex, channel_id: int) -> list[int]:
    """Log times the message index of ``channel_id`` lists for a chunk ([] if unreadable)."""
    offset = index.message_index_offsets.get(channel_id)
    if offset is None:
        return []
    try:
        f.seek(offset + 1 + 8)
        record = MessageIndex.read(ReadDataStream(f))
    except DECODE_ERRORS:
        return []
    times = [t for t, _ in record.records]
    if record.channel_id != channel_id or any(not index.message_start_time <= t <= index.message_end_time
                                              for t in times):
        return []
    return times


def _stream(path: Path, f: BinaryIO, size: int, out: McapFile | None = None) -> _Scan:
    """Every complete record of a crashed file (or one whose summary is damaged), up to where
    it was cut or to the end of its data section; with ``out``, also write them into that
    file (schemas, channels, messages with their times and sequence). A whole chunk whose
    CRC fails is skipped, its losses counted from the message indexes that follow it."""
    scan = _Scan(path, complete=False)
    schema_ids: dict[int, int] = {0: 0}
    channel_ids: dict[int, int] = {}
    reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
    good = 8                           # bytes up to the end of the last complete record
    skipped: Chunk | None = None       # the damaged chunk whose message indexes may follow
    try:
        for record in reader.records:
            if isinstance(record, DataEnd):
                good = size            # the data section is whole; what follows is the summary
                break
            inner: list = [record]
            if isinstance(record, MessageIndex) and skipped is not None:
                if record.records:
                    times = [t for t, _ in record.records]
                    scan.lost.setdefault(record.channel_id, Loss()).add(len(times), min(times), max(times))
                inner = []
            else:
                skipped = None
            if isinstance(record, Chunk):
                scan.compression = _COMPRESSION_NAMES.get(record.compression, "none")
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except DECODE_ERRORS as exc:   # a whole but damaged chunk: skip it, keep the rest
                    origin = scan.info.start if scan.info.start is not None else record.message_start_time
                    scan.damage.append(Damage(path, "chunk", f"{type(exc).__name__}: {exc}",
                                              good, 0, 0, record.message_start_time,
                                              record.message_end_time, origin))
                    skipped, inner = record, []
            for r in inner:
                if isinstance(r, Schema):
                    scan.schemas[r.id] = r
                    if out is not None:
                        schema_ids[r.id] = out.add_schema(r.name, r.encoding, r.data)
                elif isinstance(r, Channel):
                    scan.channels[r.id] = r
                    if out is not None:
                        channel_ids[r.id] = out.add_channel(r.topic, schema_ids.get(r.schema_id, 0), r.metadata)
                elif isinstance(r, Message):
                    if r.channel_id not in scan.channels:
                        raise BagError(f"{path}: a message on channel {r.channel_id} comes before that "
                                       "channel; not a bag this tool can recover")
                    scan.counts[r.channel_id] = scan.counts.get(r.channel_id, 0) + 1
                    scan.info.add(r.log_time)
                    if out is not None:
                        out.add_message(channel_ids[r.channel_id], r.data, r.log_time, r.publish_time, r.sequence)
            good = f.tell()
    except DECODE_ERRORS:
        pass                           # the cut: everything before it has been taken
    scan.cut_bytes = max(0, size - good)
    return scan


def _rebuild(scan: _Scan, target: Path, metadata_text: str) -> None:
    """Write the intact records of a damaged file into ``target`` as a complete MCAP; on
    failure nothing of ``target`` is left."""
    out: McapFile | None = None
    try:
        if target.exists():
            target.unlink()    # left by an interrupted earlier recovery
        out = McapFile(target, DEFAULT_CHUNK_SIZE, scan.compression)
        with open(scan.path, "rb") as f:
            if scan.summary is not None:
                _salvage(scan.path, f, scan.summary, scan.damage, out)
            else:
                _stream(scan.path, f, scan.path.stat().st_size, out)
        out.finish(metadata_text)
    except OSError as exc:
        if out is not None:
            out.sink.close()
        with contextlib.suppress(OSError):
            target.unlink()
        raise BagWriteError(target, exc.strerror or str(exc),
                            "The damaged files are untouched; free space and run the recovery again",
                            exc.errno) from exc


def _custom_data(bag: Path, scans: list[_Scan]) -> dict[str, str]:
    """The recording's ``custom_data``: from the old metadata.yaml, else from the ``rosbag2``
    record of the last complete file (a crashed file has none yet)."""
    texts = []
    if (bag / "metadata.yaml").is_file():
        texts.append((bag / "metadata.yaml").read_text())
    for scan in reversed(scans):
        if scan.complete:
            with open(scan.path, "rb") as f:
                texts += [m.metadata.get("serialized_metadata", "") for m in make_reader(f).iter_metadata()
                          if m.name == "rosbag2"]
            break
    for text in texts:
        try:
            custom = yaml.safe_load(text)["rosbag2_bagfile_information"]["custom_data"]
        except (yaml.YAMLError, KeyError, TypeError):
            continue
        if isinstance(custom, dict):
            return {str(k): str(v) for k, v in custom.items()}
    return {}


def _metadata_matches(bag: Path, scans: list[_Scan]) -> bool:
    """Whether metadata.yaml lists exactly these files with their message counts."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        listed = {f["path"]: f["message_count"] for f in info["files"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return False
    return listed == {s.path.name: sum(s.counts.values()) for s in scans} and \
        info.get("relative_file_paths") == [s.path.name for s in scans]
