"""Bag replay: the schedule (timing, rate, offset, loop, selection, remapping, clock, QoS)
without ROS, then the replay node publishing a small bag into a subscriber."""

from __future__ import annotations

import io
import itertools
import json
import subprocess
import sys
import threading
import time
from contextlib import redirect_stderr
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import yaml
from mcap.writer import Writer

from flapping_sil.bags.reader import BagError
from flapping_sil.bags.replay import (QosSpec, ReplayOptions, message_class, node_arguments, parse_remap,
                                      plan_replay, playback_qos, read_summary)
from flapping_sil.bags.writer import BagWriter, qos_profile
from flapping_sil.cli.main import main as cli

T0 = 1_700_000_000_000_000_000   # log-time origin of the test bags [ns]
MS = 1_000_000


def write_bag(path: Path, topics: dict[str, tuple[str, list[int]]], qos=None, **writer_args) -> Path:
    """A bag whose messages are ``topic|index`` bytes at the given log-time offsets [ns]."""
    w = BagWriter(path, **writer_args)
    for name, (type_name, _) in topics.items():
        w.add_topic(name, type_name, [qos or qos_profile()])
    msgs = sorted((t, name, i) for name, (_, times) in topics.items() for i, t in enumerate(times))
    for t, name, i in msgs:
        w.write(name, f"{name}|{i}".encode(), T0 + t, T0 + t)
    w.close()
    return path


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    # /a every 100 ms from 0 to 1 s; /b at 50 ms and 550 ms
    return write_bag(tmp_path / "bag", {"/a": ("std_msgs/msg/String", [k * 100 * MS for k in range(11)]),
                                        "/b": ("std_msgs/msg/Int32", [50 * MS, 550 * MS])})


