"""The ROS 2 node graph (separate processes, real DDS) against the batch engine, and its faults."""

from __future__ import annotations

import dataclasses
import io
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nav_msgs.msg import Odometry  # noqa: E402

from flapping_sil import topics  # noqa: E402
from flapping_sil.cli.graph import run_graph  # noqa: E402
from flapping_sil.engine.batch import simulate  # noqa: E402
from flapping_sil.engine.scenario import build_runs, load_scenario  # noqa: E402
from flapping_sil.frames import quaternion_to_pitch  # noqa: E402
from flapping_sil.msg import ActuatorCommand  # noqa: E402
from flapping_sil.nodes import common  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def short_scenario(tmp_path: Path, name: str = "step_30_nominal.yaml", duration: float = 2.0, extra: str = "") -> Path:
    text = (ROOT / "config" / "scenarios" / name).read_text()
    text = text.replace("duration_s: 5.0", f"duration_s: {duration}")
    path = tmp_path / name
    path.write_text(text.replace("  params: nimble/", f"  params: {ROOT}/config/nimble/")
                    .replace("  params: autopilot/", f"  params: {ROOT}/config/autopilot/") + extra)
    return path


class Recorder:
    """Collects ground truth and commands of a graph run in this process."""

    def __init__(self) -> None:
        rclpy.init()
        self.node = rclpy.create_node("graph_test_recorder")
        self.truth: dict[int, tuple[float, float, float]] = {}
        self.commands: dict[int, float] = {}
        self.node.create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, self.on_truth, common.LOCKSTEP_QOS)
        self.node.create_subscription(ActuatorCommand, topics.TOPIC_COMMAND, self.on_cmd, common.LOCKSTEP_QOS)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def spin(self) -> None:
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(self.node)
        while not self.stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    def on_truth(self, msg: Odometry) -> None:
        q = msg.pose.pose.orientation
        self.truth[common.tick_of_stamp(msg.header.stamp, 1 / 512)] = (
            quaternion_to_pitch(q.w, q.x, q.y, q.z), msg.twist.twist.linear.x, msg.pose.pose.position.z)

    def on_cmd(self, msg: ActuatorCommand) -> None:
        self.commands[msg.tick] = msg.dihedral

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.node.destroy_node()
        rclpy.shutdown()


@pytest.fixture
def recorder():
    rec = Recorder()
    yield rec
    rec.close()


def test_node_graph_matches_the_batch_engine(tmp_path, recorder):
    path = short_scenario(tmp_path)
    log = io.StringIO()
    bag = tmp_path / "bag"
    assert run_graph(path, 0, bag=bag, log=log) == 0, log.getvalue()
    scenario = load_scenario(path)
    run = build_runs(scenario)[0]
    batch = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    n = scenario.n_ticks
    assert sorted(recorder.truth) == list(range(n)), "ground truth lost or duplicated"
    assert sorted(recorder.commands) == list(range(n)), "commands lost or duplicated"
    theta = np.array([recorder.truth[k][0] for k in range(n)])
    u = np.array([recorder.truth[k][1] for k in range(n)])
    assert np.max(np.abs(theta - batch["theta"][0])) < 1e-9
    assert np.max(np.abs(u - batch["u"][0])) < 1e-9
    cmd = np.array([recorder.commands[k] for k in range(n)])
    assert np.max(np.abs(cmd - batch["cmd_filtered"][0])) < 1e-9
    assert theta.max() > math.radians(10)  # it did fly the step
    assert "run complete" in log.getvalue()

    # the logger recorded every topic losslessly into a rosbag2 MCAP bag
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from flapping_sil.nodes.logger_node import TOPICS

    assert (bag / "metadata.yaml").is_file()
    counts: dict[str, int] = {}
    recorded_cmd = {}
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == topics.TOPIC_COMMAND:
                cmd_msg = deserialize_message(message.data, ActuatorCommand)
                recorded_cmd[cmd_msg.tick] = cmd_msg.dihedral
    for topic, (_, _, per_tick) in TOPICS.items():
        if per_tick:
            assert counts.get(topic) == n, (topic, counts.get(topic))
    assert counts[topics.TOPIC_MOCAP] > 0.9 * n / 512 * 200 * 0.98
    assert recorded_cmd == recorder.commands

    # topic rates from the recording's stamps (sim time): IMU at 512 Hz, mocap at 200 Hz
    from flapping_sil.bags.reader import read_topic
    from sensor_msgs.msg import Imu

    def stamps(topic, cls):
        return np.array(sorted(common.seconds(deserialize_message(d, cls).header.stamp)
                               for _, d in read_topic(bag, topic)))

    assert np.allclose(np.diff(stamps(topics.TOPIC_IMU, Imu)), 1 / 512, atol=1e-9)
    mocap_dt = np.diff(stamps(topics.TOPIC_MOCAP, Odometry))
    assert np.median(mocap_dt) == pytest.approx(1 / 200, abs=1e-9)


