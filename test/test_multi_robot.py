"""Several robots in one simulation (separate processes, real DDS): one /clock, each robot's
flight its solo run's, one bag, and the fault rules of a single graph."""

from __future__ import annotations

import io
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from flapping_sil import topics  # noqa: E402
from flapping_sil.cli.graph import run_simulation  # noqa: E402
from flapping_sil.cli.main import main  # noqa: E402
from flapping_sil.cli.simulation import Robot  # noqa: E402
from flapping_sil.engine.batch import simulate  # noqa: E402
from flapping_sil.engine.scenario import build_runs, load_scenario  # noqa: E402
from flapping_sil.frames import quaternion_to_pitch  # noqa: E402
from flapping_sil.nodes import common  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def scenario(tmp_path: Path, name: str, duration: float, command_delay_ticks: int = 0) -> Path:
    """The nominal step, ``duration`` long, as ``name``.yaml (distinct files tell the robots' processes apart)."""
    text = (ROOT / "config" / "scenarios" / "step_30_nominal.yaml").read_text()
    assert "  substeps: 1\n" in text
    text = (text.replace("duration_s: 5.0", f"duration_s: {duration}")
            .replace("  substeps: 1\n", f"  substeps: 1\n  command_delay_ticks: {command_delay_ticks}\n")
            .replace("  params: nimble/", f"  params: {ROOT}/config/nimble/")
            .replace("  params: autopilot/", f"  params: {ROOT}/config/autopilot/"))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def test_two_robots_fly_one_simulation_on_one_clock(tmp_path):
    """Two robots, their own scenario files, lengths and runs, in one simulation recorded to
    one bag: both complete, the bag holds both robots' topics, one /clock from one publisher
    running over the longer flight, and each robot's flight is its solo run's (the batch
    engine's, which the solo graph equals: test_graph.py) to 1e-9. nimble2 flies with the
    one-tick computation delay (its plant pipelined: commands may come while a step waits for the clock)."""
    from flapping_sil.bags.reader import iter_decoded, read_metadata

    robots = [Robot("/nimble1", scenario(tmp_path, "a", 1.0), 0),
              Robot("/nimble2", scenario(tmp_path, "b", 1.5, command_delay_ticks=1), 1)]
    bag = tmp_path / "bag"
    log = io.StringIO()
    code = run_simulation(robots, bag=bag, log=log, params_file=ROOT / "config" / "sil_params.yaml")
    text = log.getvalue()
    assert code == 0, text[-3000:]
    assert text.count("run complete") == 2 and "simulation complete: 2 robots" in text, text[-3000:]

    meta = {t["topic_metadata"]["name"]: t for t in read_metadata(bag)["topics_with_message_count"]}
    assert set(meta) == ({topics.in_namespace(t, r.namespace) for r in robots for t in topics.ROBOT_TOPICS}
                         | {"/clock", "/diagnostics", "/tf", "/tf_static"})
    assert len(meta["/clock"]["topic_metadata"]["offered_qos_profiles"]) == 1      # one publisher: the clock node
    # one TF tree, each robot's frames under its namespace
    moving = {t.child_frame_id for _, m in iter_decoded(bag, ["/tf"]) for t in m.transforms}
    assert moving == {f"{r.namespace.strip('/')}/base_link" for r in robots}, moving
    assert meta["/tf_static"]["message_count"] == len(robots)
    ticks = {r.namespace: load_scenario(r.scenario).n_ticks for r in robots}
    clock = [common.tick_of_stamp(m.clock, 1 / 512) for _, m in iter_decoded(bag, ["/clock"])]
    assert clock == list(range(max(ticks.values())))     # every tick once, in order, until the longer flight's end
    for robot in robots:
        n = ticks[robot.namespace]
        for t in topics.ROBOT_TOPICS:
            if t != topics.TOPIC_MOCAP:
                assert meta[topics.in_namespace(t, robot.namespace)]["message_count"] == n, t
        truth = {}
        for _, m in iter_decoded(bag, [f"{robot.namespace}/ground_truth"]):
            q = m.pose.pose.orientation
            truth[common.tick_of_stamp(m.header.stamp, 1 / 512)] = (quaternion_to_pitch(q.w, q.x, q.y, q.z),
                                                                   m.twist.twist.linear.x)
        assert sorted(truth) == list(range(n))
        s = load_scenario(robot.scenario)
        assert s.settings().command_delay_ticks == (robot.namespace == "/nimble2")
        solo = simulate([build_runs(s)[robot.run]], n, s.settings(), progress=False)
        flown = np.array([truth[k] for k in range(n)])
        assert np.max(np.abs(flown[:, 0] - solo["theta"][0])) < 1e-9, robot
        assert np.max(np.abs(flown[:, 1] - solo["u"][0])) < 1e-9, robot
    statuses = {s.name: s.message for _, d in iter_decoded(bag, ["/diagnostics"]) for s in d.status}
    assert statuses["/nimble1/plant"] == statuses["/nimble2/plant"] == "run complete"
    assert statuses["/clock"].startswith("simulation complete")


