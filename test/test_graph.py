"""The ROS 2 node graph (separate processes, real DDS) against the batch engine, and its faults."""

from __future__ import annotations

import contextlib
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
    """Collects ground truth and commands of a graph run in this process. A recorder of the
    lockstep streams, so it reports its progress as the logger does (recorder/progress):
    the plant then never runs further ahead of it than the writers' history holds."""

    def __init__(self) -> None:
        from std_msgs.msg import UInt64

        from flapping_sil.nodes.step_gate import PROGRESS_QOS

        rclpy.init()
        self.node = rclpy.create_node("graph_test_recorder")
        self.truth: dict[int, tuple[float, float, float]] = {}
        self.commands: dict[int, float] = {}
        self.latest = {"truth": -1, "cmd": -1}
        self.progress_msg = UInt64
        self.progress = self.node.create_publisher(UInt64, topics.TOPIC_RECORDER_PROGRESS.lstrip("/"), PROGRESS_QOS)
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
        k = common.tick_of_stamp(msg.header.stamp, 1 / 512)
        self.truth[k] = (quaternion_to_pitch(q.w, q.x, q.y, q.z), msg.twist.twist.linear.x, msg.pose.pose.position.z)
        self.advance("truth", k)

    def on_cmd(self, msg: ActuatorCommand) -> None:
        self.commands[msg.tick] = msg.dihedral
        self.advance("cmd", msg.tick)

    def advance(self, what: str, k: int) -> None:
        self.latest[what] = max(self.latest[what], k)
        if k % 16 == 0 and min(self.latest.values()) >= 0:
            from flapping_sil.engine.sim_clock import tick_ns

            self.progress.publish(self.progress_msg(data=tick_ns(min(self.latest.values()), 1 / 512)))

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
    assert counts[topics.TOPIC_CLOCK] == len(range(0, n, 8))          # the plant's clock_rate_hz, 64 Hz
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


def _when_flying(module: str, path: Path, log: io.StringIO, after_s: float, act) -> threading.Thread:
    """``act(pid)`` on the process running ``module`` on ``path``, ``after_s`` into the flight."""
    def wait() -> None:
        import subprocess

        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            out = subprocess.run(["pgrep", "-f", f"{module}.*{path}"], capture_output=True, text=True).stdout.split()
            if out and "graph discovered" in log.getvalue():
                time.sleep(after_s)
                act(int(out[0]))
                return
            time.sleep(0.05)

    thread = threading.Thread(target=wait)
    thread.start()
    return thread


def _kill_soon(module: str, path: Path, log: io.StringIO, killed: list) -> threading.Thread:
    """SIGKILL the process running ``module`` on ``path`` 2 s into the flight; the kill's
    time goes into ``killed``."""
    import os
    import signal

    def kill(pid: int) -> None:
        os.kill(pid, signal.SIGKILL)
        killed.append(time.monotonic())

    return _when_flying(module, path, log, 2.0, kill)


def _pause_soon(module: str, path: Path, log: io.StringIO, after_s: float, for_s: float, paused: list) -> threading.Thread:
    """SIGSTOP the process running ``module`` on ``path`` ``after_s`` into the flight, and
    SIGCONT it ``for_s`` later; the pause's start goes into ``paused``."""
    import os
    import signal

    def pause(pid: int) -> None:
        os.kill(pid, signal.SIGSTOP)
        paused.append(time.monotonic())
        time.sleep(for_s)
        os.kill(pid, signal.SIGCONT)

    return _when_flying(module, path, log, after_s, pause)


def test_killed_controller_stops_the_graph_within_a_second(tmp_path):
    path = short_scenario(tmp_path, duration=30.0)
    log, killed = io.StringIO(), []
    killer = _kill_soon("flapping_sil.nodes.autopilot_node", path, log, killed)
    code = run_graph(path, 0, node_params={"plant": ["watchdog_timeout_s:=0.5"]}, log=log)
    done = time.monotonic()
    killer.join()
    text = log.getvalue()
    assert code == 1 and killed
    assert "autopilot exited with -9: the flight cannot go on; stopping the graph" in text, text[-2000:]
    assert done - killed[0] < 2.5, text[-2000:]           # ≤ 1 s to stop, plus the 20 ms poll and exits
    assert "Traceback" not in text


def test_killed_logger_stops_the_flight_unless_told_to_fly_on(tmp_path):
    path = short_scenario(tmp_path, duration=30.0)
    log, killed = io.StringIO(), []
    killer = _kill_soon("flapping_sil.nodes.logger_node", path, log, killed)
    code = run_graph(path, 0, bag=tmp_path / "bag", log=log)
    done = time.monotonic()
    killer.join()
    text = log.getvalue()
    assert code == 1 and killed
    assert "logger exited with -9: the flight is no longer recorded; stopping the graph" in text, text[-2000:]
    assert done - killed[0] < 2.5, text[-2000:]

    path = short_scenario(tmp_path, duration=4.0)
    log, killed = io.StringIO(), []
    killer = _kill_soon("flapping_sil.nodes.logger_node", path, log, killed)
    code = run_graph(path, 0, bag=tmp_path / "bag2", log=log, keep_flying_unrecorded=True)
    killer.join()
    text = log.getvalue()
    assert code == 1 and "run complete" in text and "logger: exit -9" in text, text[-2000:]