def test_pipelined_graph_with_the_computation_delay_matches_the_batch_engine(tmp_path, recorder):
    """engine.command_delay_ticks: 1 in the scenario: the plant publishes tick k+1 while
    the autopilot works on tick k, and the flight equals the batch engine's with the delay."""
    path = short_scenario(tmp_path, duration=1.0)
    path.write_text(path.read_text().replace("  substeps: 1\n", "  substeps: 1\n  command_delay_ticks: 1\n"))
    log = io.StringIO()
    assert run_graph(path, 0, log=log) == 0, log.getvalue()[-3000:]
    scenario = load_scenario(path)
    assert scenario.settings().command_delay_ticks == 1
    run = build_runs(scenario)[0]
    n = scenario.n_ticks
    delayed = simulate([run], n, scenario.settings(), progress=False)
    at_once = simulate([run], n, dataclasses.replace(scenario.settings(), command_delay_ticks=0), progress=False)
    assert sorted(recorder.truth) == list(range(n)) and sorted(recorder.commands) == list(range(n))
    theta = np.array([recorder.truth[k][0] for k in range(n)])
    assert np.max(np.abs(theta - delayed["theta"][0])) < 1e-9
    assert np.max(np.abs(theta - at_once["theta"][0])) > 1e-6          # the delay is really there
    # the recorded command of tick k is what the autopilot computed at k (applied at k+1)
    commands = np.array([recorder.commands[k] for k in range(n)])
    assert np.max(np.abs(commands[:-1] - delayed["cmd_dihedral_cmd"][0][1:])) < 1e-9


def test_killed_controller_ends_the_run_with_a_clear_status(tmp_path):
    path = short_scenario(tmp_path, duration=30.0)
    log = io.StringIO()

    def kill_autopilot_soon():
        import os
        import signal
        import subprocess

        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            out = subprocess.run(["pgrep", "-f", f"flapping_sil.nodes.autopilot_node.*{path}"],
                                 capture_output=True, text=True).stdout.split()
            if out and "graph discovered" in log.getvalue():
                time.sleep(3.0)
                os.kill(int(out[0]), signal.SIGKILL)
                return
            time.sleep(0.2)

    killer = threading.Thread(target=kill_autopilot_soon)
    killer.start()
    code = run_graph(path, 0, node_params={"plant": ["watchdog_timeout_s:=0.5"]}, log=log)
    killer.join()
    text = log.getvalue()
    assert code != 0
    assert "autopilot exited with -9" in text or "no actuator command" in text, text[-2000:]
    assert "Traceback" not in text