def _signal_soon(pattern: str, sig: signal.Signals, log: io.StringIO, sent: list) -> threading.Thread:
    """Send ``sig`` to the process whose command line matches ``pattern`` 2 s after both robots
    started flying; the time goes into ``sent``."""
    def send() -> None:
        import os

        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            pids = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
            if pids and log.getvalue().count("graph discovered") == 2:
                time.sleep(2.0)
                os.kill(int(pids[0]), sig)
                sent.append(time.monotonic())
                return
            time.sleep(0.2)

    thread = threading.Thread(target=send)
    thread.start()
    return thread


def _signal_mid_flight(pattern: str, sig: signal.Signals, sent: list, commands: str, after: int) -> threading.Thread:
    """Send ``sig`` to the process whose command line matches ``pattern`` once ``after``
    messages have come on ``commands``: mid-flight whatever the load (2 s after both robots
    started flying, a loaded run's controller had not yet sent its first command)."""
    from rclpy.context import Context
    from rclpy.qos import QoSProfile

    from flapping_sil.msg import ActuatorCommand

    def send() -> None:
        import os

        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node("mid_flight_watch", context=context)
        seen = []
        node.create_subscription(ActuatorCommand, commands, lambda m: seen.append(1), QoSProfile(depth=10))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and len(seen) < after:
                executor.spin_once(timeout_sec=0.1)
            pids = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
            if len(seen) >= after and pids:
                os.kill(int(pids[0]), sig)
                sent.append(time.monotonic())
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)

    thread = threading.Thread(target=send)
    thread.start()
    return thread


def test_a_robot_that_dies_stops_the_whole_simulation(tmp_path):
    robots = [Robot("/nimble1", scenario(tmp_path, "a", 30.0)), Robot("/nimble2", scenario(tmp_path, "b", 30.0))]
    log, killed = io.StringIO(), []
    killer = _signal_soon(f"autopilot_node.*{robots[1].scenario}", signal.SIGKILL, log, killed)
    code = run_simulation(robots, log=log)
    done = time.monotonic()
    killer.join()
    text = log.getvalue()
    assert code == 1 and killed, text[-3000:]          # a node killed by a signal: 1, as for one graph
    assert "nimble2/autopilot exited with -9: the flight cannot go on; stopping the graph" in text, text[-3000:]
    assert done - killed[0] < 2.5, text[-3000:]        # every robot stopped within a second or so
    assert "run complete" not in text and "Traceback" not in text


def test_a_robots_silent_controller_ends_the_simulation_with_its_plants_watchdog(tmp_path):
    """nimble2's controller freezes: its plant's watchdog (it knows why) speaks first and the
    simulation ends with 3; the clock node waits longer, nimble1's plant (waiting for the
    clock) longer still. (The failed plant may take seconds to exit, its last messages
    unacknowledged by the frozen reader, and the clock node may time out meanwhile: 3 too.)"""
    robots = [Robot("/nimble1", scenario(tmp_path, "a", 30.0)), Robot("/nimble2", scenario(tmp_path, "b", 30.0))]
    log, stopped = io.StringIO(), []
    freezer = _signal_mid_flight(f"autopilot_node.*{robots[1].scenario}", signal.SIGSTOP, stopped,
                                 "/nimble2" + topics.TOPIC_COMMAND, after=200)
    code = run_simulation(robots, log=log, node_params={"plant": ["watchdog_timeout_s:=0.5"]})
    freezer.join()
    text = log.getvalue()
    assert code == 3 and stopped, text[-3000:]
    errors = [line for line in text.splitlines() if "ERROR" in line]
    assert errors and re.match(r"\[nimble2/plant\] .*no actuator command for 0\.\d+ s", errors[0]), errors
    assert not any("[nimble1/plant]" in line for line in errors), errors


