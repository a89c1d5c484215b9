"""Replaying a rosbag2 bag: which message goes out when, on which topic, with which QoS.

This is the plain-Python half of ``flapping-sil replay`` (the node only publishes what
this module schedules). A replay keeps the bag's log-time spacing, scaled by ``rate``:
a message logged at ``t`` goes out ``(t - t_first) / rate`` wall seconds after playback
starts, where ``t_first`` is the bag's start plus ``start_offset_s`` (as ``ros2 bag
play --start-offset``: the offset counts from the bag's first message on any topic, so
the selected topics keep their timing relative to the whole recording). With ``loop``,
passes follow each other back to back: pass ``p`` is shifted by ``p`` times the played
window (first kept message time to the bag's last message, over ``rate``).

Optional ``/clock`` (``clock_hz`` > 0): ticks at that wall rate carrying the bag time
being played (jumping back at each loop), for viewers running on sim time.

QoS per topic comes from the offered profiles the recorder stored (channel metadata,
else metadata.yaml), in any layout rosbag2 writes (:mod:`flapping_sil.bags.qos`):
reliable / transient local only if every recorded publisher offered it (so every
original reader still matches), history depth the largest offered; topics without
stored QoS get ROS's default (reliable, volatile, keep last 10).
"""

from __future__ import annotations

import heapq
import importlib
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from mcap.reader import make_reader

from flapping_sil.bags.qos import QosSpec, parse_profiles, playback_qos
from flapping_sil.bags.integrity import DECODE_ERRORS
from flapping_sil.bags.reader import BagError, check_file, iter_raw, mcap_files, read_metadata

CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"

@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag, from its storage summary."""

    name: str
    type: str
    message_count: int
    qos: QosSpec
    type_hash: str = ""


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds, without reading its messages: topics and log-time span [ns]."""

    path: Path
    topics: Mapping[str, TopicInfo]
    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


@dataclass(frozen=True)
class ReplayOptions:
    """What to replay and how (defaults: every topic, once, at the recorded speed)."""

    rate: float = 1.0
    start_offset_s: float = 0.0
    loop: bool = False
    topics: tuple[str, ...] = ()          # exact names; with ``regex``: either selects
    regex: str = ""                        # must match the whole topic name
    exclude: tuple[str, ...] = ()          # exact names, applied after selection
    remap: Mapping[str, str] = field(default_factory=dict)   # bag topic -> published topic
    clock_hz: float = 0.0                  # > 0: publish /clock at this wall rate
    check_crc: bool = True                 # refuse a damaged bag before playing (reader module doc)


@dataclass(frozen=True)
class ReplayTopic(TopicInfo):
    """A topic of the bag the replay publishes, and the name it publishes it on."""

    out_name: str = ""


@dataclass(frozen=True)
class ReplayEvent:
    """One publication: ``due_s`` wall seconds after playback starts.

    ``topic`` is the output topic (``/clock`` for clock ticks); ``data`` the stored CDR
    bytes, or None for a clock tick, whose time is ``bag_time_ns``.
    """

    due_s: float
    topic: str
    bag_time_ns: int
    data: bytes | None
    pass_index: int = 0


@dataclass(frozen=True)
class ReplayPlan:
    """A checked replay of one bag: topics to publish and the event schedule."""

    summary: BagSummary
    topics: Mapping[str, ReplayTopic]      # by bag topic name
    options: ReplayOptions

    @property
    def first_ns(self) -> int:
        """Bag time at which playback starts (bag start plus the start offset)."""
        return self.summary.start_ns + round(self.options.start_offset_s * 1e9)

    @property
    def pass_s(self) -> float:
        """Wall duration of one pass."""
        return (self.summary.end_ns - self.first_ns) * 1e-9 / self.options.rate

    @property
    def message_count(self) -> int:
        """Messages of one pass (at most; the offset skips some)."""
        return sum(t.message_count for t in self.topics.values())

    def due_s(self, log_time_ns: int, pass_index: int = 0) -> float:
        """Wall seconds after playback start at which a message logged then goes out."""
        return (log_time_ns - self.first_ns) * 1e-9 / self.options.rate + pass_index * self.pass_s

    def events(self) -> Iterator[ReplayEvent]:
        """Every publication in wall-time order (endless with ``loop``); clock ticks
        come before messages due at the same time."""
        p = 0
        while True:
            streams = [self._messages(p)]
            if self.options.clock_hz > 0:
                streams.append(self._clock(p))
            for _, event in heapq.merge(*streams, key=lambda item: item[0]):
                yield event
            p += 1
            if not self.options.loop:
                return

    def _messages(self, p: int) -> Iterator[tuple[tuple[float, int, int], ReplayEvent]]:
        # the plan checked every file's CRCs (unless told not to); each pass need not again
        for seq, m in enumerate(iter_raw(self.summary.path, list(self.topics), check_crc=False)):
            if m.log_time < self.first_ns:
                continue
            due = self.due_s(m.log_time, p)
            yield (due, 1, seq), ReplayEvent(due, self.topics[m.topic].out_name, m.log_time, m.data, p)

    def _clock(self, p: int) -> Iterator[tuple[tuple[float, int, int], ReplayEvent]]:
        period = 1.0 / self.options.clock_hz
        # looping: the next pass's first tick replaces this pass's closing one
        end = self.pass_s - 1e-12 if self.options.loop else self.pass_s + 1e-12
        k = 0
        while k * period <= end:
            wall = k * period
            bag_ns = self.first_ns + round(wall * self.options.rate * 1e9)
            due = wall + p * self.pass_s
            yield (due, 0, k), ReplayEvent(due, CLOCK_TOPIC, min(bag_ns, self.summary.end_ns), None, p)
            k += 1


