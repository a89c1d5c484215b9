"""The four-bar robot in the node graph: plant and once-per-wingbeat controller as separate
processes over DDS, recorded by the logger; the recorded flight equals the batch loop's
bit for bit, and every recorded message equals the offline export's byte for byte; bad
commands are refused and a silent controller ends the run."""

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
from flapping_sil.bags.fourbar import compare_flights, export_flight, read_flight
from flapping_sil.bags.reader import iter_raw
from flapping_sil.cli.graph import run_fourbar_graph
from flapping_sil.engine.fourbar_loop import fly_regulated
from flapping_sil.engine.fourbar_scenario import load_fourbar_run
from flapping_sil.models import fourbar as fb
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"


def short(tmp_path: Path, name: str, wingbeats: int) -> Path:
    text = (SCENARIOS / name).read_text().replace("wingbeats: 40", f"wingbeats: {wingbeats}")
    text = text.replace("wingbeats: 60", f"wingbeats: {wingbeats}").replace("fourbar/fourbar.yaml",
                                                                            str(ROOT / "config/fourbar/fourbar.yaml"))
    path = tmp_path / name
    path.write_text(text)
    return path


def by_topic(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = defaultdict(list)
    for m in iter_raw(bag):
        out[m.topic].append(m.data)
    return out


def test_the_recorded_graph_flight_is_the_batch_flight(tmp_path):
    path = short(tmp_path, "fourbar_perturbation_nose_down.yaml", 12)
    bag = tmp_path / "bag"
    log = io.StringIO()
    assert run_fourbar_graph(path, bag=bag, log=log) == 0, log.getvalue()[-3000:]
    run = load_fourbar_run(path)
    recorded = read_flight(bag)
    batch = fly_regulated(run.model, run.design.gains, run.start, run.wingbeats, run.orbit.steps_per_piece)
    diff = compare_flights(recorded, batch)
    assert diff.identical and diff.wingbeats == 12
    # every message the nodes published, as the offline export writes it
    exported = tmp_path / "exported"
    export_flight(run, exported)
    graph, offline = by_topic(bag), by_topic(exported)
    assert set(graph) == {"/clock", "/imu", "/ground_truth", "/section_state", "/actuator_controls"}
    for topic, messages in offline.items():
        assert graph[topic] == messages, topic
    assert len(graph["/imu"]) == 12 * 60          # 10 samples in each of six pieces per wingbeat
    assert "flew 12 wingbeats" in log.getvalue()


def test_the_cli_flies_a_scenario_in_a_namespace_and_compares_its_bag(tmp_path, capsys):
    from flapping_sil.cli.main import main

    path = short(tmp_path, "fourbar_perturbation_gust.yaml", 6)
    bag = tmp_path / "bag"
    assert main(["run", str(path), "--namespace", "fb1", "--bag", str(bag)]) == 0
    assert main(["fourbar-compare", str(bag), "--scenario", str(path), "--namespace", "/fb1"]) == 0
    assert "identical, bit for bit" in capsys.readouterr().out
    # the root namespace has no four-bar flight in this bag
    assert main(["fourbar-compare", str(bag), "--scenario", str(path)]) == 2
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
    durations = np.loadtxt(out / "durations.csv", delimiter=",", skiprows=1)
    assert np.all(np.abs(durations.sum(axis=1)[:, None] - durations.sum(axis=1)) < 0.01)
    assert main(["simulate", str(path), "--repeats", "3"]) == 2
    assert "--repeats and --seed do not apply" in capsys.readouterr().err


def test_every_shipped_fourbar_scenario_loads():
    files = sorted(SCENARIOS.glob("fourbar_*.yaml"))
    assert {p.stem for p in files} >= {"fourbar_hover", "fourbar_perturbation_nose_down"}
    for path in files:
        run = load_fourbar_run(path)
        assert run.wingbeats >= 40 and run.design.spectral_radius < 1.0
        assert (run.perturbation.kind == "none") == np.array_equal(run.start, run.orbit.state)


@pytest.mark.parametrize("edit, key", [
    (("wingbeats: 40", "wingbeats: 0"), "wingbeats"),
    (("kind: nose_down", "kind: sideways"), "perturbation.kind"),
    (("robot: fourbar", "robot: fourbar\nduration_s: 3"), "duration_s"),
    (("plant:\n", "plant:\n  mass: 1\n"), "plant.mass"),
])
def test_a_bad_fourbar_scenario_says_what_is_wrong(tmp_path, edit, key):
    from flapping_sil.config import ConfigError

    text = (SCENARIOS / "fourbar_perturbation_nose_down.yaml").read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_fourbar_run(bad)


def test_the_plant_refuses_bad_commands_and_ends_when_the_controller_falls_silent(tmp_path):
    path = short(tmp_path, "fourbar_hover.yaml", 20)
    proc = subprocess.Popen([sys.executable, "-m", "flapping_sil.nodes.fourbar_plant_node", "--ros-args",
                             "-p", f"scenario:={path}", "-p", "watchdog_timeout_s:=1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = load_fourbar_run(path)
    rclpy.init()
    node = rclpy.create_node("misbehaving_controller")
    sections = []
    try:
        pub = node.create_publisher(ActuatorControls, "actuator_controls", common.LOCKSTEP_QOS)
        node.create_subscription(Odometry, "section_state", lambda m: sections.append(m), common.LOCKSTEP_QOS)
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
    proc = subprocess.run([sys.executable, "-m", "flapping_sil.nodes.fourbar_controller_node", "--ros-args",
                           "-p", f"scenario:={tmp_path / 'nope.yaml'}"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "configuration error" in proc.stderr and "nope.yaml" in proc.stderr


def test_the_topics_are_relative_and_lockstep():
    assert topics.relative(topics.TOPIC_SECTION_STATE) == "section_state"
    assert topics.in_namespace(topics.TOPIC_ACTUATOR_CONTROLS, "/fb1") == "/fb1/actuator_controls"
    qos = topics.topic_qos(topics.TOPIC_SECTION_STATE, "lockstep")
    assert (qos.reliability, qos.durability) == ("reliable", "transient_local")


# -- fourbar.launch.py's argument checks (flapping_sil/cli/fourbar_launch.py), without `launch`
EXECUTABLES = ("autopilot", "flapping-sil", "fourbar_controller", "fourbar_plant", "logger", "mocap", "pilot",
               "plant", "replay", "scheduled_pd")


def launch_args(**given: str) -> dict[str, str]:
    from flapping_sil.cli import fourbar_launch

    defaults = {"scenario": "fourbar_hover", "controller": "fourbar_controller", "namespace": "/", "bag": ""}
    assert set(defaults) == set(fourbar_launch.ARGUMENTS)
    return {**defaults, **given}


def test_the_fourbar_launch_resolves_its_nodes(tmp_path):
    from flapping_sil.cli import fourbar_launch

    config = fourbar_launch.resolve(launch_args(namespace="fb1", bag="rec"), SCENARIOS, EXECUTABLES, tmp_path)
    assert config.scenario == (SCENARIOS / "fourbar_hover.yaml").resolve()
    assert config.summary() == f"flying fourbar_hover (40 wingbeats), controller fourbar_controller, namespace /fb1, " \
                               f"recording to {tmp_path / 'rec'}"
    nodes = config.nodes()
    assert [(e, n) for e, n, _ in nodes] == [("fourbar_plant", "plant"), ("fourbar_controller", "controller"),
                                             ("logger", "logger")]
    assert nodes[0][2]["wait_for_nodes"] == ["logger"] and "section_state" in nodes[2][2]["topics"]


@pytest.mark.parametrize("given, message", [
    ({"scenario": "step_30_nominal"}, "no shipped scenario of that name and no such file; shipped: fourbar_hover"),
    ({"controller": "autopilot"}, "controller:=autopilot: not a four-bar controller of flapping_sil; "
                                  "controllers: fourbar_controller"),
    ({"controller": "fourbar_plant"}, "not a four-bar controller"),
    ({"namespace": "/1fb"}, "namespace:=/1fb"),
])
def test_the_fourbar_launch_refuses_bad_arguments_in_one_line(tmp_path, given, message):
    from flapping_sil.cli import fourbar_launch
    from flapping_sil.cli.launch_support import LaunchArgumentError

    with pytest.raises(LaunchArgumentError) as info:
        fourbar_launch.resolve(launch_args(**given), SCENARIOS, EXECUTABLES, tmp_path)
    text = str(info.value)
    assert text.startswith("fourbar.launch.py: ") and message in text and "\n" not in text


def test_the_nimble_launch_sends_a_fourbar_scenario_to_its_own_launch_file(tmp_path):
    from flapping_sil.cli import launch_support as support
    from flapping_sil.cli.launch_support import LaunchArgumentError

    args = {"scenario": str(SCENARIOS / "fourbar_hover.yaml"), "run": "0", "mode": "", "controller": "autopilot",
            "namespace": "/", "bag": "", "params_file": str(ROOT / "config" / "sil_params.yaml")}
    with pytest.raises(LaunchArgumentError, match="fourbar.launch.py"):
        support.resolve(args, SCENARIOS, EXECUTABLES, tmp_path)
    assert "fourbar_hover" not in support.shipped_scenarios(SCENARIOS)
    assert "fourbar_hover" in support.shipped_scenarios(SCENARIOS, "fourbar")


def test_the_fourbar_launch_file_uses_only_what_its_support_modules_have():
    """fourbar.launch.py cannot be imported here (no `launch`): its syntax and the names it takes from us."""
    import ast

    from flapping_sil.cli import fourbar_launch
    from flapping_sil.cli import launch_support as support

    tree = ast.parse((ROOT / "launch" / "fourbar.launch.py").read_text())
    for alias, module in (("fourbar", fourbar_launch), ("support", support)):
        used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                and isinstance(n.value, ast.Name) and n.value.id == alias}
        assert used and all(hasattr(module, name) for name in used), (alias, sorted(used))