def raw_mcap(path: Path, type_name: str, metadata: dict[str, str] | None = None) -> Path:
    """A bare .mcap file with one channel, written without the project's writer."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(name=type_name, encoding="ros2msg", data=b"int32 x\n")
        cid = w.register_channel(topic="/thing", message_encoding="cdr", schema_id=sid, metadata=metadata or {})
        for k in range(3):
            w.add_message(channel_id=cid, log_time=T0 + k * MS, publish_time=T0 + k * MS, data=b"\0\1\0\0\7\0\0\0")
        w.finish()
    return path


# -- schedule -----------------------------------------------------------------------------

def test_events_keep_the_recorded_spacing_in_log_time_order(bag):
    events = list(plan_replay(bag).events())
    assert len(events) == 13
    assert [e.due_s for e in events] == sorted(e.due_s for e in events)
    a = [e for e in events if e.topic == "/a"]
    assert [e.data for e in a] == [f"/a|{i}".encode() for i in range(11)]
    assert np.allclose([e.due_s for e in a], np.arange(11) * 0.1, atol=1e-12)
    assert [e.due_s for e in events if e.topic == "/b"] == pytest.approx([0.05, 0.55])
    assert events[1].topic == "/b"     # interleaved by time, not grouped by topic


@pytest.mark.parametrize("rate", [0.5, 2.0, 7.0])
def test_rate_scales_every_gap(bag, rate):
    plan = plan_replay(bag, ReplayOptions(rate=rate))
    due = [e.due_s for e in plan.events() if e.topic == "/a"]
    assert np.allclose(np.diff(due), 0.1 / rate, atol=1e-12)
    assert plan.pass_s == pytest.approx(1.0 / rate)


def test_start_offset_skips_the_first_seconds_and_keeps_relative_timing(bag):
    plan = plan_replay(bag, ReplayOptions(start_offset_s=0.3))
    events = list(plan.events())
    assert events[0].data == b"/a|3" and events[0].due_s == pytest.approx(0.0)
    assert [e.data for e in events if e.topic == "/b"] == [b"/b|1"]
    assert [e.due_s for e in events if e.topic == "/b"] == pytest.approx([0.25])
    # the offset counts from the bag's start, not from the selected topic's first message
    only_b = list(plan_replay(bag, ReplayOptions(topics=("/b",))).events())
    assert only_b[0].due_s == pytest.approx(0.05)


def test_loop_repeats_the_window_back_to_back(bag):
    plan = plan_replay(bag, ReplayOptions(loop=True, start_offset_s=0.2, rate=2.0))
    one = list(plan_replay(bag, ReplayOptions(start_offset_s=0.2, rate=2.0)).events())
    events = list(itertools.islice(plan.events(), 3 * len(one)))
    assert plan.pass_s == pytest.approx(0.4)
    for p in range(3):
        passed = events[p * len(one):(p + 1) * len(one)]
        assert [e.data for e in passed] == [e.data for e in one]
        assert all(e.pass_index == p for e in passed)
        assert np.allclose([e.due_s for e in passed], [e.due_s + p * 0.4 for e in one], atol=1e-9)


def test_clock_carries_the_bag_time_being_played(bag):
    plan = plan_replay(bag, ReplayOptions(clock_hz=20.0, rate=2.0, start_offset_s=0.1))
    events = list(plan.events())
    clock = [e for e in events if e.topic == "/clock"]
    assert len(clock) == 10      # wall 0 .. 0.45 s at 20 Hz: bag 0.1 .. 1.0 s
    assert np.allclose([e.due_s for e in clock], np.arange(10) * 0.05)
    assert [e.bag_time_ns for e in clock] == [T0 + 100 * MS + k * 100 * MS for k in range(10)]
    assert all(e.data is None for e in clock)
    # a tick comes before the message due at the same moment (viewers get the time first)
    first = [e.topic for e in events if e.due_s == 0.0]
    assert first == ["/clock", "/a"]


def test_clock_in_a_loop_jumps_back_without_a_duplicate_tick(bag):
    plan = plan_replay(bag, ReplayOptions(clock_hz=10.0, loop=True))
    clock = [e for e in itertools.islice(plan.events(), 60) if e.topic == "/clock"]
    times = [(e.bag_time_ns - T0) // MS for e in clock]
    assert times[:12] == [0, 100, 200, 300, 400, 500, 600, 700, 800, 900, 0, 100]
    assert np.all(np.diff([e.due_s for e in clock]) > 0)


def test_multi_file_bags_replay_across_their_files(tmp_path):
    path = write_bag(tmp_path / "split", {"/a": ("std_msgs/msg/String", [k * 100 * MS for k in range(20)])},
                     max_bag_duration_s=0.5)
    assert len(list(path.glob("*.mcap"))) > 1
    events = list(plan_replay(path).events())
    assert [e.data for e in events] == [f"/a|{i}".encode() for i in range(20)]
    assert read_summary(path).topics["/a"].message_count == 20


# -- selection and remapping -----------------------------------------------------------------

def test_topic_selection_regex_exclude_and_remap(bag):
    assert set(plan_replay(bag, ReplayOptions(topics=("/b",))).topics) == {"/b"}
    assert set(plan_replay(bag, ReplayOptions(regex="/[ab]")).topics) == {"/a", "/b"}
    assert set(plan_replay(bag, ReplayOptions(regex="/", topics=("/a",))).topics) == {"/a"}  # whole name
    assert set(plan_replay(bag, ReplayOptions(exclude=("/a",))).topics) == {"/b"}
    plan = plan_replay(bag, ReplayOptions(remap=parse_remap(["/a:=/robot/a"])))
    assert plan.topics["/a"].out_name == "/robot/a"
    assert {e.topic for e in plan.events()} == {"/robot/a", "/b"}


@pytest.mark.parametrize("options, needle", [
    (ReplayOptions(topics=("/nope",)), "no topic /nope in the bag (topics: /a, /b)"),
    (ReplayOptions(regex="/c.*"), "leaves no topic"),
    (ReplayOptions(regex="(["), "topic regex"),
    (ReplayOptions(exclude=("/a", "/b")), "leaves no topic"),
    (ReplayOptions(remap={"/a": "/b"}), "two bag topics would be published on /b"),
    (ReplayOptions(rate=0.0), "rate 0.0"),
    (ReplayOptions(rate=float("nan")), "rate nan"),
    (ReplayOptions(start_offset_s=-1.0), "must be >= 0"),
    (ReplayOptions(start_offset_s=2.0), "past the bag's end (it lasts 1.000 s)"),
    (ReplayOptions(loop=True, start_offset_s=1.0), "nothing to loop"),
    (ReplayOptions(clock_hz=float("inf")), "clock rate"),
])
def test_bad_options_fail_clearly(bag, options, needle):
    with pytest.raises(BagError) as err:
        plan_replay(bag, options)
    assert needle in str(err.value)


@pytest.mark.parametrize("item", ["/a=/b", "/a:=", "a:=/b", "/a:=/b c", "/a:=//b"])
def test_malformed_remaps_fail_clearly(item):
    with pytest.raises(BagError, match="expected /old/topic:=/new/topic"):
        parse_remap([item])


def test_a_recorded_clock_and_the_replay_clock_cannot_share_clock(tmp_path):
    path = write_bag(tmp_path / "clocked", {"/clock": ("rosgraph_msgs/msg/Clock", [0, 10 * MS])})
    with pytest.raises(BagError, match=r"exclude it \(--exclude /clock\) or remap it"):
        plan_replay(path, ReplayOptions(clock_hz=50.0))
    assert plan_replay(path, ReplayOptions(clock_hz=50.0, remap={"/clock": "/bag_clock"}))
    assert plan_replay(path).topics["/clock"].out_name == "/clock"   # the recorded clock alone is fine


# -- QoS and types -------------------------------------------------------------------------------

def test_qos_comes_from_the_recorded_offer(tmp_path):
    offered = qos_profile(depth=200, durability="transient_local")
    path = write_bag(tmp_path / "q", {"/a": ("std_msgs/msg/String", [0, MS])}, qos=offered)
    assert plan_replay(path).topics["/a"].qos == QosSpec("keep_last", 200, "reliable", "transient_local")
    best = qos_profile(depth=5, reliability="best_effort")
    path = write_bag(tmp_path / "q2", {"/a": ("std_msgs/msg/String", [0, MS])}, qos=best)
    assert plan_replay(path).topics["/a"].qos == QosSpec("keep_last", 5, "best_effort", "volatile")


def test_mixed_offers_replay_with_what_every_original_reader_matches():
    mixed = [qos_profile(depth=10, durability="transient_local"),
             qos_profile(depth=50, reliability="best_effort", durability="transient_local")]
    assert playback_qos(mixed) == QosSpec("keep_last", 50, "best_effort", "transient_local")
    # older rosbag2 versions stored rmw enum integers
    assert playback_qos([{"history": 1, "depth": 7, "reliability": 2, "durability": 1}]) == \
        QosSpec("keep_last", 7, "best_effort", "transient_local")
    assert playback_qos([]) == QosSpec()
    with pytest.raises(BagError, match="offered QoS reliability 'sometimes' is unknown"):
        playback_qos([{"reliability": "sometimes"}], "bag: topic /a")
    with pytest.raises(BagError, match="depth -1"):
        playback_qos([{"depth": -1}])


def test_unknown_policies_count_as_not_said_and_system_default_stays_with_the_middleware():
    unknown = {"history": "unknown", "depth": 0, "reliability": "unknown", "durability": "unknown",
               "liveliness": "unknown"}
    assert playback_qos([unknown]) == QosSpec()                      # nothing known: ROS's default
    assert playback_qos([unknown, {"reliability": "best_effort", "durability": "transient_local"}]) == \
        QosSpec(reliability="best_effort", durability="transient_local")
    assert playback_qos([{"reliability": "system_default"}, {"reliability": "reliable"}]).reliability == "reliable"
    assert playback_qos([{"durability": "best_available", "history": 3, "depth": 7}]) == \
        QosSpec("keep_last", 7, durability="transient_local")
    with pytest.raises(BagError, match="offered QoS history 'sometimes' is unknown"):
        playback_qos([{"history": "sometimes"}])


def test_topics_without_stored_qos_get_the_ros_default(tmp_path):
    path = raw_mcap(tmp_path / "bare.mcap", "std_msgs/msg/Int32")
    assert plan_replay(path).topics["/thing"].qos == QosSpec("keep_last", 10, "reliable", "volatile")


def test_qos_falls_back_to_metadata_yaml(tmp_path):
    folder = tmp_path / "folder"
    folder.mkdir()
    raw_mcap(folder / "folder_0.mcap", "std_msgs/msg/Int32")
    profile = qos_profile(depth=33, reliability="best_effort")
    (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 9, "relative_file_paths": ["folder_0.mcap"], "topics_with_message_count": [
            {"topic_metadata": {"name": "/thing", "type": "std_msgs/msg/Int32", "offered_qos_profiles": [profile]},
             "message_count": 3}]}}))
    assert plan_replay(folder).topics["/thing"].qos == QosSpec("keep_last", 33, "best_effort", "volatile")


def test_message_classes_resolve_and_unknown_types_name_the_missing_package(tmp_path, bag):
    from std_msgs.msg import Int32, String

    plan = plan_replay(bag)
    assert message_class(plan.topics["/a"]) is String and message_class(plan.topics["/b"]) is Int32
    unknown = plan_replay(raw_mcap(tmp_path / "u.mcap", "no_such_pkg/msg/Thing")).topics["/thing"]
    with pytest.raises(BagError, match="message package 'no_such_pkg'.*not installed.*--exclude /thing"):
        message_class(unknown)
    missing = plan_replay(raw_mcap(tmp_path / "m.mcap", "std_msgs/msg/NoSuchType")).topics["/thing"]
    with pytest.raises(BagError, match="has no message NoSuchType"):
        message_class(missing)


def test_a_changed_definition_is_refused(tmp_path):
    stale = plan_replay(raw_mcap(tmp_path / "h.mcap", "std_msgs/msg/Int32",
                                 {"topic_type_hash": "RIHS01_" + "0" * 64})).topics["/thing"]
    with pytest.raises(BagError, match="differs from the installed definition"):
        message_class(stale)


# -- bad bags ----------------------------------------------------------------------------------

def test_missing_corrupt_and_empty_bags_fail_clearly(tmp_path, bag):
    with pytest.raises(BagError, match="no such bag"):
        plan_replay(tmp_path / "nope")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(BagError, match="unreadable MCAP"):
        plan_replay(junk)
    data = (bag / "bag_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])       # a crashed recording: no summary, no footer
    with pytest.raises(BagError, match="recover"):
        plan_replay(cut)
    empty = BagWriter(tmp_path / "empty")
    empty.add_topic("/a", "std_msgs/msg/String", [qos_profile()])
    empty.close()
    with pytest.raises(BagError, match="holds no messages"):
        plan_replay(tmp_path / "empty")


# -- command line ----------------------------------------------------------------------------

def test_node_arguments_carry_regexes_and_lists_as_strings(bag):
    options = ReplayOptions(rate=2.0, regex=r"/[ab]\d*", topics=("/a",), remap={"/a": "/x"}, clock_hz=5.0)
    args = node_arguments(bag, options, 3.0)
    assert args[0] == "--ros-args"
    values = dict(a.split(":=", 1) for a in args[2::2])
    assert json.loads(values["topics_regex"]) == r"/[ab]\d*"
    assert json.loads(values["remap"]) == ["/a:=/x"] and json.loads(values["topics"]) == ["/a"]
    assert json.loads(values["rate"]) == 2.0 and json.loads(values["wait_for_subscribers_s"]) == 3.0
    assert "exclude" not in values      # an empty list has no ROS parameter type


def test_cli_reports_bad_bags_and_options_before_starting_ros(tmp_path, bag):
    for argv, needle in ((["replay", str(tmp_path / "nope")], "no such bag"),
                         (["replay", str(bag), "--topics", "/zzz"], "no topic /zzz"),
                         (["replay", str(bag), "--remap", "/a=/b"], "expected /old/topic:=/new/topic"),
                         (["replay", str(raw_mcap(tmp_path / "u.mcap", "no_such_pkg/msg/X"))], "no_such_pkg")):
        err = io.StringIO()
        with redirect_stderr(err):
            assert cli(argv) == 2
        assert needle in err.getvalue() and "Traceback" not in err.getvalue()


# -- the node, on real DDS --------------------------------------------------------------------

def test_node_refuses_a_missing_bag_with_a_configuration_error(tmp_path):
    out = subprocess.run([sys.executable, "-m", "flapping_sil.nodes.replay_node", "--ros-args",
                          "-p", f"bag:={tmp_path / 'nope'}"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "configuration error" in out.stderr and "no such bag" in out.stderr
    assert "Traceback" not in out.stderr


def replay_to(node, bag: Path, options: ReplayOptions, received: Callable[[], bool]) -> subprocess.CompletedProcess:
    """Run the replay node on ``bag`` while ``node`` (rclpy initialised) spins in a thread;
    wait up to 10 s after it ends until ``received()``; then destroy ``node`` and shut down."""
    import rclpy

    stop = threading.Event()

    def spin() -> None:
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        proc = subprocess.run([sys.executable, "-m", "flapping_sil.nodes.replay_node",
                               *node_arguments(bag, options, wait_for_subscribers_s=30.0)],
                              capture_output=True, text=True, timeout=120)
        deadline = time.monotonic() + 10
        while not received() and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        spinner.join()
        node.destroy_node()
        rclpy.shutdown()
    return proc


def test_replay_node_publishes_the_bag_with_its_timing(tmp_path):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Int32, String

    n, gap_ms = 40, 50
    path = tmp_path / "talk"
    w = BagWriter(path)
    w.add_topic("/chatter", "std_msgs/msg/String", [qos_profile(depth=100, durability="transient_local")])
    w.add_topic("/count", "std_msgs/msg/Int32", [qos_profile(depth=100)])
    for k in range(n):
        t = T0 + k * gap_ms * MS
        w.write("/chatter", serialize_message(String(data=f"hello {k}")), t, t)
        if k % 4 == 0:
            w.write("/count", serialize_message(Int32(data=k)), t + MS, t + MS)
    w.close()

    rclpy.init()
    node = rclpy.create_node("replay_test_listener")
    got: dict[str, list] = {"talk": [], "count": [], "clock": []}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(String, "/talk", lambda m, info: got["talk"].append(
        (m.data, info["source_timestamp"])), qos)
    node.create_subscription(Int32, "/count", lambda m: got["count"].append(m.data), qos)
    node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(
        m.clock.sec * 1_000_000_000 + m.clock.nanosec), qos)
    rate = 2.0
    options = ReplayOptions(rate=rate, remap={"/chatter": "/talk"}, clock_hz=40.0)
    proc = replay_to(node, path, options, lambda: len(got["talk"]) >= n)
    assert proc.returncode == 0, proc.stderr
    assert "replay done: 50 messages" in proc.stderr
    assert [data for data, _ in got["talk"]] == [f"hello {k}" for k in range(n)]   # all, in order, intact
    assert got["count"] == list(range(0, n, 4))
    # timing: recorded gap / rate, judged by the median (a loaded machine may delay a few)
    gaps = np.diff([stamp for _, stamp in got["talk"]]) * 1e-9
    assert np.median(gaps) == pytest.approx(gap_ms * 1e-3 / rate, rel=0.3)
    span = (got["talk"][-1][1] - got["talk"][0][1]) * 1e-9
    assert span >= 0.9 * (n - 1) * gap_ms * 1e-3 / rate      # never faster than asked
    # /clock: bag time, advancing, within the recording
    assert len(got["clock"]) >= 10 and got["clock"] == sorted(got["clock"])
    assert T0 <= got["clock"][0] and got["clock"][-1] <= T0 + (n - 1) * gap_ms * MS + MS


# -- rosbag2's own layout, and every bag this project writes --------------------------------------

RMW_INFINITE = {"sec": 9223372036, "nsec": 854775807}


def rosbag2_profile(**policies) -> dict:
    """One offered profile exactly as rosbag2 Jazzy/Kilted's recorder stores it for a
    discovered publisher (discovery cannot see history: ``unknown``, depth 0)."""
    profile = {"history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
               "deadline": dict(RMW_INFINITE), "lifespan": dict(RMW_INFINITE), "liveliness": "automatic",
               "liveliness_lease_duration": dict(RMW_INFINITE), "avoid_ros_namespace_conventions": False}
    profile.update(policies)
    return profile


ROSBAG2_TOPICS = {   # topic -> offered profiles, as rosbag2 writes them
    "/sensor": [rosbag2_profile(durability="transient_local")],
    "/system": [rosbag2_profile(history="system_default", reliability="system_default",
                                durability="system_default", liveliness="system_default",
                                deadline={"sec": 2147483647, "nsec": 4294967295})],   # the 32-bit infinite
    "/older": [{"history": 1, "depth": 5, "reliability": 2, "durability": 2, "liveliness": 1,   # rmw numbers
                "deadline": {"sec": 1, "nsec": 500000000}, "lifespan": {"sec": 0, "nsec": 0},
                "liveliness_lease_duration": {"sec": 0, "nsec": 0}, "avoid_ros_namespace_conventions": False}],
}


def rosbag2_bag(folder: Path) -> Path:
    """A bag in exactly rosbag2's layout, written without this project's writer: the QoS
    list as a YAML string in each channel's metadata and as a list in metadata.yaml."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from flapping_sil.bags.schemas import schema_text, type_hash

    folder.mkdir()
    digest = type_hash("std_msgs/msg/String")
    with open(folder / f"{folder.name}_0.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="rosbag2-like")
        sid = w.register_schema(name="std_msgs/msg/String", encoding="ros2msg",
                                data=schema_text("std_msgs/msg/String").encode())
        ids = {topic: w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid, metadata={
            "offered_qos_profiles": yaml.safe_dump(profiles, sort_keys=False), "topic_type_hash": digest})
            for topic, profiles in ROSBAG2_TOPICS.items()}
        for k in range(20):
            for topic, cid in ids.items():
                t = T0 + k * 10 * MS
                w.add_message(channel_id=cid, log_time=t, publish_time=t, sequence=k,
                              data=serialize_message(String(data=f"{topic} {k}")))
        w.finish()
    (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap", "duration": {"nanoseconds": 190 * MS},
        "starting_time": {"nanoseconds_since_epoch": T0}, "message_count": 60,
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic, "type": "std_msgs/msg/String", "serialization_format": "cdr",
                                "offered_qos_profiles": profiles, "type_description_hash": digest},
             "message_count": 20} for topic, profiles in ROSBAG2_TOPICS.items()],
        "compression_format": "", "compression_mode": "", "relative_file_paths": [f"{folder.name}_0.mcap"],
        "files": [{"path": f"{folder.name}_0.mcap", "starting_time": {"nanoseconds_since_epoch": T0},
                   "duration": {"nanoseconds": 190 * MS}, "message_count": 60}],
        "custom_data": {}, "ros_distro": "kilted"}}, sort_keys=False))
    return folder


