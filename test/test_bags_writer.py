"""BagWriter: crash-loss bound under SIGKILL, split by size and duration, compression,
write errors (EFBIG, impossible paths), bad options.

The helpers at the top (the SIL graph's topics, real serialized messages of their types
and a type-independent fingerprint of a decoded message) are shared with
test_bags_recover.py and test_bags_interop.py.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml
from mcap.reader import make_reader

from flapping_sil.bags.reader import iter_decoded, iter_raw, read_metadata
from flapping_sil.bags.writer import BagWriteError, BagWriter, qos_profile

TICK_HZ = 512
MOCAP_HZ = 200
TICK_NS = 1_000_000_000 // TICK_HZ
T0 = 1_797_000_000_000_000_000            # a 2026 wall-clock epoch, ns
TEST_DIR = Path(__file__).resolve().parent

# topic -> (type, published every tick?)   (the logger node's topic set)
GRAPH_TOPICS = {
    "/clock": ("rosgraph_msgs/msg/Clock", True),
    "/imu": ("sensor_msgs/msg/Imu", True),
    "/ground_truth": ("nav_msgs/msg/Odometry", True),
    "/actuator_state": ("sensor_msgs/msg/JointState", True),
    "/mocap/tick": ("std_msgs/msg/UInt64MultiArray", True),
    "/pilot/setpoint": ("flapping_sil/msg/PilotSetpoint", True),
    "/autopilot/actuator_cmd": ("flapping_sil/msg/ActuatorCommand", True),
    "/autopilot/status": ("flapping_sil/msg/AutopilotStatus", True),
    "/mocap/odometry": ("nav_msgs/msg/Odometry", False),
}
MESSAGES_PER_S = sum(TICK_HZ if per_tick else MOCAP_HZ for _, per_tick in GRAPH_TOPICS.values())


def topic_qos(topic: str) -> list[dict[str, Any]]:
    if topic == "/clock":
        return [qos_profile(depth=200)]
    return [qos_profile(depth=200, durability="transient_local")]


def mocap_at(k: int) -> bool:
    """Whether a 200 Hz mocap sample falls in tick k (the sample clock crosses a tick)."""
    return (k * MOCAP_HZ) // TICK_HZ != ((k - 1) * MOCAP_HZ) // TICK_HZ if k else True


def message(topic: str, k: int) -> Any:
    """A real message of the topic's type whose fields carry tick k."""
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import UInt64MultiArray

    from flapping_sil.msg import ActuatorCommand, AutopilotStatus, PilotSetpoint

    stamp = Time(sec=k // TICK_HZ, nanosec=(k % TICK_HZ) * TICK_NS)
    x = math.sin(0.01 * k)
    if topic == "/clock":
        return Clock(clock=stamp)
    if topic == "/imu":
        m = Imu()
        m.header.stamp, m.header.frame_id = stamp, "base_link"
        m.angular_velocity.y, m.linear_acceleration.z = x, 9.81 + x
        m.orientation.w = 1.0
        return m
    if topic in ("/ground_truth", "/mocap/odometry"):
        m = Odometry()
        m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, "world", "base_link"
        m.pose.pose.position.x, m.twist.twist.linear.x = 1e-3 * k, x
        return m
    if topic == "/actuator_state":
        # effort filled: rmw_serialize ends an empty trailing float64 sequence with 4 stray
        # bytes that rosbags rejects (messages taken off the wire do not have them)
        return JointState(header=m_header(stamp), name=["dihedral", "flapping_left", "flapping_right"],
                          position=[x, 2 * x, 3 * x], velocity=[float(k)] * 3, effort=[0.0, 0.0, 0.0])
    if topic == "/mocap/tick":
        return UInt64MultiArray(data=[k, k + 1])
    if topic == "/pilot/setpoint":
        return PilotSetpoint(header=m_header(stamp), mode=0, pitch=x, dihedral=0.1, frequency=17.0, tick=k)
    if topic == "/autopilot/actuator_cmd":
        return ActuatorCommand(header=m_header(stamp), dihedral=x, frequency_left=17.0, frequency_right=17.5, tick=k)
    return AutopilotStatus(header=m_header(stamp), tick=k, pitch_setpoint=x, pitch_ref=x, command_raw=2 * x,
                           saturated=bool(k % 2), attitude_source="estimator")


def m_header(stamp: Any) -> Any:
    from std_msgs.msg import Header
    return Header(stamp=stamp, frame_id="base_link")


def tick_messages(k: int) -> Iterator[tuple[str, bytes, int]]:
    """(topic, CDR bytes, log time) of every message of tick k, in the graph's order."""
    from rclpy.serialization import serialize_message

    for topic, (_, per_tick) in GRAPH_TOPICS.items():
        if per_tick or mocap_at(k):
            yield topic, serialize_message(message(topic, k)), T0 + k * TICK_NS


def fingerprint(topic: str, m: Any) -> tuple:
    """The values a message carries, read by field name: equal for an rclpy message and
    for the same message decoded by rosbags or mcap_ros2."""
    if topic == "/clock":
        return (m.clock.sec, m.clock.nanosec)
    if topic == "/mocap/tick":
        return tuple(int(v) for v in m.data)
    if topic in ("/tf", "/tf_static"):
        return tuple((t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id, t.child_frame_id,
                      t.transform.translation.x, t.transform.rotation.y) for t in m.transforms)
    stamp = (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id)
    if topic == "/imu":
        return stamp + (m.angular_velocity.y, m.linear_acceleration.z, m.orientation.w)
    if topic in ("/ground_truth", "/mocap/odometry"):
        return stamp + (m.child_frame_id, m.pose.pose.position.x, m.twist.twist.linear.x)
    if topic == "/actuator_state":
        return stamp + (tuple(m.name), tuple(float(v) for v in m.position), tuple(float(v) for v in m.velocity))
    if topic == "/pilot/setpoint":
        return stamp + (m.mode, m.pitch, m.dihedral, m.frequency, m.tick)
    if topic == "/autopilot/actuator_cmd":
        return stamp + (m.dihedral, m.frequency_left, m.frequency_right, m.tick)
    if topic == "/diagnostics":
        return stamp + tuple((s.name, s.message) for s in m.status)
    return stamp + (m.tick, m.pitch_setpoint, m.pitch_ref, m.command_raw, bool(m.saturated), m.attitude_source)


def expected(ticks: int) -> dict[str, list[tuple]]:
    """Per topic, the fingerprints of ticks 0..ticks-1 in order."""
    out: dict[str, list[tuple]] = {t: [] for t in GRAPH_TOPICS}
    for k in range(ticks):
        for topic, (_, per_tick) in GRAPH_TOPICS.items():
            if per_tick or mocap_at(k):
                out[topic].append(fingerprint(topic, message(topic, k)))
    return out


def record(path: Path, ticks: int, **options: Any) -> Path:
    """A bag of ``ticks`` ticks of the graph's topics, written with ``options``."""
    writer = BagWriter(path, **options)
    for topic, (type_name, _) in GRAPH_TOPICS.items():
        writer.add_topic(topic, type_name, topic_qos(topic))
    for k in range(ticks):
        for topic, data, t in tick_messages(k):
            writer.write(topic, data, t, t - 1000)
    return writer.close()


def counts(bag: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in iter_raw(bag):
        out[m.topic] = out.get(m.topic, 0) + 1
    return out


def decoded(bag: Path) -> dict[str, list[tuple]]:
    """Per topic, the fingerprints of the bag's messages in log-time order."""
    out: dict[str, list[tuple]] = {}
    for raw, msg in iter_decoded(bag):
        out.setdefault(raw.topic, []).append(fingerprint(raw.topic, msg))
    return out


# -- crash safety ---------------------------------------------------------------------------

CRASH_CHILD = textwrap.dedent("""
    import os, signal, sys, time
    sys.path.insert(0, {test_dir!r})
    from test_bags_writer import GRAPH_TOPICS, TICK_HZ, tick_messages, topic_qos
    from flapping_sil.bags.writer import BagWriter
    ticks = {ticks}
    payload = [list(tick_messages(k)) for k in range(ticks)]    # serialize before the clock starts
    writer = BagWriter({bag!r}, **{options!r})
    for topic, (type_name, _) in GRAPH_TOPICS.items():
        writer.add_topic(topic, type_name, topic_qos(topic))
    start = time.monotonic()
    for k in range(ticks):                                       # paced like the real-time graph
        delay = start + k / TICK_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for topic, data, t in payload[k]:
            writer.write(topic, data, t, t)
    print(writer.pending, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
""")


def killed_recording(bag: Path, ticks: int, **options: Any) -> int:
    """Record ``ticks`` ticks at real-time pace in a subprocess that then SIGKILLs itself;
    return how many messages it had still in memory (its own count)."""
    code = CRASH_CHILD.format(test_dir=str(TEST_DIR), ticks=ticks, bag=str(bag), options=options)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    return int(proc.stdout.strip())


def test_sigkill_loses_at_most_one_second_of_the_graphs_messages(tmp_path: Path) -> None:
    from flapping_sil.bags.recover import recover

    ticks = int(2.3 * TICK_HZ)          # 2.3 s: several size- and time-finished chunks, then a kill
    pending = killed_recording(tmp_path / "bag", ticks)
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    report = recover(tmp_path / "bag")
    sent = {t: len(v) for t, v in expected(ticks).items()}
    got = counts(tmp_path / "bag")
    lost = sum(sent.values()) - sum(got.values())
    print(f"SIGKILL after {ticks} ticks ({sum(sent.values())} messages): lost {lost}, "
          f"{lost / MESSAGES_PER_S:.3f} s of the graph's messages")
    assert lost == pending                              # exactly the open chunk, nothing else
    assert 0 <= lost <= MESSAGES_PER_S                  # the policy: at most 1 s of data
    assert sum(report.recovered.values()) == sum(got.values())
    # what survived is each topic's first messages, in order, nothing skipped
    want = expected(ticks)
    for topic, fps in decoded(tmp_path / "bag").items():
        assert fps == want[topic][:len(fps)], topic


def test_without_periodic_flush_a_large_chunk_loses_more(tmp_path: Path) -> None:
    """The flush is what bounds the loss: with 4 MiB chunks and no flush, a 1.5 s recording
    is still entirely in memory when killed."""
    ticks = int(1.5 * TICK_HZ)
    pending = killed_recording(tmp_path / "bag", ticks, chunk_size=4 * 1024 * 1024, flush_interval_s=0.0)
    assert pending == sum(len(v) for v in expected(ticks).values())


# -- split ----------------------------------------------------------------------------------

def test_split_by_size_gives_complete_files_and_correct_metadata(tmp_path: Path) -> None:
    bag = record(tmp_path / "bag", 600, chunk_size=32 * 1024, max_bag_size=200 * 1024)
    info = read_metadata(bag)
    names = [f"bag_{i}.mcap" for i in range(len(info["files"]))]
    assert len(names) >= 3
    assert info["relative_file_paths"] == names == sorted(p.name for p in bag.glob("*.mcap"))
    want = expected(600)
    assert info["message_count"] == sum(len(v) for v in want.values())
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == \
        {t: len(v) for t, v in want.items()}
    total = 0
    for entry in info["files"]:
        path = bag / entry["path"]
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        stats = summary.statistics
        # every file is a full MCAP: all schemas and channels, its own statistics
        assert {c.topic for c in summary.channels.values()} == set(GRAPH_TOPICS)
        assert stats.message_count == entry["message_count"]
        assert stats.message_start_time == entry["starting_time"]["nanoseconds_since_epoch"]
        assert stats.message_end_time - stats.message_start_time == entry["duration"]["nanoseconds"]
        assert path.stat().st_size < 200 * 1024 + 64 * 1024      # the limit, overshot by < a chunk + summary
        total += entry["message_count"]
    assert total == info["message_count"]
    last = info["files"][-1]
    assert info["duration"]["nanoseconds"] == (last["starting_time"]["nanoseconds_since_epoch"]
                                               + last["duration"]["nanoseconds"] - T0)
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0


def test_split_by_duration_starts_a_file_at_the_first_message_past_the_limit(tmp_path: Path) -> None:
    bag = record(tmp_path / "bag", 1100, max_bag_duration_s=0.5)   # 2.15 s of ticks
    info = read_metadata(bag)
    starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in info["files"]]
    assert len(starts) == 5
    for a, b in zip(starts, starts[1:]):
        # a new file starts at the first tick more than 0.5 s after the previous start
        assert b - a == (int(0.5e9) // TICK_NS + 1) * TICK_NS
    for f in info["files"]:
        assert f["duration"]["nanoseconds"] <= 0.5e9
    assert counts(bag) == {t: len(v) for t, v in expected(1100).items()}


def test_each_split_file_carries_the_metadata_known_when_it_was_closed(tmp_path: Path) -> None:
    bag = record(tmp_path / "bag", 400, max_bag_duration_s=0.3)
    info = read_metadata(bag)
    for i, entry in enumerate(info["files"]):
        with open(bag / entry["path"], "rb") as f:
            records = [m for m in make_reader(f).iter_metadata() if m.name == "rosbag2"]
        assert len(records) == 1
        inner = yaml.safe_load(records[0].metadata["serialized_metadata"])["rosbag2_bagfile_information"]
        assert inner["relative_file_paths"] == info["relative_file_paths"][:i + 1]
        assert inner["files"][i] == entry
    assert inner == info       # the last file's record is the whole bag


# -- compression ----------------------------------------------------------------------------

@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_are_smaller_and_read_back_the_same(tmp_path: Path, compression: str) -> None:
    plain = record(tmp_path / "plain", 300)
    packed = record(tmp_path / compression, 300, compression=compression)
    with open(packed / f"{compression}_0.mcap", "rb") as f:
        chunks = list(make_reader(f).get_summary().chunk_indexes)
    assert chunks and all(c.compression == compression for c in chunks)
    assert next(packed.glob("*.mcap")).stat().st_size < 0.8 * next(plain.glob("*.mcap")).stat().st_size
    info = read_metadata(packed)
    assert info["compression_format"] == "" and info["compression_mode"] == ""   # storage-level, as rosbag2
    assert decoded(packed) == decoded(plain) == expected(300)   # bytes differ: CDR padding is not initialised


# -- options --------------------------------------------------------------------------------

@pytest.mark.parametrize("options, word", [
    ({"compression": "gzip"}, "compression"),
    ({"chunk_size": 0}, "chunk_size"),
    ({"chunk_size": 1.5}, "chunk_size"),
    ({"max_bag_size": -1}, "max_bag_size"),
    ({"flush_interval_s": float("nan")}, "flush_interval_s"),
    ({"max_bag_duration_s": -2.0}, "max_bag_duration_s"),
    ({"max_bag_duration_s": float("inf")}, "max_bag_duration_s"),
])
def test_bad_options_are_rejected_before_anything_is_created(tmp_path: Path, options: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        BagWriter(tmp_path / "bag", **options)
    assert not (tmp_path / "bag").exists()


def test_misuse_says_what_to_do(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "bag")
    writer.add_topic("/imu", "sensor_msgs/msg/Imu", [qos_profile()])
    with pytest.raises(ValueError, match="add_topic"):
        writer.write("/nope", b"\0\1\0\0", 1, 1)
    with pytest.raises(ValueError, match="already in the bag as sensor_msgs/msg/Imu"):
        writer.add_topic("/imu", "nav_msgs/msg/Odometry", [qos_profile()])
    with pytest.raises(ValueError, match="log_time_ns must be an integer"):
        writer.write("/imu", b"\0\1\0\0", float("nan"), 1)
    with pytest.raises(ValueError, match="publish_time_ns"):
        writer.write("/imu", b"\0\1\0\0", 1, -5)
    with pytest.raises(TypeError, match="serialize"):
        writer.write("/imu", "not bytes", 1, 1)
    writer.close()
    assert read_metadata(tmp_path / "bag")["message_count"] == 0      # nothing half-written
    with pytest.raises(ValueError, match="closed"):
        writer.write("/imu", b"\0\1\0\0", 1, 1)


# -- write errors ---------------------------------------------------------------------------

def test_existing_bag_is_never_overwritten(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagWriteError, match="already exists.*new bag folder"):
        BagWriter(tmp_path / "bag")


def test_path_under_a_regular_file_names_the_path_and_the_os_reason(tmp_path: Path) -> None:
    (tmp_path / "plain_file").write_text("not a folder")
    with pytest.raises(BagWriteError) as err:
        BagWriter(tmp_path / "plain_file" / "bag")
    assert str(tmp_path / "plain_file" / "bag") in str(err.value)
    assert "Not a directory" in str(err.value) and "writable folder" in str(err.value)


FULL_DISK_CHILD = textwrap.dedent("""
    import json, resource, signal, sys
    sys.path.insert(0, {test_dir!r})
    from test_bags_writer import GRAPH_TOPICS, tick_messages, topic_qos
    from flapping_sil.bags.writer import BagWriteError, BagWriter
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)            # so the OS answers EFBIG instead of killing
    resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
    writer = BagWriter({bag!r}, chunk_size=16 * 1024)
    for topic, (type_name, _) in GRAPH_TOPICS.items():
        writer.add_topic(topic, type_name, topic_qos(topic))
    accepted, errors, first = 0, 0, None
    for k in range(2000):
        for topic, data, t in tick_messages(k):
            try:
                writer.write(topic, data, t, t)
                accepted += 1
            except BagWriteError as exc:
                errors += 1
                first = first or {{"text": str(exc), "errno": exc.errno, "unwritten": exc.unwritten}}
    try:
        writer.close()
        closed = "no error"
    except BagWriteError as exc:
        closed = str(exc)
    print(json.dumps({{"accepted": accepted, "errors": errors, "first": first, "unwritten": writer.unwritten,
                      "close": closed, "counts": writer.counts}}))
""")


def test_file_size_limit_raises_counts_every_unwritten_message_and_stays_recoverable(tmp_path: Path) -> None:
    import errno
    import json

    from flapping_sil.bags.recover import recover

    bag = tmp_path / "bag"
    code = FULL_DISK_CHILD.format(test_dir=str(TEST_DIR), bag=str(bag), limit=300 * 1024)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    offered = sum(len(v) for v in expected(2000).values())
    assert out["first"]["errno"] == errno.EFBIG
    assert str(bag / "bag_0.mcap") in out["first"]["text"] and "File too large" in out["first"]["text"]
    assert "recover" in out["first"]["text"] and "recover" in out["close"]
    assert out["errors"] == offered - out["accepted"] > 0          # every later write raised
    assert out["first"]["unwritten"] > 0
    report = recover(bag)
    got = sum(counts(bag).values())
    # each message is either in the recovered bag or counted as unwritten
    assert got + out["unwritten"] == offered
    assert sum(report.recovered.values()) == got > 0
    # and the writer's count per topic is exactly what the file holds (not what it was given)
    assert {t: n for t, n in out["counts"].items() if n} == counts(bag)


RECOVER_CHILD = textwrap.dedent("""
    import resource, signal
    from flapping_sil.bags.recover import recover
    from flapping_sil.bags.writer import BagWriteError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
    try:
        recover({bag!r})
    except BagWriteError as exc:
        print(exc)
""")


def test_a_recovery_that_hits_a_full_disk_leaves_nothing_behind(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    killed_recording(bag, 300)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    proc = subprocess.run([sys.executable, "-c", RECOVER_CHILD.format(bag=str(bag), limit=100 * 1024)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "File too large" in proc.stdout and "untouched" in proc.stdout
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before      # no .recovering left, originals intact


def test_a_bag_whose_first_file_cannot_be_written_leaves_nothing_behind(tmp_path: Path) -> None:
    code = textwrap.dedent(f"""
        import resource, signal
        from flapping_sil.bags.writer import BagWriteError, BagWriter
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4, 4))     # not even the 8 magic bytes fit
        try:
            BagWriter({str(tmp_path / "bag")!r})
        except BagWriteError as exc:
            print(exc)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "cannot create its first file (File too large)" in proc.stdout and str(tmp_path / "bag") in proc.stdout
    assert not (tmp_path / "bag").exists()
