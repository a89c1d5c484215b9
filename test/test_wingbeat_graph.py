"""Wingbeat-resolved robots (the four-bar robot, the RoboBee) in the node graph: plant and
once-per-wingbeat controller as separate processes over DDS, recorded by the logger; the
recorded flight equals the robot's batch loop bit for bit, and every recorded message
equals the offline export's byte for byte; bad commands are refused and a silent
controller ends the run."""

from __future__ import annotations

import io
import math
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry

from flapping_sil import topics
from flapping_sil.bags import cdr
from flapping_sil.bags.reader import iter_raw
from flapping_sil.bags.wingbeat import compare_flights, export_flight, read_flight
from flapping_sil.cli.graph import run_wingbeat_graph
from flapping_sil.engine.wingbeat_run import fly_parts, load_wingbeat_run
from flapping_sil.models import fourbar as fb
from flapping_sil.robots.fourbar import load_fourbar_run
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"


def short(tmp_path: Path, name: str, wingbeats: int) -> Path:
    text = (SCENARIOS / name).read_text()
    for n in (40, 60, 120, 260):
        text = text.replace(f"wingbeats: {n}", f"wingbeats: {wingbeats}")
    path = tmp_path / name
    path.write_text(text)
    return path


def by_topic(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = defaultdict(list)
    for m in iter_raw(bag):
        out[m.topic].append(m.data)
    return out


@pytest.mark.parametrize("scenario, wingbeats, imu_per_wingbeat", [
    ("fourbar_perturbation_nose_down.yaml", 12, 60),     # 10 samples in each of six pieces
    ("robobee_perturbation_nose_down.yaml", 6, 8),       # one per control tick
    ("robobee_turn.yaml", 24, 8),                        # hover, then forward flight from wingbeat 20
])
def test_the_recorded_graph_flight_is_the_batch_flight(tmp_path, scenario, wingbeats, imu_per_wingbeat):
    path = short(tmp_path, scenario, wingbeats)
    bag = tmp_path / "bag"
    log = io.StringIO()
    assert run_wingbeat_graph(path, bag=bag, log=log) == 0, log.getvalue()[-3000:]
    run = load_wingbeat_run(path)
    batch = run.fly_batch()
    assert compare_flights(fly_parts(run), batch, run.body_index, run.body_index).identical
    diff = compare_flights(read_flight(bag, run.input_names), batch, 0, run.body_index)
    assert diff.identical and diff.wingbeats == wingbeats
    # every message the nodes published, as the offline export writes it
    exported = tmp_path / "exported"
    export_flight(run, exported)
    graph, offline = by_topic(bag), by_topic(exported)
    assert set(graph) == {"/clock", "/imu", "/ground_truth", "/mocap/odometry", "/section_state",
                          "/pilot/velocity_setpoint", "/actuator_controls", "/tf", "/tf_static"}
    # the motion capture at its rate, less its dropouts (1 % in bursts of 3)
    end = cdr.deserialize(graph["/clock"][-1], "rosgraph_msgs/msg/Clock").clock      # the last section's time
    duration = end.sec + end.nanosec * 1e-9
    assert 0.9 * duration * run.mocap.rate_hz < len(graph["/mocap/odometry"]) <= duration * run.mocap.rate_hz + 1
    assert len(graph["/pilot/velocity_setpoint"]) == wingbeats and len(graph["/clock"]) == wingbeats + 1
    assert len(graph["/tf"]) == wingbeats + 1 and len(graph["/tf_static"]) == 1
    for topic, messages in offline.items():
        assert graph[topic] == messages, topic
    assert len(graph["/imu"]) == wingbeats * imu_per_wingbeat
    assert f"flew {wingbeats} wingbeats" in log.getvalue()


def test_the_cli_flies_a_scenario_in_a_namespace_and_compares_its_bag(tmp_path, capsys):
    from flapping_sil.cli.main import main

    path = short(tmp_path, "fourbar_perturbation_gust.yaml", 6)
    bag = tmp_path / "bag"
    assert main(["run", str(path), "--namespace", "fb1", "--bag", str(bag)]) == 0
    assert main(["wingbeat-compare", str(bag), "--scenario", str(path), "--namespace", "/fb1"]) == 0
    assert "identical, bit for bit" in capsys.readouterr().out
    # the root namespace has no flight in this bag
    assert main(["wingbeat-compare", str(bag), "--scenario", str(path)]) == 2
    assert "no /section_state" in capsys.readouterr().err
    assert main(["run", str(path), "--mode", "realtime"]) == 2
    assert "lockstep" in capsys.readouterr().err


def test_simulate_flies_a_fourbar_scenario_and_exports_its_bag(tmp_path, capsys):
    from flapping_sil.cli.main import main

    path = short(tmp_path, "fourbar_perturbation_nose_down.yaml", 15)
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--bags", str(tmp_path / "bags")]) == 0
    text = capsys.readouterr().out
    assert "settled after" in text and "bit for bit alike" in text
    sections = np.loadtxt(out / "sections.csv", delimiter=",", skiprows=1)
    assert sections.shape == (16, 14)
    durations = np.loadtxt(out / "commands.csv", delimiter=",", skiprows=1)
    assert durations.shape == (15, 6) and np.all(durations > 0.0)
    assert main(["simulate", str(path), "--repeats", "3"]) == 2
    assert "--repeats and --seed do not apply" in capsys.readouterr().err


def test_every_shipped_fourbar_scenario_loads():
    files = sorted(SCENARIOS.glob("fourbar_*.yaml"))
    assert {p.stem for p in files} >= {"fourbar_hover", "fourbar_perturbation_nose_down"}
    for path in files:
        run = load_fourbar_run(path)
        assert run.wingbeats >= 40 and run.design.spectral_radius < 1.0
        assert (run.perturbation.kind == "none") == np.array_equal(run.start, run.orbit.state)


def test_the_robobee_scenarios_recover_in_the_batch_loop():
    """Each shipped RoboBee scenario, flown in its batch loop, ends near its set point."""
    for path in sorted(SCENARIOS.glob("robobee_*.yaml")):
        run = load_wingbeat_run(path)
        flight = run.fly_batch()
        assert len(flight.inputs) == run.wingbeats >= 60
        text = run.describe(flight)
        position_mm = float(text.split("final position error ")[1].split(" mm")[0])
        attitude_deg = float(text.split("roll/pitch error ")[1].split(" deg")[0])
        assert position_mm < 20.0 and attitude_deg < 1.0, (path.name, text)


@pytest.mark.parametrize("scenario, edit, key", [
    ("fourbar_perturbation_nose_down", ("wingbeats: 40", "wingbeats: 0"), "wingbeats"),
    ("fourbar_perturbation_nose_down", ("kind: nose_down", "kind: sideways"), "perturbation.kind"),
    ("fourbar_perturbation_nose_down", ("robot: fourbar", "robot: fourbar\nduration_s: 3"), "duration_s"),
    ("fourbar_perturbation_nose_down", ("plant:\n", "plant:\n  mass: 1\n"), "plant.mass"),
    ("robobee_forward_05ms", ("speed: 0.5", "speed: 5.0"), "set_point.speed"),
    ("robobee_forward_05ms", ("wingbeats: 120", "wingbeats: many"), "wingbeats"),
    ("robobee_forward_05ms", ("robot: robobee", "robot: robobe"), "robot"),
])
def test_a_bad_wingbeat_scenario_says_what_is_wrong(tmp_path, scenario, edit, key):
    from flapping_sil.config import ConfigError

    text = (SCENARIOS / f"{scenario}.yaml").read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_wingbeat_run(bad)


def test_the_plant_refuses_bad_commands_and_ends_when_the_controller_falls_silent(tmp_path):
    path = short(tmp_path, "fourbar_hover.yaml", 20)
    proc = subprocess.Popen([sys.executable, "-m", "flapping_sil.nodes.wingbeat_plant_node", "--ros-args",
                             "-p", f"scenario:={path}", "-p", "watchdog_timeout_s:=1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = load_fourbar_run(path)
    rclpy.init()
    node = rclpy.create_node("misbehaving_controller")
    sections = []
    try:
        pub = node.create_publisher(ActuatorControls, "actuator_controls", common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, "section_state", lambda m: sections.append(m), common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, "section_state", lambda m: None, common.LOCKSTEP_QOS)   # a pilot
        node.create_subscription(Odometry, "ground_truth", lambda m: None, common.LOCKSTEP_QOS)    # a mocap
        answered = 0
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
            while answered < min(len(sections), 4):        # four answers, then silence
                u = run.orbit.control.copy()
                if answered == 1:
                    u[2] = math.nan                        # not a wingbeat
                names = list(fb.INPUT_NAMES) if answered != 2 else ["a", "b", "c", "d", "e", "f"]
                pub.publish(ActuatorControls(tick=answered, controls=[float(v) for v in u], names=names))
                answered += 1
        code = proc.wait(timeout=30)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        if proc.poll() is None:
            proc.kill()
        out = proc.stdout.read()
    assert code == 3, out[-3000:]
    assert out.count("command refused") == 2
    assert "positive durations" in out and "names ['a'" in out
    assert "the controller is silent" in out and "Traceback" not in out
    assert len(sections) == 5                  # sections 0-4: the fourth answer was flown


def test_a_missing_scenario_is_a_configuration_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "flapping_sil.nodes.wingbeat_controller_node", "--ros-args",
                           "-p", f"scenario:={tmp_path / 'nope.yaml'}"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "configuration error" in proc.stderr and "nope.yaml" in proc.stderr


def test_the_topics_are_relative_and_lockstep():
    assert topics.relative(topics.TOPIC_SECTION_STATE) == "section_state"
    assert topics.in_namespace(topics.TOPIC_ACTUATOR_CONTROLS, "/fb1") == "/fb1/actuator_controls"
    qos = topics.topic_qos(topics.TOPIC_SECTION_STATE, "lockstep")
    assert (qos.reliability, qos.durability) == ("reliable", "transient_local")


# -- wingbeat.launch.py's argument checks (flapping_sil/cli/wingbeat_launch.py), without `launch`
EXECUTABLES = ("autopilot", "flapping-sil", "logger", "mocap", "pilot", "plant", "replay", "scheduled_pd",
               "wingbeat_controller", "wingbeat_mocap", "wingbeat_pilot", "wingbeat_plant")


def launch_args(**given: str) -> dict[str, str]:
    from flapping_sil.cli import wingbeat_launch

    defaults = {"scenario": "fourbar_hover", "controller": "wingbeat_controller", "namespace": "/", "bag": ""}
    assert set(defaults) == set(wingbeat_launch.ARGUMENTS)
    return {**defaults, **given}


def test_the_wingbeat_launch_resolves_its_nodes(tmp_path):
    from flapping_sil.cli import wingbeat_launch

    config = wingbeat_launch.resolve(launch_args(namespace="fb1", bag="rec"), SCENARIOS, EXECUTABLES, tmp_path)
    assert config.scenario == (SCENARIOS / "fourbar_hover.yaml").resolve()
    assert config.summary() == f"flying fourbar_hover (fourbar, 40 wingbeats), controller wingbeat_controller, " \
                               f"namespace /fb1, recording to {tmp_path / 'rec'}"
    nodes = config.nodes()
    assert [(e, n) for e, n, _ in nodes] == [("wingbeat_plant", "plant"), ("wingbeat_mocap", "mocap"),
                                             ("wingbeat_pilot", "pilot"), ("wingbeat_controller", "controller"),
                                             ("logger", "logger")]
    assert nodes[0][2]["wait_for_nodes"] == nodes[1][2]["wait_for_nodes"] == ["logger"]
    assert {"section_state", "pilot/velocity_setpoint", "mocap/odometry"} <= set(nodes[4][2]["topics"])
    bee = wingbeat_launch.resolve(launch_args(scenario="robobee_hover"), SCENARIOS, EXECUTABLES, tmp_path)
    assert (bee.robot, bee.wingbeats, bee.bag) == ("robobee", 60, None)


@pytest.mark.parametrize("given, message", [
    ({"scenario": "step_30_nominal"}, "no shipped scenario of that name and no such file; shipped: fourbar_hover"),
    ({"controller": "autopilot"}, "controller:=autopilot: not a wingbeat controller of flapping_sil; "
                                  "controllers: wingbeat_controller"),
    ({"controller": "wingbeat_plant"}, "not a wingbeat controller"),
    ({"namespace": "/1fb"}, "namespace:=/1fb"),
    ({"scenario": "nope/x.yaml"}, "file not found"),
])
def test_the_wingbeat_launch_refuses_bad_arguments_in_one_line(tmp_path, given, message):
    from flapping_sil.cli import wingbeat_launch
    from flapping_sil.cli.launch_support import LaunchArgumentError

    with pytest.raises(LaunchArgumentError) as info:
        wingbeat_launch.resolve(launch_args(**given), SCENARIOS, EXECUTABLES, tmp_path)
    text = str(info.value)
    assert text.startswith("wingbeat.launch.py: ") and message in text and "\n" not in text


def test_the_nimble_launch_sends_a_wingbeat_scenario_to_its_own_launch_file(tmp_path):
    from flapping_sil.cli import launch_support as support
    from flapping_sil.cli.launch_support import LaunchArgumentError

    args = {"scenario": str(SCENARIOS / "fourbar_hover.yaml"), "run": "0", "mode": "", "controller": "autopilot",
            "namespace": "/", "bag": "", "params_file": str(ROOT / "config" / "sil_params.yaml")}
    with pytest.raises(LaunchArgumentError, match="wingbeat.launch.py"):
        support.resolve(args, SCENARIOS, EXECUTABLES, tmp_path)
    assert "fourbar_hover" not in support.shipped_scenarios(SCENARIOS)
    assert "fourbar_hover" in support.shipped_scenarios(SCENARIOS, "fourbar")
    assert "robobee_hover" in support.shipped_scenarios(SCENARIOS, "robobee")


def test_the_wingbeat_launch_file_uses_only_what_its_support_modules_have():
    """wingbeat.launch.py cannot be imported here (no `launch`): its syntax and the names it takes from us."""
    import ast

    from flapping_sil.cli import launch_support as support
    from flapping_sil.cli import wingbeat_launch

    tree = ast.parse((ROOT / "launch" / "wingbeat.launch.py").read_text())
    for alias, module in (("wingbeat", wingbeat_launch), ("support", support)):
        used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                and isinstance(n.value, ast.Name) and n.value.id == alias}
        assert used and all(hasattr(module, name) for name in used), (alias, sorted(used))