def read_summary(bag: str | Path, check_crc: bool = True) -> BagSummary:
    """Topics (type, count, offered QoS, type hash) and the log-time span of a bag;
    ``check_crc``: first refuse a file whose CRCs show damage."""
    bag = Path(bag)
    files = mcap_files(bag)
    fallback = _metadata_topics(bag)
    topics: dict[str, TopicInfo] = {}
    start, end = None, None
    for path in files:
        try:
            with open(path, "rb") as f:
                summary = make_reader(f).get_summary()
        except BagError:
            raise
        except (*DECODE_ERRORS, OSError) as exc:
            raise BagError(f"{path}: unreadable MCAP ({type(exc).__name__}: {exc}); if the recording "
                           f"crashed, run 'flapping-sil recover {bag}'") from None
        if summary is None or summary.statistics is None:
            raise BagError(f"{path}: no summary section (an unfinished recording?); "
                           f"run 'flapping-sil recover {bag}' first")
        if check_crc:
            check_file(path, bag)
        stats = summary.statistics
        if stats.message_count:
            start = stats.message_start_time if start is None else min(start, stats.message_start_time)
            end = stats.message_end_time if end is None else max(end, stats.message_end_time)
        for cid, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            count = stats.channel_message_counts.get(cid, 0)
            if channel.topic in topics:
                old = topics[channel.topic]
                topics[channel.topic] = TopicInfo(old.name, old.type, old.message_count + count, old.qos,
                                                  old.type_hash)
                continue
            meta = fallback.get(channel.topic, {})
            profiles = channel.metadata.get("offered_qos_profiles")
            where = f"{path}: topic {channel.topic}"
            qos = playback_qos(parse_profiles(profiles or meta.get("offered_qos_profiles"), where), where)
            type_name = schema.name if schema is not None else str(meta.get("type", ""))
            if not type_name:
                raise BagError(f"{where}: no message type (no schema, not in metadata.yaml); cannot replay it")
            digest = channel.metadata.get("topic_type_hash") or str(meta.get("type_description_hash", ""))
            topics[channel.topic] = TopicInfo(channel.topic, type_name, count, qos, digest)
    if start is None:
        raise BagError(f"{bag}: the bag holds no messages")
    return BagSummary(bag, topics, int(start), int(end))


def _metadata_topics(bag: Path) -> dict[str, dict[str, Any]]:
    """topic -> topic_metadata of metadata.yaml (empty for a bare .mcap file)."""
    if bag.is_file() or not (bag / "metadata.yaml").is_file():
        return {}
    info = read_metadata(bag)
    found = {}
    for entry in info.get("topics_with_message_count") or []:
        meta = entry.get("topic_metadata", {}) if isinstance(entry, Mapping) else {}
        if isinstance(meta, Mapping) and "name" in meta:
            found[str(meta["name"])] = dict(meta)
    return found


def parse_remap(items: Iterable[str]) -> dict[str, str]:
    """``OLD:=NEW`` strings (absolute topic names) as a mapping."""
    remap: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not _is_topic(old) or not _is_topic(new):
            raise BagError(f"remap {item!r}: expected /old/topic:=/new/topic (absolute names)")
        if old in remap:
            raise BagError(f"remap {item!r}: {old} is remapped twice")
        remap[old] = new
    return remap


def _is_topic(name: str) -> bool:
    return re.fullmatch(r"(/[A-Za-z0-9_]+)+", name) is not None