def test_a_missing_robot_ends_the_simulation_in_one_line(tmp_path):
    """nimble2's plant waits for a node that never comes, so nimble2 never reports a tick:
    nimble1 flies its first tick and waits on the clock, and the clock node ends the
    simulation after its start-up allowance, naming nimble2 (exit 3)."""
    robots = [Robot("/nimble1", scenario(tmp_path, "a", 1.0)), Robot("/nimble2", scenario(tmp_path, "b", 1.0))]
    log = io.StringIO()
    started = time.monotonic()
    code = run_simulation(robots, log=log, grace_s=2.0, node_params={
        "nimble2/plant": ["wait_for_nodes:=[/nowhere]"], "clock": ["startup_timeout_s:=15.0"]})
    text = log.getvalue()
    assert code == 3, text[-3000:]
    errors = [line for line in text.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "[clock]" in errors[0], errors
    assert re.search(r"no tick from robot /nimble2 in 1\d\.\d s", errors[0]), errors
    assert "nimble1.plant]: graph discovered" in text and "clock exited with 3" in text
    assert time.monotonic() - started < 60


def _node(module: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, "--ros-args", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_the_clock_node_names_robots_that_never_came_and_refuses_a_bad_list():
    done = _node("flapping_sil.nodes.clock_node", "-p", "robots:=[/ghost1,ghost2]", "-p", "startup_timeout_s:=1.0")
    assert done.returncode == 3, done.stderr
    assert "no tick from robot /ghost1, /ghost2 in 1." in done.stderr and "Traceback" not in done.stderr
    for args, expect in ((["-p", "robots:=[/1x]"], "must not have a token that starts with a number"),
                         (["-p", "robots:=[/a,/a]"], "robot /a is listed twice"),
                         ([], "robots: parameter not set")):
        done = _node("flapping_sil.nodes.clock_node", *args)
        assert done.returncode == 2 and expect in done.stderr, done.stderr
        assert done.stderr.count("configuration error") == 1 and "Traceback" not in done.stderr


def test_the_logger_refuses_a_robot_namespace_it_cannot_record(tmp_path):
    for bad in ("/1x", "/"):
        done = _node("flapping_sil.nodes.logger_node", "-p", f"bag:={tmp_path / 'bag'}", "-p", f"namespaces:=[/ok,{bad}]")
        assert done.returncode == 2 and f"namespaces: {bad!r} is not a robot namespace" in done.stderr, done.stderr
        assert "Traceback" not in done.stderr and not (tmp_path / "bag").exists()


def test_an_arbitrated_plant_needs_lockstep(tmp_path):
    done = _node("flapping_sil.nodes.plant_node", "-p", f"scenario:={scenario(tmp_path, 'a', 1.0)}",
                 "-p", "mode:=realtime", "-p", "arbitrated:=true")
    assert done.returncode == 2 and "arbitrated: a shared clock needs mode lockstep" in done.stderr, done.stderr


def test_the_shipped_params_file_reaches_a_robot_in_its_namespace(tmp_path):
    """config/sil_params.yaml keys its nodes /**/NODE: a robot's plant in /nimble1 takes it
    (a plain plant: key would apply in the root namespace only)."""
    from rclpy.parameter_client import AsyncParameterClient

    params = tmp_path / "params.yaml"
    shipped = (ROOT / "config" / "sil_params.yaml").read_text()
    assert "watchdog_timeout_s: 2.0 " in shipped
    params.write_text(shipped.replace("watchdog_timeout_s: 2.0 ", "watchdog_timeout_s: 0.7 "))
    proc = subprocess.Popen([sys.executable, "-m", "flapping_sil.nodes.plant_node", "--ros-args", "--params-file",
                             str(params), "-r", "__ns:=/nimble1", "-p", f"scenario:={scenario(tmp_path, 'a', 1.0)}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node("params_check")
    try:
        client = AsyncParameterClient(node, "/nimble1/plant")
        assert client.wait_for_services(timeout_sec=60.0)
        future = client.get_parameters(["watchdog_timeout_s", "arbitrated"])
        rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
        values = future.result().values
        assert values[0].double_value == 0.7 and values[1].bool_value is False
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)


@pytest.mark.parametrize("args, expect", [
    (["--robot", "nimble1", "--namespace", "/x"], "--namespace and --robot"),
    (["--robot", "1nimble"], "robot '1nimble': namespace '1nimble' is not valid"),
    (["--robot", "nimble1", "--robot", "nimble2=nowhere.yaml"], "scenario file nowhere.yaml does not exist"),
    (["--robot", "nimble1", "--robot", "/nimble1"], "robot /nimble1 is listed twice"),
    (["--robot", "nimble1", "--param", "nimble9/plant:watchdog_timeout_s:=1.0"], "--param for node 'nimble9/plant'"),
])
def test_run_refuses_a_bad_robot_list_before_anything_starts(tmp_path, capsys, args, expect):
    started = time.monotonic()
    assert main(["run", str(scenario(tmp_path, "a", 1.0)), *args]) == 2
    assert expect in capsys.readouterr().err
    assert time.monotonic() - started < 5


class _FakeRobots:
    """This process as the robots' plants (their tick reports) and, optionally, a second /clock publisher."""

    def __init__(self, robots: list[str], squat_clock: bool = False) -> None:
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import UInt64MultiArray

        rclpy.init()
        self.node = rclpy.create_node("fake_robots")
        self.pubs = {r: self.node.create_publisher(UInt64MultiArray, f"{r}/sim/tick", common.LOCKSTEP_QOS)
                     for r in robots}
        self.clock = self.node.create_publisher(Clock, "/clock", common.CLOCK_QOS) if squat_clock else None
        self.msg = UInt64MultiArray

    def report(self, robot: str, k: int, end: int) -> None:
        self.pubs[robot].publish(self.msg(data=[round(k / 512 * 1e9), round(end / 512 * 1e9)]))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown()


def _clock_node(*params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "flapping_sil.nodes.clock_node", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _until(proc: subprocess.Popen, fake: _FakeRobots, what, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and not what() and time.monotonic() < deadline:
        rclpy.spin_once(fake.node, timeout_sec=0.05)


def test_the_clock_node_names_the_robot_it_stands_still_for_and_ends_when_all_are_done():
    from rosgraph_msgs.msg import Clock

    fake = _FakeRobots(["/r1", "/r2"])
    clocks: list[int] = []
    fake.node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.nanosec), common.CLOCK_QOS)
    proc = _clock_node("robots:=[/r1,/r2]", "watchdog_timeout_s:=0.5")
    try:
        _until(proc, fake, lambda: fake.node.count_subscribers("/r2/sim/tick") > 0)
        for k in (0, 1):                            # paced as plants are: a tick once the clock has the last
            fake.report("/r1", k, 10)
            fake.report("/r2", k, 3)
            _until(proc, fake, lambda: len(clocks) > k)
        fake.report("/r1", 2, 10)                   # /r2 stays at tick 1
        _until(proc, fake, lambda: False, timeout=30.0)
        out = proc.communicate(timeout=30)[0]
    finally:
        fake.close()
    assert proc.returncode == 3, out
    assert clocks == [0, round(1e9 / 512)], clocks          # /r1's tick 2 is not the clock's
    assert re.search(r"the clock has stood at 0\.002 s for 0\.\d+ s: robot /r2 reported no tick", out), out

    fake = _FakeRobots(["/r1", "/r2"])
    clocks.clear()
    fake.node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.nanosec), common.CLOCK_QOS)
    proc = _clock_node("robots:=[/r1,/r2]")
    try:
        _until(proc, fake, lambda: fake.node.count_subscribers("/r2/sim/tick") > 0)
        fake.report("/r1", 0, 2)
        fake.report("/r2", 0, 1)
        _until(proc, fake, lambda: len(clocks) > 0)
        fake.report("/r2", 1, 1)                    # /r2 done: the clock follows /r1 alone
        fake.report("/r1", 1, 2)
        _until(proc, fake, lambda: len(clocks) > 1)
        fake.report("/r1", 2, 2)
        _until(proc, fake, lambda: False, timeout=30.0)
        out = proc.communicate(timeout=30)[0]
    finally:
        fake.close()
    assert proc.returncode == 0 and "simulation complete: 2 robots, clock at 0.002 s" in out, out
    assert clocks == [0, round(1e9 / 512)], clocks


def test_the_clock_node_refuses_a_second_clock():
    fake = _FakeRobots(["/r1"], squat_clock=True)
    proc = _clock_node("robots:=[/r1]")
    try:
        _until(proc, fake, lambda: fake.node.count_subscribers("/r1/sim/tick") > 0)
        time.sleep(0.5)                               # discovery names this node to the clock node
        fake.report("/r1", 0, 10)
        _until(proc, fake, lambda: False, timeout=30.0)
        out = proc.communicate(timeout=30)[0]
    finally:
        fake.close()
    assert proc.returncode == 2, out
    assert "refusing to start: /clock already has a publisher, node /fake_robots" in out, out