def test_rosbag2s_offered_qos_layout_replays_with_sensible_rclpy_qos(tmp_path):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

    from flapping_sil.nodes.replay_node import qos_of

    topics = plan_replay(rosbag2_bag(tmp_path / "rosbag2")).topics
    # history unknown, depth 0 (what discovery reports): keep last, ROS's default depth
    assert topics["/sensor"].qos == QosSpec("keep_last", 10, "reliable", "transient_local", "automatic")
    system = topics["/system"].qos
    assert system == QosSpec("system_default", 10, "system_default", "system_default", "system_default")
    assert topics["/older"].qos == QosSpec("keep_last", 5, "best_effort", "volatile", "automatic",
                                           deadline_ns=1_500_000_000)
    rclpy_qos = qos_of(system)
    assert (rclpy_qos.history, rclpy_qos.reliability, rclpy_qos.durability, rclpy_qos.liveliness) == \
        (HistoryPolicy.SYSTEM_DEFAULT, ReliabilityPolicy.SYSTEM_DEFAULT, DurabilityPolicy.SYSTEM_DEFAULT,
         LivelinessPolicy.SYSTEM_DEFAULT)
    assert qos_of(topics["/older"].qos).deadline.nanoseconds == 1_500_000_000
    with pytest.raises(BagError, match=r"offered QoS deadline \{'sec': 1\} is not a duration"):
        playback_qos([rosbag2_profile(deadline={"sec": 1})], "bag: topic /a")