def test_a_paused_recorder_holds_the_plant_back_and_loses_nothing(tmp_path):
    """The recorder's back-pressure: with the logger stopped (SIGSTOP) for 4 s, far longer than
    the lockstep writers' history (LOCKSTEP_DEPTH ticks) lasts at full speed, the plant waits
    at most RECORDER_LAG_TICKS ahead of it, and once it goes on the bag has every tick."""
    from flapping_sil.nodes.logger_node import TOPICS

    path = short_scenario(tmp_path, duration=8.0)
    n = 8 * 512
    log, paused = io.StringIO(), []
    pauser = _pause_soon("flapping_sil.nodes.logger_node", path, log, 0.5, 4.0, paused)
    code = run_graph(path, 0, bag=tmp_path / "bag", log=log)
    pauser.join()
    assert code == 0 and paused, log.getvalue()[-2000:]
    assert topics.LOCKSTEP_DEPTH < 4.0 * 512        # the pause outlasts the history: only waiting saves it
    meta = (tmp_path / "bag" / "metadata.yaml").read_text()
    import yaml
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in yaml.safe_load(meta)["rosbag2_bagfile_information"]["topics_with_message_count"]}
    for topic, (_, _, per_tick) in TOPICS.items():
        if per_tick:
            assert counts.get(topic) == n, (topic, counts.get(topic))


def test_the_watchdogs_exit_code_is_the_runs(tmp_path):
    # a "controller" that never answers (a module without a node): the plant's start-up
    # watchdog ends the run with 3, and run says so with the same code
    path = short_scenario(tmp_path, duration=2.0)
    log = io.StringIO()
    started = time.monotonic()
    code = run_graph(path, 0, controller="flapping_sil.nodes.convert", log=log,
                     node_params={"plant": ["startup_timeout_s:=2.0"]})
    text = log.getvalue()
    assert code == 3, text[-2000:]
    assert "[graph] plant: exit 3" in text and "plant exited with 3: stopping the graph" in text
    assert time.monotonic() - started < 30