def test_bad_scenario_file_fails_every_node_clearly(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration_s: 1.0\npilot: {segments: [{kind: wobble, duration: 1}]}\n")
    log = io.StringIO()
    assert run_graph(bad, 0, log=log, grace_s=2.0) != 0
    text = log.getvalue()
    assert "pilot.segments[0].kind" in text and "Traceback" not in text


def _spawn(module: str, scenario: Path, *params: str):
    import subprocess
    import sys

    args = [sys.executable, "-m", module, "--ros-args", "-p", f"scenario:={scenario}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc) -> str:
    import signal

    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=20)
    except Exception:
        proc.kill()
        out, _ = proc.communicate()
    return out


def _wait(future, node, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    assert future.done(), "no answer in time"
    return future.result()


def test_autopilot_gains_change_at_runtime_and_bad_values_are_refused(tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    path = short_scenario(tmp_path)
    proc = _spawn("flapping_sil.nodes.autopilot_node", path)
    rclpy.init()
    node = rclpy.create_node("param_test")
    try:
        client = AsyncParameterClient(node, "autopilot")
        assert client.wait_for_services(timeout_sec=60.0)
        ok = _wait(client.set_parameters([Parameter("pd.kd", value=0.05)]), node)
        assert ok.results[0].successful
        got = _wait(client.get_parameters(["pd.kd"]), node)
        assert got.values[0].double_value == 0.05
        for bad in (-1.0, float("nan")):
            res = _wait(client.set_parameters([Parameter("pd.kd", value=bad)]), node)
            assert not res.results[0].successful
            assert "pd.kd" in res.results[0].reason
        got = _wait(client.get_parameters(["pd.kd"]), node)
        assert got.values[0].double_value == 0.05  # the refused values never took effect
        # start-up parameters are read-only: ROS refuses a change instead of ignoring it
        res = _wait(client.set_parameters([Parameter("scenario", value="other.yaml")]), node)
        assert not res.results[0].successful and "read-only" in res.results[0].reason
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out = _stop(proc)
    assert "Traceback" not in out, out


def test_plant_rejects_non_finite_commands_and_reports_them(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu

    path = short_scenario(tmp_path, duration=0.05)
    n = load_scenario(path).n_ticks
    proc = _spawn("flapping_sil.nodes.plant_node", path)
    rclpy.init()
    node = rclpy.create_node("fake_controller")
    diagnostics, imu_ticks = [], []
    try:
        pub = node.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.LOCKSTEP_QOS)
        for _ in range(2):
            node.create_subscription(Imu, topics.TOPIC_IMU,
                                     lambda m: imu_ticks.append(common.tick_of_stamp(m.header.stamp, 1 / 512)),
                                     common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, lambda m: None, common.LOCKSTEP_QOS)
        node.create_subscription(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, diagnostics.append, 10)
        sent = -1
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            newest = max(set(imu_ticks), default=-1)
            if newest > sent:
                k = newest
                bad = k in (0, 3)
                pub.publish(ActuatorCommand(tick=k, dihedral=float("nan") if bad else 0.0,
                                            frequency_left=float("inf") if bad else 16.6, frequency_right=16.6))
                sent = k
        assert proc.wait(timeout=30) == 0
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out = _stop(proc) if proc.poll() is None else proc.stdout.read()
    assert sorted(set(imu_ticks)) == list(range(n)), "the plant must go on past rejected commands"
    messages = [s.message for d in diagnostics for s in d.status]
    assert sum("rejected non-finite command" in m for m in messages) == 2
    assert "2 commands rejected" in out and "Traceback" not in out


def test_swapped_controller_flies_the_same_contract(tmp_path):
    from rclpy.serialization import deserialize_message

    from flapping_sil.bags.reader import read_topic

    path = short_scenario(tmp_path, duration=1.0)
    log = io.StringIO()
    bag = tmp_path / "bag"
    assert run_graph(path, 0, controller="flapping_sil.nodes.scheduled_pd_node", bag=bag, log=log) == 0, \
        log.getvalue()
    n = load_scenario(path).n_ticks
    commands = {}
    for _, data in read_topic(bag, topics.TOPIC_COMMAND):
        msg = deserialize_message(data, ActuatorCommand)
        commands[msg.tick] = msg.dihedral
    assert sorted(commands) == list(range(n))
    assert "K_D schedule:" in log.getvalue() and "run complete" in log.getvalue()
    # a different design: not the default autopilot's commands
    run = build_runs(load_scenario(path))[0]
    default = simulate([run], n, load_scenario(path).settings(), progress=False)["cmd_filtered"][0]
    assert np.max(np.abs(np.array([commands[k] for k in range(n)]) - default)) > 1e-6


def test_realtime_watchdog_ends_the_run_when_the_controller_goes_silent(tmp_path):
    from sensor_msgs.msg import Imu

    path = short_scenario(tmp_path, duration=30.0)
    proc = _spawn("flapping_sil.nodes.plant_node", path, "mode:=realtime", "watchdog_timeout_s:=0.3")
    rclpy.init()
    node = rclpy.create_node("silent_controller")
    try:
        pub = node.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.LOCKSTEP_QOS)
        for _ in range(2):
            node.create_subscription(Imu, topics.TOPIC_IMU, lambda m: None, common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, lambda m: None, common.LOCKSTEP_QOS)
        answered = 0
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
            if answered < 50 and pub.get_subscription_count() > 0:   # a few commands, then silence
                pub.publish(ActuatorCommand(tick=answered, dihedral=0.0, frequency_left=16.6, frequency_right=16.6))
                answered += 1
        code = proc.wait(timeout=30)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out = _stop(proc) if proc.poll() is None else proc.stdout.read()
    assert code == 3, out[-2000:]
    assert "no actuator command" in out and "Traceback" not in out


def test_realtime_mode_is_paced_by_the_wall_clock(tmp_path):
    path = short_scenario(tmp_path, duration=0.5)
    log = io.StringIO()
    assert run_graph(path, 0, node_params={"plant": ["mode:=realtime"]}, log=log) == 0, log.getvalue()
    import re

    match = re.search(r"run complete: (\d+) ticks, ([0-9.]+) s simulated in ([0-9.]+) s .* (\d+) overruns",
                      log.getvalue())
    assert match, log.getvalue()[-2000:]
    ticks, sim, wall = int(match.group(1)), float(match.group(2)), float(match.group(3))
    assert ticks == 256 and sim == pytest.approx(0.5)
    assert wall >= 0.95 * sim  # never faster than real time; overruns are counted, not hidden


def test_plant_names_the_node_it_still_waits_for(tmp_path):
    log = io.StringIO()
    code = run_graph(short_scenario(tmp_path, duration=0.5), 0, log=log, grace_s=2.0, node_params={
        "plant": ["wait_for_nodes:=[/somewhere/recorder]", "startup_timeout_s:=3.0"]})
    text = log.getvalue()
    assert code != 0 and "plant: exit 3" in text, text[-2000:]
    assert "still waiting for node /somewhere/recorder" in text and "graph discovered" not in text, text[-2000:]


@pytest.mark.parametrize("text, expect", [
    ("plant:\n  ros__parameters:\n    mode: [lockstep\n", "Couldn't parse params file"),
    ("plant:\n  ros__parameters:\n    watchdog_timeout_s: fast\n", "watchdog_timeout_s"),
    ("plant:\n  ros__parameters:\n    watchdog_timeout_s: -1.0\n", "watchdog_timeout_s"),
    ("plant:\n  ros__parameters:\n    mode: warp\n", "mode"),
    ("plant:\n  ros__parameters:\n    wait_for_nodes: [logger, '']\n", "wait_for_nodes"),
])
def test_bad_params_file_fails_clearly(tmp_path, text, expect):
    params = tmp_path / "params.yaml"
    params.write_text(text)
    log = io.StringIO()
    assert run_graph(short_scenario(tmp_path), 0, params_file=params, log=log, grace_s=2.0) != 0
    out = log.getvalue()
    assert expect in out and "Traceback" not in out, out[-2000:]


def test_two_namespaced_runs_share_a_domain_without_crosstalk(tmp_path):
    """Two graphs at once in one domain, /nimble1 and /nimble2, each recording: both complete,
    each bag holds its own namespace's topics (and /diagnostics, which is global), and each
    flight is the batch engine's run — nothing of the other graph got in."""
    from flapping_sil.bags.reader import iter_decoded, read_metadata

    path = short_scenario(tmp_path, duration=1.0)
    jobs = {ns: {"run": i, "bag": tmp_path / f"bag{i}", "log": io.StringIO()}
            for i, ns in enumerate(("/nimble1", "/nimble2"))}
    threads = [threading.Thread(target=lambda ns=ns, j=j: j.update(code=run_graph(
        path, j["run"], bag=j["bag"], log=j["log"], namespace=ns))) for ns, j in jobs.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=600)
    scenario = load_scenario(path)
    runs = build_runs(scenario)
    n = scenario.n_ticks
    for ns, job in jobs.items():
        assert job.get("code") == 0, job["log"].getvalue()[-3000:]
        names = {t["topic_metadata"]["name"] for t in read_metadata(job["bag"])["topics_with_message_count"]}
        assert names == {topics.in_namespace(t, ns) for t in topics.ROBOT_TOPICS} | {f"{ns}/clock", "/diagnostics"}
        truth = {common.tick_of_stamp(m.header.stamp, 1 / 512): quaternion_to_pitch(
                 m.pose.pose.orientation.w, 0.0, m.pose.pose.orientation.y, 0.0)
                 for _, m in iter_decoded(job["bag"], [f"{ns}/ground_truth"])}
        assert sorted(truth) == list(range(n))
        batch = simulate([runs[job["run"]]], n, scenario.settings(), progress=False)
        assert np.max(np.abs(np.array([truth[k] for k in range(n)]) - batch["theta"][0])) < 1e-9


def test_a_bad_namespace_is_refused_before_anything_starts():
    from flapping_sil.cli.graph import NamespaceError, namespace_args, normalise_namespace

    assert normalise_namespace("nimble1") == "/nimble1" and normalise_namespace("/") == "/"
    assert namespace_args("/lab/nimble2") == ["-r", "__ns:=/lab/nimble2", "-r", "/clock:=/lab/nimble2/clock"]
    assert namespace_args("") == []
    for bad in ("/1robot", "/a b", "/a//b", "/a-b"):
        with pytest.raises(NamespaceError, match="not valid"):
            normalise_namespace(bad)
