"""The recorder: topic selection, zero loss at the graph's full rate, signals, write failures, `record`."""

from __future__ import annotations

import io
import re
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from flapping_sil.bags.reader import iter_decoded, iter_raw, read_metadata  # noqa: E402
from flapping_sil import topics as sil_topics  # noqa: E402
from flapping_sil.cli.graph import run_graph  # noqa: E402
from flapping_sil.config import ConfigError  # noqa: E402
from flapping_sil.engine.scenario import load_scenario  # noqa: E402
from flapping_sil.msg import ActuatorCommand  # noqa: E402
from flapping_sil.nodes import common  # noqa: E402
from flapping_sil.nodes.logger_node import TOPICS, TopicSelection, qos_record, reader_qos  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "config" / "scenarios" / "step_30_nominal.yaml"
EXTRA_N = 50
#: A stream of thousands of messages to the standalone recorder, which nothing holds back:
#: deep enough to keep them all however slowly it reads (the lockstep history is 512 deep,
#: the plant waiting for the graph's recorder).
DEEP_QOS = QoSProfile(depth=8192, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def rosbags_read(bag: Path) -> dict[str, list]:
    """Every message of a bag, decoded by rosbags (the project's types registered from msg/)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    types = {}
    for path in sorted((ROOT / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"flapping_sil/msg/{path.stem}"))
    store.register(types)
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, _, raw in reader.messages():
            out[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))
    return out


class Side:
    """A node in this process (own context, spun in a thread) for publishers and listeners."""

    def __init__(self, name: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self, *publishers, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() < 1 for p in publishers):
            assert time.monotonic() < deadline, "the recorder never subscribed"
            time.sleep(0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def diagnostics_listener(side: Side) -> list:
    got: list = []
    side.node.create_subscription(DiagnosticArray, sil_topics.TOPIC_DIAGNOSTICS, got.append, common.DIAGNOSTICS_QOS)
    return got


# -- selection and QoS, no graph ------------------------------------------------------------

def test_default_selection_is_the_sil_graph():
    sel = TopicSelection.parse(None, "", "", "logger")
    assert all(sel.wants(t) for t in TOPICS)
    assert not sel.wants("/rosout") and not sel.wants("/other")
    no_diag = TopicSelection.parse(None, "", "^/diag", "logger")
    assert not no_diag.wants("/diagnostics") and no_diag.wants("/imu")


def test_explicit_topics_regex_and_exclude_combine():
    sel = TopicSelection.parse(["imu", "/cam/image"], "^/mocap/", "tick$", "logger")
    assert sel.wants("/imu") and sel.wants("/cam/image")       # a relative name is made absolute
    assert sel.wants("/mocap/odometry") and not sel.wants("/mocap/tick")
    assert not sel.wants("/clock") and not sel.wants("/ground_truth")


def test_a_namespaced_logger_selects_its_namespaces_topics():
    resolve = {"imu": "/nimble1/imu", "/clock": "/nimble1/clock"}.get
    sil = frozenset({"/nimble1/imu", "/nimble1/clock", "/diagnostics"})
    default = TopicSelection.parse(None, "", "", "logger", sil, resolve)
    assert default.wants("/nimble1/imu") and default.wants("/diagnostics")
    assert not default.wants("/imu") and not default.wants("/nimble2/imu")
    chosen = TopicSelection.parse(["imu", "/clock"], "", "", "logger", sil, resolve)
    assert chosen.topics == ("/nimble1/imu", "/nimble1/clock")     # relative names resolve in the namespace


@pytest.mark.parametrize("topics, regex, exclude, key", [
    (None, "([", "", "regex"), (None, "", "*x", "exclude"), (["/a b"], "", "", "topics"), ([""], "", "", "topics")])
def test_bad_selection_is_a_clear_configuration_error(topics, regex, exclude, key):
    with pytest.raises(ConfigError, match=key):
        TopicSelection.parse(topics, regex, exclude, "logger")


def test_reader_qos_matches_every_offer_and_keeps_all():
    reliable_tl = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    q = reader_qos([reliable_tl])
    assert (q.reliability, q.durability, q.history) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL,
                                                        HistoryPolicy.KEEP_ALL)
    q = reader_qos([reliable_tl, best_effort])    # one best-effort volatile writer: the reader must not ask more
    assert (q.reliability, q.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    record = qos_record(best_effort)
    assert record["reliability"] == "best_effort" and record["durability"] == "volatile"
    assert record["history"] == "keep_last" and record["depth"] == 5 and record["deadline"]["sec"] == 9223372036


# -- one nominal flight through the graph, recording everything ---------------------------------

@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """The nominal scenario flown through the graph at its full lockstep rate, the logger
    recording every topic by regex, plus two topics of this process it must discover."""
    bag = tmp_path_factory.mktemp("flight") / "bag"
    side = Side("recorder_test_extra")
    reliable = side.node.create_publisher(String, "/test/reliable", QoSProfile(
        depth=EXTRA_N, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
    best_effort = side.node.create_publisher(String, "/test/best_effort", QoSProfile(
        depth=3, reliability=ReliabilityPolicy.BEST_EFFORT))
    acked = []

    def publish_extra() -> None:
        side.wait_matched(reliable, best_effort, timeout_s=120)
        for i in range(EXTRA_N):
            reliable.publish(String(data=f"r{i}"))
            best_effort.publish(String(data=f"b{i}"))
            time.sleep(0.01)
        acked.append(reliable.wait_for_all_acked(Duration(seconds=10)))

    extra = threading.Thread(target=publish_extra)
    extra.start()
    log = io.StringIO()
    try:
        code = run_graph(NOMINAL, 0, bag=bag, log=log,
                         node_params={"logger": ["regex:=.*", "exclude:=^/(rosout|parameter_events)$"]})
        extra.join(timeout=30)
    finally:
        side.close()
    return SimpleNamespace(code=code, log=log.getvalue(), bag=bag, acked=acked,
                           n_ticks=load_scenario(NOMINAL).n_ticks, meta=read_metadata(bag))


def test_flight_loses_no_message_on_any_topic(flight):
    assert flight.code == 0, flight.log[-3000:]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in flight.meta["topics_with_message_count"]}
    # every SIL topic but the fault timeline (a run without faults has none)
    assert set(counts) == (set(TOPICS) - set(sil_topics.OPTIONAL_ROBOT_TOPICS)) | {"/test/reliable", "/test/best_effort"}
    # what the nodes published: one message per tick on every per-tick topic ...
    for topic, (_, _, per_tick) in TOPICS.items():
        if per_tick:
            assert counts[topic] == flight.n_ticks, (topic, counts[topic])
    # ... as many mocap samples as the mocap's own running total says it sent (the bag is
    # in receive order: a writer that matched the recorder late delivers its history late)
    ticks = sorted((int(m.data[0]), int(m.data[1])) for _, m in iter_decoded(flight.bag, [sil_topics.TOPIC_MOCAP_TICK]))
    assert [k for k, _ in ticks] == list(range(flight.n_ticks))
    assert counts[sil_topics.TOPIC_MOCAP] == ticks[-1][1] > 0
    # ... and the plant's one report (no rejected commands, no watchdog)
    diagnostics = [s for _, m in iter_decoded(flight.bag, [sil_topics.TOPIC_DIAGNOSTICS]) for s in m.status]
    assert [(s.name, s.message) for s in diagnostics] == [("/plant", "run complete")]
    assert "0 commands rejected" in flight.log
    assert re.search(r"real-time factor [0-9.]+", flight.log)      # lockstep: as fast as the graph goes
    assert flight.meta["message_count"] == sum(counts.values())


def test_discovered_topics_are_recorded_with_the_offered_qos(flight):
    assert flight.acked == [True]
    topics = {t["topic_metadata"]["name"]: t for t in flight.meta["topics_with_message_count"]}
    reliable, best_effort = topics["/test/reliable"], topics["/test/best_effort"]
    # published only once the recorder had matched: every reliable message is in the bag
    assert reliable["message_count"] == EXTRA_N
    assert [p["reliability"] for p in reliable["topic_metadata"]["offered_qos_profiles"]] == ["reliable"]
    assert [p["durability"] for p in reliable["topic_metadata"]["offered_qos_profiles"]] == ["volatile"]
    # a reliable reader would not match a best-effort writer at all
    assert best_effort["message_count"] > 0
    assert [p["reliability"] for p in best_effort["topic_metadata"]["offered_qos_profiles"]] == ["best_effort"]
    # the SIL's topics keep the QoS their publishers offer
    imu = topics[sil_topics.TOPIC_IMU]["topic_metadata"]["offered_qos_profiles"]
    assert [p["durability"] for p in imu] == [sil_topics.topic_qos(sil_topics.TOPIC_IMU, "lockstep").durability]


def test_flight_bag_reads_with_rosbags(flight):
    messages = rosbags_read(flight.bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in flight.meta["topics_with_message_count"]}
    assert {t: len(m) for t, m in messages.items()} == counts
    commands = messages[sil_topics.TOPIC_COMMAND]               # receive order: key by tick
    assert sorted(c.tick for c in commands) == list(range(flight.n_ticks))
    assert [m.data for m in messages["/test/reliable"]] == [f"r{i}" for i in range(EXTRA_N)]


def test_flight_bag_replays_flies_as_set_points_and_its_log_time_never_goes_back(flight, capfd):
    from flapping_sil.bags.replay import plan_replay
    from flapping_sil.cli.main import main
    from flapping_sil.engine.bag_setpoints import load_bag_setpoints
    from test_bags_interop import assert_log_time_monotonic

    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in flight.meta["topics_with_message_count"]}
    # stored as rosbag2 stores a discovered publisher: discovery does not announce history
    assert {p["history"] for p in topics[sil_topics.TOPIC_IMU]["offered_qos_profiles"]} == {"unknown"}
    plan = plan_replay(flight.bag)
    assert main(["replay", str(flight.bag), "--rate", "20"]) == 0          # today's main: exit 2
    assert f"replay done: {plan.message_count} messages" in capfd.readouterr().err
    setpoints = load_bag_setpoints(flight.bag, sil_topics.TOPIC_SETPOINT)
    assert len(setpoints.stamps_ns) == flight.n_ticks
    for name in flight.meta["relative_file_paths"]:
        assert_log_time_monotonic(flight.bag / name)


# -- stopping: SIGINT / SIGTERM finish the bag ----------------------------------------------------

def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "flapping_sil.cli.main", *args]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_recorder_with_a_valid_bag(tmp_path, sig):
    bag = tmp_path / "bag"
    proc = subprocess.Popen(_command("record", "-o", str(bag), "/test/ticks"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    side = Side("signal_test_publisher")
    try:
        pub = side.node.create_publisher(ActuatorCommand, "/test/ticks", DEEP_QOS)
        side.wait_matched(pub)
        k = 0
        signalled_at = None
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:   # stopped mid-stream
            pub.publish(ActuatorCommand(tick=k, dihedral=0.1 * k))
            k += 1
            if k == 1000:
                signalled_at = k
                proc.send_signal(sig)
            time.sleep(0.001)
        out, err = proc.communicate(timeout=30)
    finally:
        side.close()
        if proc.poll() is None:
            proc.kill()
    assert signalled_at == 1000
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    ticks = [m.tick for m in rosbags_read(bag)["/test/ticks"]]
    # everything published before the stop is there (what had arrived is written before
    # closing), in order, without a hole
    assert len(ticks) >= signalled_at and ticks == list(range(len(ticks)))
    assert read_metadata(bag)["message_count"] == len(ticks)
    assert re.search(rf"/test/ticks\s+{len(ticks)}\n", out), out


def test_record_refuses_an_existing_output(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    proc = subprocess.run(_command("record", "-o", str(bag)), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert str(bag) in proc.stderr and "exists" in proc.stderr and "Traceback" not in proc.stderr


def test_record_splits_and_compresses_as_asked(tmp_path):
    bag = tmp_path / "bag"
    proc = subprocess.Popen(_command("record", "-o", str(bag), "--regex", "^/test/", "--compression", "zstd",
                                     "--max-bag-size", "20000"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    side = Side("split_test_publisher")
    try:
        pub = side.node.create_publisher(ActuatorCommand, "/test/split", DEEP_QOS)
        side.wait_matched(pub)
        for k in range(3000):
            pub.publish(ActuatorCommand(tick=k))
            if k % 50 == 0:
                time.sleep(0.005)
        assert pub.wait_for_all_acked(Duration(seconds=10))
        proc.send_signal(signal.SIGINT)      # acknowledged = received: written before the bag closes
        out, err = proc.communicate(timeout=30)
    finally:
        side.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    meta = read_metadata(bag)
    assert len(meta["relative_file_paths"]) > 1
    assert [m.tick for _, m in iter_decoded(bag)] == list(range(3000))
    from mcap.reader import make_reader

    with open(bag / meta["relative_file_paths"][0], "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert chunks and all(c.compression == "zstd" for c in chunks)
    # a split, compressed recording of a discovered topic reads everywhere (rosbags, mcap, doctor)
    from test_bags_interop import check_all_fields_everywhere

    assert len(check_all_fields_everywhere(bag)["/test/split"]) == 3000


def test_a_recorder_that_starts_late_is_waited_for(tmp_path):
    """The nodes' first messages wait for the node named in wait_for_nodes: a logger that
    starts 3 s after the rest (longer than this whole flight takes) still records every
    tick, each topic in order."""
    from test_graph import short_scenario

    path = short_scenario(tmp_path, duration=1.0)
    n_ticks = load_scenario(path).n_ticks
    bag = tmp_path / "bag"
    log = io.StringIO()
    result: list[int] = []
    waiting = {name: ["wait_for_nodes:=[logger]"] for name in ("plant", "mocap", "pilot", "autopilot")}
    graph = threading.Thread(target=lambda: result.append(run_graph(path, 0, node_params=waiting, log=log)))
    graph.start()
    time.sleep(3.0)
    logger = subprocess.run([sys.executable, "-m", "flapping_sil.nodes.logger_node", "--ros-args",
                             "-p", f"scenario:={path}", "-p", f"bag:={bag}"], capture_output=True, text=True,
                            timeout=300)
    graph.join(timeout=300)
    assert result == [0] and logger.returncode == 0, log.getvalue()[-3000:] + logger.stdout + logger.stderr
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in read_metadata(bag)["topics_with_message_count"]}
    assert all(counts[topic] == n_ticks for topic, (_, _, per_tick) in TOPICS.items() if per_tick), counts
    # every writer waited for the logger in its own view of the graph: each topic in tick order
    ticks = {sil_topics.TOPIC_COMMAND: [m.tick for _, m in iter_decoded(bag, [sil_topics.TOPIC_COMMAND])],
             sil_topics.TOPIC_SETPOINT: [m.tick for _, m in iter_decoded(bag, [sil_topics.TOPIC_SETPOINT])],
             sil_topics.TOPIC_MOCAP_TICK: [int(m.data[0]) for _, m in iter_decoded(bag, [sil_topics.TOPIC_MOCAP_TICK])]}
    assert all(t == list(range(n_ticks)) for t in ticks.values()), {k: t[:5] for k, t in ticks.items()}
    # /tf_static went out when the plant started, 3 s before the logger: transient local, it is
    # still recorded, once; /tf (volatile) has every one of its ticks, as the plant waited for the match
    assert counts[sil_topics.TOPIC_TF_STATIC] == 1
    tf = [common.tick_of_stamp(m.transforms[0].header.stamp, 1 / 512) for _, m in iter_decoded(bag, [sil_topics.TOPIC_TF])]
    assert tf == list(range(0, n_ticks, 4))


def test_another_robots_tf_does_not_keep_the_recorder_open(tmp_path):
    """/tf is global: another robot's plant keeps publishing there after our flight ends.
    The logger still closes its bag by itself once its own run is done (not stopped by
    run's SIGINT), with the other robot's transforms recorded as heard."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    from test_graph import short_scenario

    path = short_scenario(tmp_path, duration=0.5)
    bag = tmp_path / "bag"
    side = Side("other_robot_tf")
    pub = side.node.create_publisher(TFMessage, sil_topics.TOPIC_TF, common.TF_QOS)
    stop = threading.Event()

    def other_robot() -> None:
        t = TransformStamped(child_frame_id="nimble2/base_link")
        t.header.frame_id = "nimble2/odom"
        while not stop.is_set():
            pub.publish(TFMessage(transforms=[t]))
            time.sleep(0.005)

    publisher = threading.Thread(target=other_robot)
    publisher.start()
    log = io.StringIO()
    try:
        code = run_graph(path, 0, bag=bag, log=log, grace_s=15.0)
    finally:
        stop.set()
        publisher.join()
        side.close()
    out = log.getvalue()
    assert code == 0, out[-3000:]
    assert "sending SIGINT to logger" not in out, out[-3000:]
    frames = {t.header.frame_id for _, m in iter_decoded(bag, [sil_topics.TOPIC_TF]) for t in m.transforms}
    assert frames == {"odom", "nimble2/odom"}


# -- write failures: reported, never silent ----------------------------------------------------------

def _file_size_limit(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # EFBIG instead of a killed process
    return apply


def test_full_disk_mid_flight_fails_the_graph_clearly(tmp_path):
    bag = tmp_path / "bag"
    side = Side("disk_full_listener")
    diagnostics = diagnostics_listener(side)
    try:
        proc = subprocess.run(_command("run", str(NOMINAL), "--bag", str(bag)), capture_output=True, text=True,
                              timeout=300, preexec_fn=_file_size_limit(2_000_000))
        time.sleep(0.5)
    finally:
        side.close()
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "logger exited with 4" in out, out[-3000:]
    assert re.search(rf"cannot write bag {re.escape(str(bag))}\S*: File too large", out), out[-3000:]
    assert "received ones were lost with the failed write" in out     # what is missing is said, not hidden
    # ... and exactly: the per-topic counts are what the file holds, the total with them
    in_file = re.search(r"(\d+) messages are in the file, (\d+) received ones were lost", out)
    listed = re.search(r"; in the file: (.*?)(;|$)", out, flags=re.M)
    said = {t: int(n) for t, n in (item.rsplit(" ", 1) for item in listed.group(1).split(", "))}
    from flapping_sil.bags.recover import recover
    recover(bag)
    found = {}
    for m in iter_raw(bag):
        found[m.topic] = found.get(m.topic, 0) + 1
    assert {t: n for t, n in said.items() if n} == found
    assert int(in_file.group(1)) == sum(found.values())
    assert "Traceback" not in "".join(line for line in out.splitlines(True) if line.startswith("[logger]"))
    errors = [s for d in diagnostics for s in d.status if s.name == "/logger"]
    assert [s.level for s in errors] == [DiagnosticStatus.ERROR]
    assert str(bag) in errors[0].message and "File too large" in errors[0].message


def test_impossible_bag_path_fails_the_graph_clearly(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    bag = blocker / "bag"
    log = io.StringIO()
    side = Side("bad_path_listener")
    diagnostics = diagnostics_listener(side)
    try:
        code = run_graph(NOMINAL, 0, bag=bag, log=log, grace_s=2.0)
        time.sleep(0.5)
    finally:
        side.close()
    text = log.getvalue()
    assert code != 0
    assert "logger exited with 4" in text and f"cannot create bag {bag}" in text and "Not a directory" in text, text
    assert "Traceback" not in "".join(line for line in text.splitlines(True) if line.startswith("[logger]"))
    errors = [s for d in diagnostics for s in d.status if s.name == "/logger"]
    assert errors and errors[0].level == DiagnosticStatus.ERROR and str(bag) in errors[0].message


def test_unmatchable_publisher_is_reported_not_silently_missed(tmp_path):
    bag = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "flapping_sil.nodes.logger_node", "--ros-args",
                             "-p", f"bag:={bag}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    side = Side("best_effort_imu")
    diagnostics = diagnostics_listener(side)
    try:
        from sensor_msgs.msg import Imu

        # The recorder asks /imu reliable, as the plant offers it; these offer best effort.
        # Each new one is reported once, maybe before this listener has matched the
        # recorder's (volatile) diagnostics: offer new ones until a report arrives.
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
        deadline = time.monotonic() + 60
        while not any(s.name == "/logger" for d in diagnostics for s in d.status) and time.monotonic() < deadline:
            pub = side.node.create_publisher(Imu, sil_topics.TOPIC_IMU, qos)
            time.sleep(0.5)
            side.node.destroy_publisher(pub)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        side.close()
        if proc.poll() is None:
            proc.kill()
    warnings = [s for d in diagnostics for s in d.status if s.name == "/logger"]
    assert warnings and warnings[0].level == DiagnosticStatus.WARN
    assert "/imu" in warnings[0].message and "reliability" in warnings[0].message
    assert proc.returncode == 0 and "cannot match" in out and "Traceback" not in out


@pytest.mark.parametrize("args, expect", [
    (["--regex", "(["], "regex"),
    (["--max-bag-size", "-5"], "max_bag_size"),
])
def test_record_rejects_bad_arguments_clearly(tmp_path, args, expect):
    proc = subprocess.run(_command("record", "-o", str(tmp_path / "bag"), *args), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert expect in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "bag").exists()