def test_bad_scenario_file_fails_every_node_clearly(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration_s: 1.0\npilot: {segments: [{kind: wobble, duration: 1}]}\n")
    log = io.StringIO()
    assert run_graph(bad, 0, log=log, grace_s=2.0) == 2          # the plant's configuration-error status
    text = log.getvalue()
    assert "pilot.segments[0].kind" in text and "Traceback" not in text
    assert text.count("configuration error:") == 1, text         # printed once, not once per node


def test_a_second_graph_on_the_same_names_is_refused_in_one_line(tmp_path):
    path = short_scenario(tmp_path, duration=30.0)
    log = io.StringIO()
    first = threading.Thread(target=lambda: run_graph(path, 0, log=log, node_params={"plant": ["watchdog_timeout_s:=5.0"]}))
    first.start()
    try:
        deadline = time.monotonic() + 120
        while "graph discovered" not in log.getvalue() and time.monotonic() < deadline:
            time.sleep(0.1)
        second = _spawn("flapping_sil.nodes.plant_node", path)
        out, _ = second.communicate(timeout=60)
        assert second.returncode == 2, out
        assert "refusing to start: /imu already has a publisher, node /plant" in out, out
        assert "Traceback" not in out
    finally:
        import subprocess

        subprocess.run(["pkill", "-INT", "-f", f"flapping_sil.nodes.*{path}"], check=False)
        first.join(timeout=60)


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


@contextlib.contextmanager
def _parameters_of(module: str, path: Path, node_name: str, *params: str, timeout_s: float = 60.0):
    """Run ``module`` alone and talk to its parameter services: yields (set one, get, output),
    where set one returns the SetParametersResult and output gets the node's log at the end."""
    from rclpy.parameter_client import AsyncParameterClient

    proc = _spawn(module, path, *params)
    rclpy.init()
    node = rclpy.create_node("param_test")
    output: list[str] = []
    try:
        client = AsyncParameterClient(node, node_name)
        assert client.wait_for_services(timeout_sec=timeout_s)
        yield (lambda param: _wait(client.set_parameters([param]), node).results[0],
               lambda names: _wait(client.get_parameters(names), node).values, output)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        output.append(_stop(proc))


def test_autopilot_gains_change_at_runtime_and_bad_values_are_refused(tmp_path):
    from rclpy.parameter import Parameter

    with _parameters_of("flapping_sil.nodes.autopilot_node", short_scenario(tmp_path), "autopilot") as (
            set_one, get, output):
        assert set_one(Parameter("pd.kd", value=0.05)).successful
        assert get(["pd.kd"])[0].double_value == 0.05
        for bad in (-1.0, float("nan")):
            res = set_one(Parameter("pd.kd", value=bad))
            assert not res.successful and "pd.kd" in res.reason
        assert get(["pd.kd"])[0].double_value == 0.05  # the refused values never took effect
        # start-up parameters are read-only: ROS refuses a change instead of ignoring it
        res = set_one(Parameter("scenario", value="other.yaml"))
        assert not res.successful and "read-only" in res.reason
    assert "Traceback" not in output[0], output[0]


def test_plant_watchdog_timeout_is_live_and_start_up_parameters_are_read_only(tmp_path):
    from rclpy.parameter import Parameter

    with _parameters_of("flapping_sil.nodes.plant_node", short_scenario(tmp_path), "plant") as (set_one, _, output):
        assert set_one(Parameter("watchdog_timeout_s", value=0.7)).successful
        assert not set_one(Parameter("watchdog_timeout_s", value=-1.0)).successful   # outside its range
        for name, value in (("mode", "realtime"), ("watchdog_action", "hold"), ("startup_timeout_s", 5.0),
                            ("tf_rate_hz", 512), ("clock_rate_hz", 512)):
            res = set_one(Parameter(name, value=value))
            assert not res.successful and "read-only" in res.reason, name
    assert "watchdog timeout now 0.7 s" in output[0] and "Traceback" not in output[0], output[0]


@contextlib.contextmanager
def _node_in_process(factory, *ros_args: str):
    """A node built in this process from these ROS arguments (its numerics visible)."""
    import rclpy

    rclpy.init(args=["test", "--ros-args", *ros_args])
    try:
        node = factory()
        try:
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def test_gains_given_at_start_up_are_the_ones_flown(tmp_path):
    """Regression: a gain given with -p (or a params file) was declared, and reported by
    `ros2 param get`, but the autopilot flew the scenario's; the scheduled PD ignored a
    given schedule.kd the same way, and took a pd.kd its schedule overwrites."""
    from flapping_sil.config import ConfigError
    from flapping_sil.nodes.autopilot_node import AutopilotNode
    from flapping_sil.nodes.scheduled_pd_node import ScheduledPDNode

    scenario = f"scenario:={short_scenario(tmp_path)}"
    with _node_in_process(AutopilotNode, "-p", scenario, "-p", "pd.kd:=0.1635", "-p", "pd.kp:=0.6") as node:
        assert node.get_parameter("pd.kd").value == node.side.params.pd.kd == 0.1635
        assert node.side.params.pd.kp == 0.6 and node.side.p.tolist() == node.side.params.as_array().tolist()
    with _node_in_process(ScheduledPDNode, "-p", scenario) as node:
        n = len(node.schedule.speeds)
    with _node_in_process(ScheduledPDNode, "-p", scenario, "-p", f"schedule.kd:={[0.1] * n}") as node:
        assert node.schedule.kd.tolist() == [0.1] * n
    with pytest.raises(ConfigError, match="schedule.kd"):
        with _node_in_process(ScheduledPDNode, "-p", scenario, "-p", f"schedule.kd:={[0.1] * (n + 1)}"):
            pass
    with pytest.raises(ConfigError, match="pd.kd"):
        with _node_in_process(ScheduledPDNode, "-p", scenario, "-p", "pd.kd:=0.1"):
            pass


def test_scheduled_pd_refuses_the_gain_its_schedule_owns_and_takes_a_new_schedule(tmp_path):
    from rclpy.parameter import Parameter

    with _parameters_of("flapping_sil.nodes.scheduled_pd_node", short_scenario(tmp_path), "autopilot",
                        timeout_s=90.0) as (set_one, get, output):
        res = set_one(Parameter("pd.kd", value=0.05))
        assert not res.successful and "schedule.kd" in res.reason
        speeds = get(["schedule.speeds"])[0].double_array_value
        assert len(speeds) >= 2
        res = set_one(Parameter("schedule.kd", value=[0.08]))
        assert not res.successful and f"{len(speeds)} gains" in res.reason
        assert set_one(Parameter("schedule.kd", value=[0.08] * len(speeds))).successful
        res = set_one(Parameter("schedule.speeds", value=[0.0, 1.0]))
        assert not res.successful and "read-only" in res.reason
    assert "K_D schedule now [0.08" in output[0] and "Traceback" not in output[0], output[0]


def _fly_plant_with(path: Path, command_of_tick, intruder=None) -> tuple[list[int], list, str, float]:
    """Fly the plant node alone, this process as its controller sending
    ``command_of_tick(k)`` for every tick (and, with ``intruder``, a second node sending
    ``intruder(k)`` just before); returns the IMU ticks seen, the diagnostics, the plant's
    output and the flight's wall time."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu

    proc = _spawn("flapping_sil.nodes.plant_node", path, *(["controller_node:=fake_controller"] if intruder else []))
    rclpy.init()
    node = rclpy.create_node("fake_controller")
    diagnostics, imu_ticks = [], []
    try:
        pub = node.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.LOCKSTEP_QOS)
        for _ in range(2):        # the plant starts once its IMU has two readers (pilot and controller)
            node.create_subscription(Imu, topics.TOPIC_IMU,
                                     lambda m: imu_ticks.append(common.tick_of_stamp(m.header.stamp, 1 / 512)),
                                     common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, lambda m: None, common.LOCKSTEP_QOS)
        node.create_subscription(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, diagnostics.append, 10)
        other = rclpy.create_node("intruder") if intruder else None
        other_pub = other.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.LOCKSTEP_QOS) if other else None
        sent, started = -1, time.monotonic()
        while proc.poll() is None and time.monotonic() - started < 120:
            rclpy.spin_once(node, timeout_sec=0.01)
            newest = max(set(imu_ticks), default=-1)
            if newest > sent:
                if other_pub is not None:
                    other_pub.publish(ActuatorCommand(tick=newest, **intruder(newest)))
                    time.sleep(0.002)            # the intruder's command arrives first
                pub.publish(ActuatorCommand(tick=newest, **command_of_tick(newest)))
                sent = newest
        wall = time.monotonic() - started
        assert proc.wait(timeout=30) == 0
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out = _stop(proc) if proc.poll() is None else proc.stdout.read()
    return imu_ticks, diagnostics, out, wall


def test_plant_rejects_non_finite_commands_and_reports_them(tmp_path):
    path = short_scenario(tmp_path, duration=0.05)
    n = load_scenario(path).n_ticks

    def command(k: int) -> dict:
        bad = k in (0, 3)
        absurd = k == 5                          # finite, far outside the ±18° servo range
        return {"dihedral": float("nan") if bad else 1e308 if absurd else 0.0,
                "frequency_left": float("inf") if bad else 16.6, "frequency_right": 16.6}

    imu_ticks, diagnostics, out, _ = _fly_plant_with(path, command)
    assert sorted(set(imu_ticks)) == list(range(n)), "the plant must go on past rejected commands"
    # one aggregated report, as diagnostic_updater would send, not one per command
    reports = [s for d in diagnostics for s in d.status if "bad actuator commands" in s.message]
    assert len(reports) == 1, [s.message for s in reports]
    assert "2 non-finite" in reports[0].message and "1 outside the actuator range" in reports[0].message
    assert reports[0].name == "/plant"
    assert "2 commands rejected, 1 clipped" in out and "Traceback" not in out


def test_commands_from_another_node_than_the_controller_are_refused_and_reported(tmp_path):
    """In lockstep only the controller flies the robot: the intruder's commands (NaN, sent
    first for every tick) are refused by its publisher's GID, counted and reported once a
    second naming the node; the controller's commands fly every tick."""
    from diagnostic_msgs.msg import DiagnosticStatus

    path = short_scenario(tmp_path, duration=0.5)
    n = load_scenario(path).n_ticks
    good = {"dihedral": 0.0, "frequency_left": 16.6, "frequency_right": 16.6}
    imu_ticks, diagnostics, out, _ = _fly_plant_with(
        path, lambda k: good, intruder=lambda k: {**good, "dihedral": float("nan")})
    assert sorted(set(imu_ticks)) == list(range(n))
    assert "0 commands rejected" in out, out[-2000:]          # no NaN got through to the model
    assert "controller /fake_controller" in out
    reports = [s for d in diagnostics for s in d.status if "/intruder" in s.message]
    assert reports and all("refused" in r.message and "not the controller /fake_controller" in r.message
                           for r in reports), [r.message for r in reports]
    assert all(r.level == DiagnosticStatus.ERROR for r in reports)    # every tick: past the 10 %
    refused = sum(int(next(v.value for v in r.values if v.key == "foreign_since_last")) for r in reports)
    assert 0.9 * n <= refused <= n


