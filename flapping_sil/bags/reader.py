"""Read a rosbag2 bag (MCAP storage) without rclpy: its metadata, raw or decoded messages.

Decoding uses the ``ros2msg`` schemas stored in the bag itself (mcap_ros2's decoder), so
any bag — this project's, a converted flight log, a user's — is readable without the
message packages installed. Decoded messages are plain namespaces with the ROS field
names (``msg.header.stamp.sec``, ``msg.pose.pose.position.x``).

Every file's CRCs are checked before its first message is read (``check_crc``, on by
default; :mod:`flapping_sil.bags.integrity`): a damaged file is refused with a line per
damaged chunk, never read into wrong values.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterable, Iterator

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from flapping_sil.bags.integrity import DECODE_ERRORS, find_damage


class BagError(RuntimeError):
    """A bag that cannot be read as asked; the message says which file and what to do."""


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    log_time: int          # ns, receive time
    publish_time: int      # ns, source time
    data: bytes            # CDR


def mcap_files(bag: str | Path) -> list[Path]:
    """The storage files of a bag folder in recording order (or a bare .mcap file)."""
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag folder or file")
    if bag.is_file():
        return [bag]
    meta = bag / "metadata.yaml"
    if meta.is_file():
        info = read_metadata(bag)
        files = [bag / p for p in info.get("relative_file_paths", [])]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{bag}: metadata.yaml lists files that are missing: {', '.join(missing)}")
        if files:
            return files
    files = sorted(bag.glob("*.mcap"), key=_split_index)
    if not files:
        raise BagError(f"{bag}: no .mcap file; is this a rosbag2 bag folder?")
    return files


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem.rsplit("_", 1)
    return (int(stem[1]), path.name) if len(stem) == 2 and stem[1].isdigit() else (-1, path.name)


def mcap_file(bag: str | Path) -> Path:
    """The first storage file of a bag folder (or the file itself)."""
    return mcap_files(bag)[0]


def read_metadata(bag: str | Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag folder's metadata.yaml."""
    path = Path(bag) / "metadata.yaml"
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise BagError(f"{path}: missing; if the recording crashed, run 'flapping-sil recover {bag}'") from None
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise BagError(f"{path}: no 'rosbag2_bagfile_information' key; not a rosbag2 metadata file")
    return data["rosbag2_bagfile_information"]


def check_file(path: Path, bag: str | Path) -> None:
    """Refuse a storage file whose CRCs show damage, naming each damaged part."""
    damage = find_damage(path)
    if damage:
        raise BagError("\n".join(map(str, damage)) + f"\nrun 'flapping-sil recover {bag}' to salvage "
                       "the intact chunks")


def _messages(bag: str | Path, topics: Iterable[str] | None, check_crc: bool) -> Iterator[tuple[Path, Any, Any, Any]]:
    """(file, schema, channel, message) of every message, in log-time order, file after file."""
    wanted = None if topics is None else list(topics)
    for path in mcap_files(bag):
        if check_crc:
            check_file(path, bag)
        with open(path, "rb") as f:
            try:
                for schema, channel, message in make_reader(f).iter_messages(topics=wanted, log_time_order=True):
                    yield path, schema, channel, message
            except BagError:
                raise
            except DECODE_ERRORS as exc:
                raise BagError(f"{path}: unreadable MCAP ({type(exc).__name__}: {exc}); if the recording "
                               f"crashed or is damaged, run 'flapping-sil recover {bag}'") from None


def iter_raw(bag: str | Path, topics: Iterable[str] | None = None, check_crc: bool = True) -> Iterator[BagMessage]:
    """Every message (optionally only ``topics``) in log-time order, file after file;
    ``check_crc``: refuse a damaged file first (see the module doc)."""
    for _, schema, channel, message in _messages(bag, topics, check_crc):
        yield BagMessage(channel.topic, schema.name if schema else "", message.log_time,
                         message.publish_time, message.data)


def read_topic(bag: str | Path, topic: str, check_crc: bool = True) -> Iterator[tuple[int, bytes]]:
    """(log time [ns], serialized message) of every message on ``topic``, in log-time order."""
    for m in iter_raw(bag, [topic], check_crc):
        yield m.log_time, m.data


def iter_decoded(bag: str | Path, topics: Iterable[str] | None = None, check_crc: bool = True
                 ) -> Iterator[tuple[BagMessage, SimpleNamespace]]:
    """Like :func:`iter_raw`, with each message decoded from the bag's own schema."""
    factory = DecoderFactory()
    decoders: dict[tuple[Path, str], Any] = {}
    for path, schema, channel, message in _messages(bag, topics, check_crc):
        key = (path, channel.topic)
        if key not in decoders:
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise BagError(f"{path}: topic {channel.topic}: cannot decode encoding "
                               f"{channel.message_encoding!r} with schema "
                               f"{schema.encoding if schema else None!r} (need cdr + ros2msg)")
            decoders[key] = decoder
        raw = BagMessage(channel.topic, schema.name, message.log_time, message.publish_time, message.data)
        try:
            decoded = decoders[key](message.data)
        except DECODE_ERRORS as exc:
            raise BagError(f"{path}: topic {channel.topic}: a message logged at {message.log_time} ns does not "
                           f"decode as {schema.name} ({type(exc).__name__}: {exc}); the file may be damaged: "
                           f"run 'flapping-sil recover {bag}'") from None
        yield raw, decoded


def stamp_ns(msg: SimpleNamespace) -> int:
    """A decoded message's header stamp in ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
