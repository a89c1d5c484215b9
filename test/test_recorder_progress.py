"""The recorder's back-pressure on the lockstep plant, apart from a running graph: reading
each per-tick message's time from its raw bytes (bags/progress.py) and the plant's gate
(nodes/step_gate.py). The graph test is test_graph.py's paused recorder."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import MultiArrayDimension, UInt64, UInt64MultiArray

from flapping_sil import topics
from flapping_sil.bags.progress import ProgressError, RecorderProgress, first_uint64, stamp_ns
from flapping_sil.engine.sim_clock import tick_ns
from flapping_sil.msg import ActuatorCommand, AutopilotStatus, PilotSetpoint
from flapping_sil.nodes import common
from flapping_sil.nodes.step_gate import RecorderGate

DT = 1 / 512


def stamped(cls, k: int) -> bytes:
    msg = cls()
    msg.header.stamp = common.stamp_of_tick(k, DT)
    return serialize_message(msg)


@pytest.mark.parametrize("cls", [Imu, ActuatorCommand, AutopilotStatus, PilotSetpoint])
def test_the_stamp_of_every_stamped_per_tick_message(cls):
    for k in (0, 1, 511, 512, 10**6 + 3):
        assert stamp_ns(stamped(cls, k)) == tick_ns(k, DT)


def test_the_clock_and_the_mocap_tick():
    assert stamp_ns(serialize_message(Clock(clock=common.stamp_of_tick(777, DT)))) == tick_ns(777, DT)
    assert first_uint64(serialize_message(UInt64MultiArray(data=[1234, 99]))) == 1234
    assert first_uint64(serialize_message(UInt64MultiArray(data=[2**63 + 5]))) == 2**63 + 5


def test_big_endian_cdr_is_read_too():
    assert stamp_ns(b"\x00\x00\x00\x00" + struct.pack(">iI", 3, 250)) == 3_000_000_250
    data = b"\x00\x00\x00\x00" + struct.pack(">III4xQ", 0, 0, 1, 42)
    assert first_uint64(data) == 42


def test_what_is_not_a_per_tick_message_is_an_error():
    with pytest.raises(ProgressError, match="too short"):
        stamp_ns(b"\x00\x01\x00\x00\x01")
    with pytest.raises(ProgressError, match="too short"):
        first_uint64(serialize_message(UInt64MultiArray(data=[])))
    laid_out = UInt64MultiArray(data=[1, 2, 3, 4])
    laid_out.layout.dim = [MultiArrayDimension(label="x", size=4, stride=4)]
    with pytest.raises(ProgressError, match="1 dimensions"):
        first_uint64(serialize_message(laid_out))


def test_progress_is_the_least_newest_time_over_the_topics():
    progress = RecorderProgress({"/imu": "stamp", "/mocap/tick": "tick"}, DT)
    progress.update("/imu", stamped(Imu, 40))
    assert progress.reached_ns is None                  # /mocap/tick has sent nothing yet
    progress.update("/mocap/tick", serialize_message(UInt64MultiArray(data=[38, 7])))
    assert progress.reached_ns == tick_ns(38, DT)
    progress.update("/mocap/tick", serialize_message(UInt64MultiArray(data=[45, 9])))
    assert progress.reached_ns == tick_ns(40, DT)
    progress.update("/imu", stamped(Imu, 12))          # an old one (a replay) does not go back
    assert progress.reached_ns == tick_ns(40, DT)
    with pytest.raises(ValueError, match="needs the tick period"):
        RecorderProgress({"/mocap/tick": "tick"}, None)
    with pytest.raises(ValueError, match="'stamp' or 'tick'"):
        RecorderProgress({"/imu": "header"}, DT)


class Graph:
    """The part of a node the gate uses: a subscription and the publishers of its topic."""

    def __init__(self) -> None:
        self.writers: list[bytes] = []
        self.callback = None

    def create_subscription(self, cls, topic, callback, qos):
        self.callback = callback
        return SimpleNamespace(topic_name="/" + topic)

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(endpoint_gid=gid) for gid in self.writers]

    def progress(self, gid: bytes, k: int) -> None:
        self.callback(UInt64(data=tick_ns(k, DT)), {"publisher_gid": {"data": list(gid)}})


def test_the_plant_runs_at_most_the_allowed_lag_ahead_of_the_recorder():
    graph = Graph()
    gate = RecorderGate(graph, DT, lag=100)
    ran = []
    assert not gate.hold(50, lambda: ran.append("early"))    # no recorder: nothing to wait for
    graph.writers = [b"logger"]
    assert not gate.hold(98, lambda: ran.append(98))         # tick 99 is within the lag of nothing
    assert gate.hold(99, lambda: ran.append(99))             # tick 100 needs tick 0 recorded
    gate.defer(lambda: ran.append("the next command"))
    assert gate.holding and ran == []
    graph.progress(b"logger", 0)
    assert ran == [99, "the next command"] and not gate.holding
    assert gate.hold(300, lambda: ran.append(300))
    graph.progress(b"logger", 200)                            # tick 301 needs 201
    assert gate.holding and "reach tick 201" in gate.awaited()
    graph.progress(b"logger", 201)
    assert ran[-1] == 300


def test_every_recorder_counts_until_it_leaves():
    graph = Graph()
    graph.writers = [b"first", b"second"]
    gate = RecorderGate(graph, DT, lag=topics.RECORDER_LAG_TICKS)
    k = 2 * topics.RECORDER_LAG_TICKS
    graph.progress(b"first", k)
    assert gate.hold(k, lambda: None)                         # the second has reported nothing
    graph.progress(b"second", 10)
    assert gate.holding                                       # and is far behind
    graph.writers = [b"first"]                                # the slow one left the graph
    gate.release()
    assert not gate.holding