def test_two_command_publishers_and_no_controller_named_is_a_configuration_error(tmp_path):
    from sensor_msgs.msg import Imu

    proc = _spawn("flapping_sil.nodes.plant_node", short_scenario(tmp_path, duration=0.5))
    rclpy.init()
    nodes = [rclpy.create_node(name) for name in ("controller_a", "controller_b")]
    try:
        for node in nodes:
            node.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.LOCKSTEP_QOS)
            node.create_subscription(Imu, topics.TOPIC_IMU, lambda m: None, common.LOCKSTEP_QOS)
        nodes[0].create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, lambda m: None, common.LOCKSTEP_QOS)
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(nodes[0], timeout_sec=0.05)
        code = proc.wait(timeout=30)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()
        out = _stop(proc) if proc.poll() is None else proc.stdout.read()
    assert code == 2, out[-2000:]
    assert "/controller_a, /controller_b" in out and "controller_node" in out and "Traceback" not in out


def test_a_flood_of_bad_commands_is_reported_once_a_second_as_an_error(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    path = short_scenario(tmp_path, duration=2.0)
    n = load_scenario(path).n_ticks
    _, diagnostics, out, wall = _fly_plant_with(
        path, lambda k: {"dihedral": float("nan"), "frequency_left": 16.6, "frequency_right": 16.6})
    reports = [s for d in diagnostics for s in d.status if "bad actuator commands" in s.message]
    assert 1 <= len(reports) <= wall + 2                 # once a second, plus the last at the end
    assert all(r.level == DiagnosticStatus.ERROR for r in reports)   # every tick bad: past the 10 %
    assert sum(int(next(v.value for v in r.values if v.key == "rejected_since_last")) for r in reports) == n
    assert f"{n} commands rejected" in out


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
    flown = np.array([commands[k] for k in range(n)])
    assert np.max(np.abs(flown - default)) > 1e-6
    # ... but the batch engine's scheduled K_D (its start-up design) to the bit
    from flapping_sil.autopilot.schedule import design_kd_schedule

    design = design_kd_schedule(run.plant.record, run.autopilot.pd.kp)
    scheduled = simulate([dataclasses.replace(run, kd_schedule=(design.speeds, design.kd))], n,
                         load_scenario(path).settings(), progress=False)["cmd_filtered"][0]
    assert np.array_equal(flown, scheduled)


def test_scheduled_pd_flies_a_tuned_schedule_from_a_params_file_as_the_batch_engine_does(tmp_path):
    """The params file `flapping-sil tune --schedule` writes (schedule.kd) is flown from tick 0,
    and the graph's flight is the batch engine's with that schedule, bit for bit."""
    from rclpy.serialization import deserialize_message

    from flapping_sil.autopilot.schedule import design_kd_schedule
    from flapping_sil.bags.reader import read_topic

    path = short_scenario(tmp_path, duration=2.0)
    scenario = load_scenario(path)
    run = build_runs(scenario)[0]
    speeds = design_kd_schedule(run.plant.record, run.autopilot.pd.kp).speeds
    kd = [0.05 + 0.02 * i for i in range(len(speeds))]           # rising with speed, unlike the design
    params = tmp_path / "scheduled_pd_params.yaml"
    params.write_text(f"autopilot:\n  ros__parameters:\n    schedule.kd: {kd!r}\n")
    log = io.StringIO()
    bag = tmp_path / "bag"
    assert run_graph(path, 0, controller="flapping_sil.nodes.scheduled_pd_node", params_file=params, bag=bag,
                     log=log) == 0, log.getvalue()[-3000:]
    commands = {deserialize_message(d, ActuatorCommand).tick: deserialize_message(d, ActuatorCommand).dihedral
                for _, d in read_topic(bag, topics.TOPIC_COMMAND)}
    flown = np.array([commands[k] for k in range(scenario.n_ticks)])
    batch = simulate([dataclasses.replace(run, kd_schedule=(speeds, np.array(kd)))], scenario.n_ticks,
                     scenario.settings(), progress=False)
    assert np.array_equal(flown, batch["cmd_filtered"][0])
    assert batch["u"][0].max() > speeds[1]                      # the flight crossed schedule points


def test_realtime_watchdog_ends_the_run_when_the_controller_goes_silent(tmp_path):
    from sensor_msgs.msg import Imu

    path = short_scenario(tmp_path, duration=30.0)
    proc = _spawn("flapping_sil.nodes.plant_node", path, "mode:=realtime", "watchdog_timeout_s:=0.3")
    rclpy.init()
    node = rclpy.create_node("silent_controller")
    try:
        pub = node.create_publisher(ActuatorCommand, topics.TOPIC_COMMAND, common.topic_qos(topics.TOPIC_COMMAND, "realtime"))
        for _ in range(2):
            node.create_subscription(Imu, topics.TOPIC_IMU, lambda m: None, common.topic_qos(topics.TOPIC_IMU, "realtime"))
        node.create_subscription(Odometry, topics.TOPIC_GROUND_TRUTH, lambda m: None,
                                 common.topic_qos(topics.TOPIC_GROUND_TRUTH, "realtime"))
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


#: Real-time tests about something else than timing: a loaded 2-core machine misses deadlines
REALTIME_ANY_TIMING = {"plant": ["timing_violations_allowed:=1000000"]}


def test_realtime_mode_is_paced_by_the_wall_clock_and_reports_its_timing(tmp_path):
    path = short_scenario(tmp_path, duration=0.5)
    log = io.StringIO()
    assert run_graph(path, 0, mode="realtime", log=log, node_params=REALTIME_ANY_TIMING) == 0, log.getvalue()
    import re

    match = re.search(r"run complete: (\d+) ticks, ([0-9.]+) s simulated in ([0-9.]+) s .*timing: (\d+) of (\d+) "
                      r"ticks flew a late command.*, (\d+) late plant steps; command latency (.*) \(max", log.getvalue())
    assert match, log.getvalue()[-2000:]
    ticks, sim, wall = int(match.group(1)), float(match.group(2)), float(match.group(3))
    assert ticks == 256 and sim == pytest.approx(0.5)
    assert wall >= 0.95 * sim  # never faster than real time; a late plant catches up, it does not stretch time
    late, steps = int(match.group(4)), int(match.group(5))
    assert steps == 256 and 0 <= late <= steps
    latencies = sum(int(n) for n in re.findall(r"ms: (\d+)", match.group(7)))
    assert 0 < latencies <= 256          # one per command that reached the plant (the newest of a backlog)


def test_a_realtime_run_that_breaks_its_timing_contract_says_so(tmp_path):
    """The autopilot stopped (SIGSTOP) for 0.3 s: the plant flies on, on its own schedule,
    with the last command, counts every tick that flew a late command, and ends with exit 5
    and an ERROR on /diagnostics naming the count; run reports the plant's code."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    path = short_scenario(tmp_path, duration=6.0)
    log, paused, reports = io.StringIO(), [], []
    rclpy.init()
    node = rclpy.create_node("timing_monitor")
    node.create_subscription(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, reports.append, common.DIAGNOSTICS_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    # mid-flight (the schedule starts with the first command)
    pauser = _pause_soon("flapping_sil.nodes.autopilot_node", path, log, 2.5, 0.3, paused)
    try:
        code = run_graph(path, 0, mode="realtime", log=log, node_params={"plant": ["watchdog_timeout_s:=5.0"]})
        pauser.join()
        time.sleep(0.5)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    text = log.getvalue()
    assert paused and code == 5, text[-2000:]
    assert "timing contract broken" in text and "plant: exit 5" in text, text[-2000:]
    final = [s for r in reports for s in r.status if s.name == "/plant" and "timing contract broken" in s.message]
    assert final and final[-1].level == DiagnosticStatus.ERROR
    values = {kv.key: kv.value for kv in final[-1].values}
    assert int(values["late_command_ticks"]) >= 0.3 * 512 * 0.9       # at least the paused 0.3 s
    assert int(values["most_ticks_late"]) >= 0.3 * 512 * 0.9


def test_a_realtime_recording_ends_with_the_flight_though_ticks_were_skipped(tmp_path):
    """Behind in real time the autopilot sends only the newest tick's command, so the bag's
    command topic lacks ticks; the logger still ends by itself once the flight's publishers
    have left, not when run's grace period runs out."""
    import yaml

    path = short_scenario(tmp_path, duration=6.0)
    log, paused, completed = io.StringIO(), [], []
    pauser = _pause_soon("flapping_sil.nodes.autopilot_node", path, log, 2.5, 0.3, paused)

    def watch() -> None:
        deadline = time.monotonic() + 180
        while not completed and time.monotonic() < deadline:
            if "run complete" in log.getvalue():
                completed.append(time.monotonic())
            time.sleep(0.02)

    watcher = threading.Thread(target=watch)
    watcher.start()
    code = run_graph(path, 0, mode="realtime", bag=tmp_path / "bag", log=log, grace_s=30.0,
                     node_params={"plant": ["timing_violations_allowed:=1000000", "watchdog_timeout_s:=5.0"]})
    ended = time.monotonic()
    pauser.join()
    watcher.join()
    assert code == 0 and paused and completed, log.getvalue()[-2000:]
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    # (tick 0 more than once if the controller took more than a second to answer it)
    assert counts[topics.TOPIC_IMU] >= 6 * 512 and counts[topics.TOPIC_COMMAND] < 6 * 512, counts
    assert ended - completed[0] < 10.0, log.getvalue()[-2000:]     # far inside the 30 s grace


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
    ("plant:\n  ros__parameters:\n    tf_rate_hz: 100\n",
     "plant: tf_rate_hz: 100 Hz must be 0 (no /tf) or the tick rate 512 Hz divided by a whole number"),
    ("plant:\n  ros__parameters:\n    clock_rate_hz: 100\n",
     "plant: clock_rate_hz: 100 Hz must be the tick rate 512 Hz divided by a whole number"),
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
        assert names == {topics.in_namespace(t, ns) for t in topics.ROBOT_TOPICS} | {f"{ns}/clock", *topics.SHARED_TOPICS}
        # /tf is global: each bag holds its own robot's transforms, every 4th tick, under its prefix
        # (and whatever of the other robot's the logger overheard while both flew)
        own = [t for _, m in iter_decoded(job["bag"], ["/tf"]) for t in m.transforms
               if t.header.frame_id == f"{ns[1:]}/odom"]
        assert [common.tick_of_stamp(t.header.stamp, 1 / 512) for t in own] == list(range(0, n, 4))
        assert {t.child_frame_id for t in own} == {f"{ns[1:]}/base_link"}
        assert {m.header.frame_id for _, m in iter_decoded(job["bag"], [f"{ns}/imu"])} == {f"{ns[1:]}/imu_link"}
        truth = {common.tick_of_stamp(m.header.stamp, 1 / 512): quaternion_to_pitch(
                 m.pose.pose.orientation.w, 0.0, m.pose.pose.orientation.y, 0.0)
                 for _, m in iter_decoded(job["bag"], [f"{ns}/ground_truth"])}
        assert sorted(truth) == list(range(n))
        batch = simulate([runs[job["run"]]], n, scenario.settings(), progress=False)
        assert np.max(np.abs(np.array([truth[k] for k in range(n)]) - batch["theta"][0])) < 1e-9


def test_tf_recorded_by_run_reads_back_with_rosbags(tmp_path):
    """`flapping-sil run --namespace nimble1 --bag`, read by rosbags with its own Kilted types:
    /tf and /tf_static are tf2_msgs/msg/TFMessage with the official type hash; odom -> base_link
    is the ground-truth pose at the same stamps, every 4th tick (128 Hz); the static
    transforms are there once; the robot's frames carry its namespace, the mocap world not."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from flapping_sil.bags.reader import read_metadata
    from flapping_sil.cli.main import main

    path = short_scenario(tmp_path, duration=1.0)
    bag = tmp_path / "bag"
    assert main(["run", str(path), "--bag", str(bag), "--namespace", "nimble1"]) == 0
    n = load_scenario(path).n_ticks
    store = get_typestore(Stores.ROS2_KILTED)
    official = store.hash_rihs01("tf2_msgs/msg/TFMessage")
    listed = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in read_metadata(bag)["topics_with_message_count"]}
    for topic in ("/tf", "/tf_static"):
        assert listed[topic]["type"] == "tf2_msgs/msg/TFMessage"
        assert listed[topic]["type_description_hash"] == official
    wanted = {"/tf", "/tf_static", "/nimble1/ground_truth", "/nimble1/imu", "/nimble1/mocap/odometry"}
    got: dict[str, list] = {t: [] for t in wanted}
    with Reader(bag) as reader:
        assert {c.msgtype for c in reader.connections if c.topic in ("/tf", "/tf_static")} == {"tf2_msgs/msg/TFMessage"}
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in wanted]):
            got[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))

    def tick(stamp) -> int:
        return round((stamp.sec * 10**9 + stamp.nanosec) / (1e9 / 512))

    (static,) = got["/tf_static"]
    assert [(t.header.frame_id, t.child_frame_id) for t in static.transforms] == \
        [("nimble1/base_link", "nimble1/imu_link"), ("mocap", "nimble1/odom")]
    for t in static.transforms:
        r, v = t.transform.rotation, t.transform.translation
        assert (r.w, r.x, r.y, r.z, v.x, v.y, v.z) == (1, 0, 0, 0, 0, 0, 0)
    truth = {tick(m.header.stamp): m for m in got["/nimble1/ground_truth"]}
    assert sorted(truth) == list(range(n))
    assert {(m.header.frame_id, m.child_frame_id) for m in truth.values()} == {("nimble1/odom", "nimble1/base_link")}
    assert all(len(m.transforms) == 1 for m in got["/tf"])
    tf = {tick(m.transforms[0].header.stamp): m.transforms[0] for m in got["/tf"]}
    assert sorted(tf) == list(range(0, n, 4)) and len(got["/tf"]) == len(tf)
    for k, t in tf.items():
        assert (t.header.frame_id, t.child_frame_id) == ("nimble1/odom", "nimble1/base_link")
        p, q = truth[k].pose.pose.position, truth[k].pose.pose.orientation
        v, r = t.transform.translation, t.transform.rotation
        assert (v.x, v.y, v.z, r.w, r.x, r.y, r.z) == (p.x, p.y, p.z, q.w, q.x, q.y, q.z), k
    assert max(abs(t.transform.translation.x) for t in tf.values()) > 0     # it flew
    assert {m.header.frame_id for m in got["/nimble1/imu"]} == {"nimble1/imu_link"}
    assert {(m.header.frame_id, m.child_frame_id) for m in got["/nimble1/mocap/odometry"]} == \
        {("mocap", "nimble1/base_link")}


def test_tf_rate_zero_sends_no_tf_but_the_static_transforms(tmp_path):
    from flapping_sil.bags.reader import read_metadata

    bag = tmp_path / "bag"
    log = io.StringIO()
    assert run_graph(short_scenario(tmp_path, duration=0.3), 0, bag=bag, log=log,
                     node_params={"plant": ["tf_rate_hz:=0"]}) == 0, log.getvalue()[-3000:]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in read_metadata(bag)["topics_with_message_count"]}
    assert (counts["/tf"], counts["/tf_static"], counts["/ground_truth"]) == (0, 1, round(0.3 * 512))


def test_a_bad_namespace_is_refused_before_anything_starts():
    from flapping_sil.cli.graph import NamespaceError, namespace_args, normalise_namespace

    assert normalise_namespace("nimble1") == "/nimble1" and normalise_namespace("/") == "/"
    assert namespace_args("/lab/nimble2") == ["-r", "__ns:=/lab/nimble2", "-r", "/clock:=/lab/nimble2/clock"]
    assert namespace_args("") == []
    for bad in ("/1robot", "/a b", "/a//b", "/a-b"):
        with pytest.raises(NamespaceError, match="not valid"):
            normalise_namespace(bad)


# -- time and QoS (docs/architecture.md, "Time" and "QoS") ---------------------------------
@pytest.mark.parametrize("module, name, params, expected", [
    ("flapping_sil.nodes.autopilot_node", "autopilot", (), True),
    ("flapping_sil.nodes.mocap_node", "mocap", (), True),
    ("flapping_sil.nodes.pilot_node", "pilot", (), True),
    ("flapping_sil.nodes.plant_node", "plant", (), False),              # it owns /clock
    ("flapping_sil.nodes.autopilot_node", "autopilot", ("mode:=realtime",), False),
    ("flapping_sil.nodes.autopilot_node", "autopilot", ("use_sim_time:=false",), False),   # a user's choice stands
])
def test_lockstep_nodes_run_on_the_plants_sim_time(tmp_path, module, name, params, expected):
    with _parameters_of(module, short_scenario(tmp_path), name, *params) as (_, get, output):
        assert get(["use_sim_time"])[0].bool_value is expected
    assert "Traceback" not in output[0], output[0]


def test_the_qos_table_in_the_docs_is_the_one_the_nodes_use():
    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip(" `") for c in line.strip().strip("|").split("|")]
        cells[0] = cells[0].split("`")[0].strip()          # "/sim/tick` (each robot's ...)"
        if len(cells) == 3 and cells[0].startswith("/") and cells[0] in topics.TOPIC_QOS["lockstep"]:
            rows[cells[0]] = cells[1:]
    assert set(rows) == set(topics.TOPIC_QOS["lockstep"]), sorted(rows)
    for topic, (lockstep, realtime) in rows.items():
        for mode, cell in (("lockstep", lockstep), ("realtime", realtime)):
            q = topics.topic_qos(topic, mode)
            assert cell.startswith(f"{q.reliability}, {q.durability}, depth {q.depth}"), (topic, mode, cell)
    from flapping_sil.nodes.step_gate import PROGRESS_QOS
    q = PROGRESS_QOS
    progress = f"| `{topics.TOPIC_RECORDER_PROGRESS}` (each robot's, lockstep) | {q.reliability.name.lower()}, " \
               f"{q.durability.name.lower()}, depth {q.depth} |"
    assert progress in text


def test_a_default_qos_subscriber_gets_the_realtime_imu(tmp_path):
    """Real time offers volatile streams: rclpy's default profile (reliable, volatile, 10)
    matches /imu and gets it; the mocap stream is best effort (sensor data) and a sensor-data
    subscriber gets it."""
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    imu_ticks, mocap = [], []
    rclpy.init()
    node = rclpy.create_node("default_qos_listener")
    node.create_subscription(Imu, topics.TOPIC_IMU, lambda m: imu_ticks.append(common.tick_of_stamp(
        m.header.stamp, 1 / 512)), QoSProfile(depth=10))
    node.create_subscription(Odometry, topics.TOPIC_MOCAP, mocap.append, qos_profile_sensor_data)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    log = io.StringIO()
    try:
        code = run_graph(short_scenario(tmp_path, duration=3.0), 0, mode="realtime", log=log,
                         node_params=REALTIME_ANY_TIMING)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    assert code == 0, log.getvalue()[-2000:]
    # from when it matched to the end (volatile: no history before that; a reader slower than
    # 512 Hz loses some from its depth-10 queue, none are held back as with transient local)
    n = 3 * 512
    assert imu_ticks and max(imu_ticks) >= n - 12, (len(imu_ticks), imu_ticks[:5])
    assert len(imu_ticks) >= 0.3 * (n - min(imu_ticks)), (len(imu_ticks), min(imu_ticks))
    assert mocap


def test_a_default_qos_subscriber_gets_the_lockstep_imu(tmp_path):
    """rclpy's default profile (reliable, volatile, 10) gets the lockstep /imu: one there
    before the run from the start, a new participant joining mid-flight at once, as the
    shallow transient-local history has filled (a 4096-deep one held it back for 8 s,
    docs/architecture.md, QoS); and a reader that cannot match (transient local of the
    volatile /tf) does not hold up the start."""
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import Imu
    from tf2_msgs.msg import TFMessage

    def tick(m) -> int:
        return common.tick_of_stamp(m.header.stamp, 1 / 512)

    early, late, joined_at = [], [], []
    spinners = []

    def spin(node, context) -> None:
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        spinners.append((executor, node, context))

    def join_late() -> None:               # its own context: a participant new to the graph
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node("late_listener", context=context)
        node.create_subscription(Imu, topics.TOPIC_IMU, lambda m: late.append((tick(m), time.monotonic())),
                                QoSProfile(depth=10))
        joined_at.append(time.monotonic())
        spin(node, context)

    def on_early(m) -> None:
        early.append(tick(m))
        if len(early) == 2 * topics.LOCKSTEP_DEPTH:
            threading.Thread(target=join_late).start()

    rclpy.init()
    node = rclpy.create_node("default_qos_listener")
    node.create_subscription(Imu, topics.TOPIC_IMU, on_early, QoSProfile(depth=10))
    node.create_subscription(TFMessage, topics.TOPIC_TF, lambda m: None,
                             QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    spin(node, None)
    log = io.StringIO()
    try:
        code = run_graph(short_scenario(tmp_path, duration=6.0), 0, log=log)
    finally:
        for executor, spun, context in spinners:
            executor.shutdown()
            spun.destroy_node()
            rclpy.shutdown(context=context)
    assert code == 0, log.getvalue()[-2000:]
    n = 6 * 512
    # a volatile reader may lose a writer's first samples: the plant waits until its writers
    # have matched every reader it knows, but the reader's side of the match can lag under
    # load (seen in CI: its first message was tick 137, 0.27 s in), and the graph's own
    # readers are transient local for that; a depth-10 reader slower than the graph misses
    # some between; none are held back (a 4096-deep history held everything for 8 s)
    assert early[0] < 512 and max(early) == n - 1, (early[:5], max(early))
    assert len(early) >= 0.3 * n, len(early)
    # (discovery of a new participant takes a moment: 3.4 s on a loaded CI run, measured:
    # Fast DDS announces a participant a few times at start, then every 3 s; the flight
    # lasts long enough for one missed start)
    assert late and late[0][1] - joined_at[0] < 5.0 and late[-1][0] == n - 1, (late[:3], joined_at)


def test_in_real_time_tick_0_is_sent_again_until_answered_and_each_node_answers_it_again(tmp_path):
    """A volatile reader can lose a writer's first sample (docs/architecture.md, QoS), and in
    real time nobody answers without tick 0 (seen: a run waiting 120 s for its first command).
    So the plant sends tick 0 again, the same messages, until the controller answers, and the
    pilot, the mocap (its count only) and the autopilot answer a repeated tick again."""
    from sensor_msgs.msg import Imu

    from flapping_sil.nodes.autopilot_node import AutopilotNode
    from flapping_sil.nodes.mocap_node import MocapNode
    from flapping_sil.nodes.pilot_node import PilotNode
    from flapping_sil.nodes.plant_node import PlantNode

    path = short_scenario(tmp_path)

    def recorded(pub) -> list:
        sent = []
        pub.publish = sent.append              # what the node hands its publisher
        return sent

    rclpy.init(args=["--ros-args", "-p", f"scenario:={path}", "-p", "mode:=realtime"])
    try:
        plant = PlantNode()
        plant.started = True
        imu_sent, truth_sent = recorded(plant.pub_imu), recorded(plant.pub_truth)
        plant.publish_tick()
        plant.resend_tick0()
        plant.resend_tick0()
        assert len(imu_sent) == 3 and imu_sent[1] is imu_sent[0] and imu_sent[2] is imu_sent[0]
        assert len(truth_sent) == 3                            # the same sample: no new IMU noise drawn
        plant.answered = 0                                     # the controller has answered
        plant.resend_tick0()
        assert len(imu_sent) == 3
        imu, truth = imu_sent[0], truth_sent[0]
        plant.destroy_node()

        pilot = PilotNode()
        setpoints = recorded(pilot.pub)
        pilot.on_imu(imu)
        pilot.on_imu(imu)
        assert len(setpoints) == 2 and setpoints[1] is setpoints[0] and setpoints[0].tick == 0
        pilot.destroy_node()

        mocap = MocapNode()
        samples, counts = recorded(mocap.pub), recorded(mocap.pub_tick)
        mocap.on_truth(truth)
        mocap.on_truth(truth)
        assert len(counts) == 2 and counts[1] is counts[0] and list(counts[0].data)[0] == 0
        assert len(samples) == mocap.sent                      # a sample is never sent twice
        mocap.destroy_node()

        autopilot = AutopilotNode()
        commands = recorded(autopilot.pub_cmd)
        recorded(autopilot.pub_status)
        autopilot.k = 1                                        # it has answered tick 0 ...
        autopilot.last_answer = [(autopilot.pub_cmd, "command 0")]
        autopilot.on_imu(imu)                                  # ... and gets tick 0 again
        assert commands == ["command 0"]
        autopilot.destroy_node()
    finally:
        rclpy.shutdown()


def test_in_real_time_the_autopilot_goes_on_without_lost_mocap_samples(tmp_path):
    """A tick's mocap samples announced but never received (best effort) do not hold the
    real-time autopilot; in lockstep nothing is lost and it waits for every one."""
    from flapping_sil.nodes.autopilot_node import AutopilotNode

    path = short_scenario(tmp_path)
    for mode, expected in (("realtime", True), ("lockstep", False)):
        rclpy.init(args=["--ros-args", "-p", f"scenario:={path}", "-p", f"mode:={mode}"])
        try:
            node = AutopilotNode()
            node.imu[0] = np.zeros(6)
            node.setpoints[0] = {"pitch_sp": 0.0, "dihedral_sp": 0.0, "freq_sp": 0.0, "mode": 0.0}
            node.mocap_totals[0] = 1                  # the mocap sent one sample; none arrived
            assert node.ready(0) is expected, mode
            node.destroy_node()
        finally:
            rclpy.shutdown()


def test_a_node_that_cannot_start_says_why_on_diagnostics(tmp_path):
    """A configuration error ends the node with exit 2 and one console line, and a monitor
    on /diagnostics reads the same reason as an ERROR named after the node."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    reports = []
    rclpy.init()
    node = rclpy.create_node("diagnostics_monitor")
    node.create_subscription(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, reports.append, common.DIAGNOSTICS_QOS)
    try:
        time.sleep(0.5)                           # the monitor is there before the node
        proc = _spawn("flapping_sil.nodes.plant_node", short_scenario(tmp_path), "watchdog_action:=warp")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (proc.poll() is not None and reports):
            rclpy.spin_once(node, timeout_sec=0.05)
        code = proc.wait(timeout=30)
        out = proc.stdout.read()
    finally:
        node.destroy_node()
        rclpy.shutdown()
    assert code == 2 and out.count("configuration error") == 1, out
    statuses = [s for r in reports for s in r.status]
    assert [s.name for s in statuses] == ["/plant"], statuses
    assert statuses[0].level == DiagnosticStatus.ERROR and "watchdog_action" in statuses[0].message


def test_the_loggers_parameters_are_read_only(tmp_path):
    """Read once at start: a change while recording is refused, not accepted and ignored."""
    from rclpy.parameter import Parameter

    with _parameters_of("flapping_sil.nodes.logger_node", short_scenario(tmp_path), "logger",
                        f"bag:={tmp_path / 'bag'}") as (set_one, _, output):
        for name, value in (("bag", "elsewhere"), ("regex", ".*"), ("compression", "zstd"),
                            ("flush_interval_s", 1.0), ("drain_timeout_s", 5.0), ("chunk_size", 4096)):
            res = set_one(Parameter(name, value=value))
            assert not res.successful and "read-only" in res.reason, name
    assert "Traceback" not in output[0], output[0]