def plan_replay(bag: str | Path, options: ReplayOptions = ReplayOptions()) -> ReplayPlan:
    """Check ``options`` against the bag and return the replay plan."""
    summary = read_summary(bag, options.check_crc)
    if not (math.isfinite(options.rate) and options.rate > 0):
        raise BagError(f"rate {options.rate!r}: must be a positive number (1.0 = recorded speed)")
    if not (math.isfinite(options.start_offset_s) and options.start_offset_s >= 0):
        raise BagError(f"start offset {options.start_offset_s!r} s: must be >= 0")
    if not (math.isfinite(options.clock_hz) and options.clock_hz >= 0):
        raise BagError(f"clock rate {options.clock_hz!r} Hz: must be >= 0 (0 = no /clock)")
    available = ", ".join(sorted(summary.topics))
    for name in (*options.topics, *options.exclude, *options.remap):
        if name not in summary.topics:
            raise BagError(f"{bag}: no topic {name} in the bag (topics: {available})")
    try:
        pattern = re.compile(options.regex) if options.regex else None
    except re.error as exc:
        raise BagError(f"topic regex {options.regex!r}: {exc}") from None
    selected = [t for t in summary.topics
                if (not options.topics and pattern is None) or t in options.topics
                or (pattern is not None and pattern.fullmatch(t))]
    selected = [t for t in selected if t not in options.exclude]
    if not selected:
        raise BagError(f"{bag}: the selection leaves no topic to replay (topics: {available})")
    topics = {}
    for name in selected:
        info = summary.topics[name]
        out = options.remap.get(name, name)
        topics[name] = ReplayTopic(name, info.type, info.message_count, info.qos, info.type_hash, out_name=out)
    outputs = [t.out_name for t in topics.values()]
    clash = sorted({o for o in outputs if outputs.count(o) > 1})
    if clash:
        raise BagError(f"two bag topics would be published on {clash[0]}; remap one of them elsewhere")
    if options.clock_hz > 0 and CLOCK_TOPIC in outputs:
        source = next(t.name for t in topics.values() if t.out_name == CLOCK_TOPIC)
        raise BagError(f"{bag}: the bag's own {source} would be replayed on /clock next to the replay "
                       f"clock; exclude it (--exclude {source}) or remap it (--remap {source}:=/bag_clock), "
                       f"or drop --clock to replay the recorded clock")
    offset_ns = round(options.start_offset_s * 1e9)
    if summary.start_ns + offset_ns > summary.end_ns:
        raise BagError(f"start offset {options.start_offset_s} s is past the bag's end "
                       f"(it lasts {summary.duration_s:.3f} s)")
    if options.loop and summary.start_ns + offset_ns == summary.end_ns:
        raise BagError(f"{bag}: nothing to loop: the played window lasts 0 s (lower the start offset)")
    return ReplayPlan(summary, topics, options)


def message_class(topic: ReplayTopic) -> type:
    """The installed Python message class of a replayed topic, checked against the type
    hash the bag recorded (a changed definition would misread the stored bytes)."""
    parts = topic.type.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise BagError(f"topic {topic.name}: type {topic.type!r} is not a message type like pkg/msg/Type")
    pkg, _, name = parts
    try:
        module = importlib.import_module(f"{pkg}.msg")
    except ImportError:
        raise BagError(f"topic {topic.name}: message package {pkg!r} (for {topic.type}) is not installed; "
                       f"install it (ros-kilted-{pkg.replace('_', '-')} or its colcon workspace) "
                       f"or leave the topic out (--exclude {topic.name})") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise BagError(f"topic {topic.name}: package {pkg} has no message {name}; the bag needs "
                       f"another version of {pkg}, or leave the topic out (--exclude {topic.name})")
    if topic.type_hash:
        from flapping_sil.bags.schemas import UnknownType, type_hash

        try:
            installed = type_hash(topic.type)
        except UnknownType:
            installed = ""
        if installed and installed != topic.type_hash:
            raise BagError(f"topic {topic.name}: the bag's {topic.type} (hash {topic.type_hash}) differs from "
                           f"the installed definition ({installed}); replay with the package version that "
                           f"recorded it, or leave the topic out (--exclude {topic.name})")
    return cls


def node_arguments(bag: str | Path, options: ReplayOptions, wait_for_subscribers_s: float = 0.0) -> list[str]:
    """``--ros-args`` of the replay node for ``options`` (values as JSON, which ROS reads
    as YAML, so regular expressions and lists arrive as strings)."""
    params: dict[str, Any] = {"bag": str(Path(bag).resolve()), "rate": float(options.rate),
                              "start_offset_s": float(options.start_offset_s), "loop": bool(options.loop),
                              "topics_regex": options.regex, "clock_hz": float(options.clock_hz),
                              "wait_for_subscribers_s": float(wait_for_subscribers_s),
                              "check_crc": bool(options.check_crc)}
    lists = {"topics": list(options.topics), "exclude": list(options.exclude),
             "remap": [f"{old}:={new}" for old, new in options.remap.items()]}
    params.update({name: items for name, items in lists.items() if items})  # [] has no ROS type
    args = ["--ros-args"]
    for name, value in params.items():
        args += ["-p", f"{name}:={json.dumps(value)}"]
    return args


def run_replay(bag: str | Path, options: ReplayOptions, wait_for_subscribers_s: float = 0.0) -> int:
    """``flapping-sil replay``: check the replay here (clear errors before any ROS
    start-up), then run the replay node until it ends; returns its exit status."""
    plan = plan_replay(bag, options)
    for topic in plan.topics.values():
        message_class(topic)
    cmd = [sys.executable, "-m", "flapping_sil.nodes.replay_node",
           *node_arguments(bag, options, wait_for_subscribers_s)]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    proc = subprocess.Popen(cmd, env=env)
    try:
        return proc.wait()
    except KeyboardInterrupt:  # the terminal's Ctrl-C reached the node too: let it finish
        return proc.wait()