def _bag_of(kind: str, tmp_path: Path) -> Path:
    """A bag as each of the project's writers (and rosbag2) writes it."""
    if kind == "rosbag2-layout":
        return rosbag2_bag(tmp_path / "rosbag2")
    if kind == "writer-zstd-split":
        from test_bags_writer import record
        return record(tmp_path / "bag", 300, compression="zstd", max_bag_duration_s=0.2)
    if kind == "recovered":
        from flapping_sil.bags.recover import recover
        from test_bags_writer import killed_recording
        killed_recording(tmp_path / "bag", 300)
        recover(tmp_path / "bag")
        return tmp_path / "bag"
    if kind == "export":
        import dataclasses

        from flapping_sil.bags.export import export_run
        from flapping_sil.engine.batch import simulate
        from flapping_sil.engine.scenario import build_runs, load_scenario

        root = Path(__file__).resolve().parents[1]
        scenario = dataclasses.replace(load_scenario(root / "config/scenarios/step_30_nominal.yaml"), duration_s=0.2)
        runs = build_runs(scenario, repeats=1)
        results = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
        return export_run(results, 0, tmp_path / "bag", attitude_source=runs[0].autopilot.attitude_source)
    from flapping_sil.bags.dataverse import import_dataverse
    from test_dataverse import cells, flight, save
    mat = save(tmp_path / "nimble.mat", experiment001=cells(flight(0.5, seed=1)))
    return import_dataverse([mat], tmp_path / "out").bags[0].bag


@pytest.mark.parametrize("kind", ["rosbag2-layout", "writer-zstd-split", "recovered", "export", "dataverse"])
def test_every_kind_of_bag_replays_end_to_end(tmp_path, capfd, kind):
    bag = _bag_of(kind, tmp_path)
    plan = plan_replay(bag)
    assert cli(["replay", str(bag), "--rate", "20"]) == 0
    assert f"replay done: {plan.message_count} messages" in capfd.readouterr().err
