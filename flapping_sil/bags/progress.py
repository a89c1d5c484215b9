"""A recorder's progress through a lockstep run, read from the raw (serialized) messages.

The lockstep plant may run only ``RECORDER_LAG_TICKS`` ahead of what the recorder has
received (nodes/recorder_gate.py), so a recorder that falls behind holds the flight back
instead of losing what the writers' shallow histories no longer hold. Progress is a sim
time: the newest tick every per-tick topic of a robot has reached, in ns, so it means the
same to a recorder that joined late, and reading it costs two fixed-offset reads per
message, not a deserialization.

Where the time is, in CDR (after the 4-byte encapsulation header): every per-tick SIL
message but one starts with its stamp (``std_msgs/Header`` or ``rosgraph_msgs/Clock``:
int32 sec, uint32 nanosec); ``/mocap/tick`` (``std_msgs/UInt64MultiArray``, an empty
layout) carries the tick itself as ``data[0]``.
"""

from __future__ import annotations

import struct

from flapping_sil.engine.sim_clock import tick_ns

_LITTLE_ENDIAN = (0x00, 0x01), (0x00, 0x03)      # CDR_LE, PL_CDR_LE
_STAMP_LE, _STAMP_BE = struct.Struct("<iI"), struct.Struct(">iI")
# UInt64MultiArray with no dimensions: dim length, data_offset, data length (uint32 each),
# then data[0], aligned to 8 (offsets count from the end of the encapsulation header)
_FIRST_U64_LE, _FIRST_U64_BE = struct.Struct("<I4xI4xQ"), struct.Struct(">I4xI4xQ")


class ProgressError(ValueError):
    """A message whose time cannot be read (not the layout of a per-tick SIL message)."""


def stamp_ns(data: bytes) -> int:
    """The leading stamp (Header.stamp or Clock.clock) of a serialized message, in ns."""
    if len(data) < 12:
        raise ProgressError(f"{len(data)} bytes: too short for a stamped message")
    sec, nanosec = (_STAMP_LE if tuple(data[:2]) in _LITTLE_ENDIAN else _STAMP_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def first_uint64(data: bytes) -> int:
    """data[0] of a serialized ``std_msgs/UInt64MultiArray`` with an empty layout."""
    if len(data) < 28:
        raise ProgressError(f"{len(data)} bytes: too short for a UInt64MultiArray with data")
    dims, count, value = (_FIRST_U64_LE if tuple(data[:2]) in _LITTLE_ENDIAN else _FIRST_U64_BE).unpack_from(data, 4)
    if dims != 0 or count < 1:
        raise ProgressError(f"a UInt64MultiArray with {dims} dimensions and {count} values, not [tick, ...]")
    return value


class RecorderProgress:
    """The newest sim time [ns] every one of a robot's per-tick topics has reached.

    ``topics`` maps each topic to how its time is read: "stamp" or "tick" (``/mocap/tick``,
    converted with ``dt``). A topic that has sent nothing yet holds the progress at None."""

    def __init__(self, topics: dict[str, str], dt: float | None) -> None:
        if any(kind not in ("stamp", "tick") for kind in topics.values()):
            raise ValueError(f"a topic's time is read as 'stamp' or 'tick', not {sorted(set(topics.values()))}")
        if dt is None and "tick" in topics.values():
            raise ValueError("a tick topic needs the tick period dt")
        self.kinds = dict(topics)
        self.dt = dt
        self.latest: dict[str, int] = {}
        self.reported_ns = -1             # the last progress told (by the recorder that keeps this)

    def update(self, topic: str, data: bytes) -> None:
        """Note the time of ``topic``'s newest message (a message of the past is ignored)."""
        t = stamp_ns(data) if self.kinds[topic] == "stamp" else tick_ns(first_uint64(data), self.dt)
        if t > self.latest.get(topic, -1):
            self.latest[topic] = t

    @property
    def reached_ns(self) -> int | None:
        """The least of the topics' newest times; None until each has sent one."""
        if len(self.latest) < len(self.kinds):
            return None
        return min(self.latest.values())
