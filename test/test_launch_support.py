"""sil.launch.py's argument checks and node wiring (flapping_sil/cli/launch_support.py), without `launch`."""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

from flapping_sil.cli import launch_support as support
from flapping_sil.cli.launch_support import LaunchArgumentError
from flapping_sil.engine.wingbeat_run import scenario_robot

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
PARAMS = ROOT / "config" / "sil_params.yaml"
EXECUTABLES = ("autopilot", "flapping-sil", "logger", "mocap", "pilot", "plant", "replay", "scheduled_pd")


def arguments(**given: str) -> dict[str, str]:
    """The launch file's defaults, with ``given`` replacing some."""
    defaults = {"scenario": "step_30_nominal", "run": "0", "mode": "", "controller": "autopilot",
                "namespace": "/", "bag": "", "params_file": str(PARAMS)}
    assert set(defaults) == set(support.ARGUMENTS)
    return {**defaults, **given}


def resolve(tmp_path: Path, **given: str) -> support.GraphConfig:
    return support.resolve(arguments(**given), SCENARIOS, EXECUTABLES, tmp_path)


def refused(tmp_path: Path, **given: str) -> str:
    with pytest.raises(LaunchArgumentError) as info:
        resolve(tmp_path, **given)
    message = str(info.value)
    assert "\n" not in message                      # one line
    return message


# -- the defaults and good values ------------------------------------------------------------
def test_defaults_fly_the_nominal_step_in_lockstep_without_a_bag(tmp_path):
    config = resolve(tmp_path)
    assert config.scenario == (SCENARIOS / "step_30_nominal.yaml").resolve()
    assert (config.scenario_name, config.run, config.n_runs) == ("step_30_nominal", 0, 5)
    assert (config.mode, config.controller, config.namespace, config.bag) == ("lockstep", "autopilot", "/", None)
    assert config.nodes == ("plant", "mocap", "pilot", "autopilot")
    assert config.summary() == (f"flying step_30_nominal run 0 of 5 (lockstep), controller autopilot, namespace /, "
                                f"no bag, parameters {PARAMS.resolve()}")


@pytest.mark.parametrize("value", ["step_15", "step_15.yaml"])
def test_a_shipped_scenario_by_name(tmp_path, value):
    assert resolve(tmp_path, scenario=value).scenario == (SCENARIOS / "step_15.yaml").resolve()


def test_a_scenario_by_path_relative_to_the_current_directory_or_absolute(tmp_path):
    (tmp_path / "mine").mkdir()
    mine = tmp_path / "mine" / "hover.yaml"
    mine.write_text((SCENARIOS / "step_15.yaml").read_text().replace("name: step_15", "name: my_hover"))
    for value in ("mine/hover.yaml", str(mine)):
        config = resolve(tmp_path, scenario=value)
        assert (config.scenario, config.scenario_name) == (mine.resolve(), "my_hover")


def test_a_file_in_the_current_directory_comes_before_a_shipped_name(tmp_path):
    (tmp_path / "step_15.yaml").write_text((SCENARIOS / "step_45.yaml").read_text())
    assert resolve(tmp_path, scenario="step_15.yaml").scenario_name == "step_45"
    assert resolve(tmp_path, scenario="step_15").scenario_name == "step_15"      # no such file: the shipped one


def test_mode_controller_run_namespace_and_bag(tmp_path):
    config = resolve(tmp_path, mode="realtime", controller="scheduled_pd", run="4", namespace="nimble1", bag="out/b")
    assert (config.mode, config.controller, config.run) == ("realtime", "scheduled_pd", 4)
    assert config.namespace == "/nimble1"
    assert config.bag == tmp_path / "out" / "b"                       # absolute, against the launch's directory
    assert config.nodes == ("plant", "mocap", "pilot", "autopilot", "logger")
    assert "(realtime), controller scheduled_pd, namespace /nimble1, recording to" in config.summary()


def test_any_controller_executable_of_the_package(tmp_path):
    config = support.resolve(arguments(controller="my_mpc"), SCENARIOS, (*EXECUTABLES, "my_mpc"), tmp_path)
    assert config.controller == "my_mpc"


def test_the_mode_is_the_whole_graphs_from_the_params_file_unless_given(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("plant:\n  ros__parameters:\n    mode: realtime\n")
    config = resolve(tmp_path, params_file=str(params), bag="b")
    assert config.mode == "realtime"
    for name in config.nodes:                       # the plant's, for every node: QoS and clock depend on it
        assert support.node_parameters(config, name)[1]["mode"] == "realtime"
    config = resolve(tmp_path, params_file=str(params), mode="lockstep")           # given: it wins, on every node
    assert [support.node_parameters(config, name)[1]["mode"] for name in config.nodes] == ["lockstep"] * 4
    params.write_text("plant:\n  ros__parameters:\n    mode: realtime\n/**/mocap:\n  ros__parameters:\n"
                      "    mode: realtime\n")
    assert resolve(tmp_path, params_file=str(params)).mode == "realtime"           # agreeing sections


# -- every bad value: one line naming the argument, its value and what is wrong -----------------
def test_an_unknown_mode(tmp_path):
    assert refused(tmp_path, mode="fast") == "sil.launch.py: mode:=fast: expected one of lockstep, realtime"
    assert "expected one of" in refused(tmp_path, mode="Realtime")


def test_an_unknown_scenario_name_lists_the_shipped_ones(tmp_path):
    message = refused(tmp_path, scenario="step_31")
    assert message.startswith("sil.launch.py: scenario:=step_31: no shipped scenario of that name and no such file")
    shipped = sorted(p.stem for p in SCENARIOS.glob("*.yaml") if scenario_robot(p) == "nimble")
    assert message.endswith("shipped: " + ", ".join(shipped))
    assert "step_30_nominal" in shipped


def test_a_missing_scenario_path_and_an_empty_one(tmp_path):
    assert refused(tmp_path, scenario="nope/x.yaml") == \
        f"sil.launch.py: scenario:=nope/x.yaml: file not found ({tmp_path / 'nope' / 'x.yaml'})"
    assert "empty" in refused(tmp_path, scenario="")


def test_a_broken_scenario_file_is_the_scenario_arguments_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nduration_s: 1.0\npilot: {segments: [{kind: hold}]}\n")
    message = refused(tmp_path, scenario=str(bad))
    assert message.startswith(f"sil.launch.py: scenario:={bad.resolve()}: {bad.resolve()}")


@pytest.mark.parametrize("value", ["1.5", "-1", "one", "", "0x1", "1e2"])
def test_a_run_that_is_not_a_non_negative_integer(tmp_path, value):
    assert refused(tmp_path, run=value) == \
        f"sil.launch.py: run:={value}: expected the index of a run, a non-negative integer (0, 1, ...)"


def test_a_run_past_the_scenarios_last(tmp_path):
    assert refused(tmp_path, run="5") == "sil.launch.py: run:=5: step_30_nominal has 5 runs (0..4)"


def test_a_controller_that_is_not_an_executable_of_the_package(tmp_path):
    assert refused(tmp_path, controller="pid") == \
        "sil.launch.py: controller:=pid: no executable of that name in flapping_sil; controllers: autopilot, scheduled_pd"


@pytest.mark.parametrize("role", sorted(support.NOT_CONTROLLERS))
def test_another_role_of_the_graph_is_no_controller(tmp_path, role):
    assert f"controller:={role}: is not a controller" in refused(tmp_path, controller=role)


def test_an_invalid_namespace(tmp_path):
    assert refused(tmp_path, namespace="/1robot").startswith("sil.launch.py: namespace:=/1robot: namespace '/1robot' is")


def test_a_bag_folder_that_exists(tmp_path):
    (tmp_path / "old").mkdir()
    assert refused(tmp_path, bag="old") == (f"sil.launch.py: bag:=old: {tmp_path / 'old'} already exists: the logger "
                                            "writes a new bag folder (choose another name or remove it)")


def test_bad_params_files(tmp_path):
    assert refused(tmp_path, params_file="none.yaml") == \
        f"sil.launch.py: params_file:=none.yaml: file not found ({tmp_path / 'none.yaml'})"
    (tmp_path / "broken.yaml").write_text("plant: [1\n")
    assert "params_file:=broken.yaml: malformed YAML at line 2, column 1" in refused(tmp_path, params_file="broken.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    assert "expected a mapping of node names" in refused(tmp_path, params_file="list.yaml")
    (tmp_path / "flat.yaml").write_text("plant:\n  mode: realtime\n")
    assert "section 'plant' has no ros__parameters mapping" in refused(tmp_path, params_file="flat.yaml")
    (tmp_path / "mode.yaml").write_text("plant:\n  ros__parameters:\n    mode: fast\n")
    assert refused(tmp_path, params_file="mode.yaml") == \
        "sil.launch.py: params_file:=mode.yaml: plant: mode: 'fast' is not one of lockstep, realtime"
    assert resolve(tmp_path, params_file="mode.yaml", mode="realtime").mode == "realtime"   # given: the file's is not used
    (tmp_path / "split.yaml").write_text("/**:\n  ros__parameters:\n    mode: lockstep\n"
                                         "plant:\n  ros__parameters:\n    mode: realtime\n")
    assert refused(tmp_path, params_file="split.yaml") == (
        "sil.launch.py: params_file:=split.yaml: sets mode plant realtime, mocap lockstep, pilot lockstep, "
        "autopilot lockstep: the mode is the whole graph's; set it with mode:= instead")
    assert resolve(tmp_path, params_file="split.yaml", mode="realtime").mode == "realtime"


def test_an_empty_params_file_is_no_parameters(tmp_path):
    (tmp_path / "empty.yaml").write_text("")
    assert resolve(tmp_path, params_file="empty.yaml").params == {}


# -- what each node gets -----------------------------------------------------------------------
def test_node_parameters_in_the_root_namespace(tmp_path):
    config = resolve(tmp_path, mode="realtime")
    scenario = str(SCENARIOS.resolve() / "step_30_nominal.yaml")
    for name in ("plant", "mocap", "pilot", "autopilot"):
        assert support.node_parameters(config, name) == [str(PARAMS.resolve()),
                                                         {"scenario": scenario, "run": 0, "mode": "realtime"}]
    assert support.remappings(config.namespace) == []


def test_with_a_bag_every_node_waits_for_the_logger_and_the_logger_gets_the_bag(tmp_path):
    config = resolve(tmp_path, bag="b")
    for name in ("plant", "mocap", "pilot", "autopilot"):
        assert support.node_parameters(config, name)[1]["wait_for_nodes"] == ["logger"]
    logger = support.node_parameters(config, "logger")[1]
    assert logger["bag"] == str(tmp_path / "b") and "wait_for_nodes" not in logger


def test_a_namespaced_graph_keeps_the_params_files_plain_sections_and_its_own_clock(tmp_path):
    config = resolve(tmp_path, namespace="/nimble1")
    _, shipped = support.load_params_file(str(config.params_file), tmp_path)
    # sil_params.yaml's sections are /**/<node>: rcl applies them in any namespace itself
    plant = {**support.params_for(shipped, "plant", "/nimble1"), **support.node_parameters(config, "plant")[1]}
    autopilot = support.params_for(shipped, "autopilot", "/nimble1")
    assert plant["watchdog_timeout_s"] == 2.0 and plant["mode"] == "lockstep"
    assert autopilot["pd.kp"] == 0.511 and autopilot["pd.kd"] == 0.0654
    assert support.node_parameters(config, "pilot")[1] == {"scenario": str(config.scenario), "run": 0, "mode": "lockstep"}
    assert support.remappings("/nimble1") == [("/clock", "/nimble1/clock")]


@pytest.mark.parametrize("key, node, namespace, applies", [
    ("plant", "plant", "/", True), ("/plant", "plant", "/", True), ("plant", "plant", "/nimble1", False),
    ("/nimble1/plant", "plant", "/nimble1", True), ("/nimble2/plant", "plant", "/nimble1", False),
    ("/**", "plant", "/", True), ("/**", "plant", "/lab/nimble1", True),
    ("/**/plant", "plant", "/", True), ("/**/plant", "plant", "/lab/nimble1", True), ("/**/plant", "mocap", "/", False),
    ("/*/plant", "plant", "/nimble1", True), ("/*/plant", "plant", "/", False), ("/*/plant", "plant", "/lab/n1", False),
    ("/nimble1/*", "pilot", "/nimble1", True), ("/nimble1/**", "pilot", "/nimble1", True),
])
def test_which_params_file_sections_apply_to_a_node(key, node, namespace, applies):
    assert support.section_applies(key, node, namespace) is applies


def test_sections_apply_in_file_order_nested_names_dotted():
    params = {"/**": {"ros__parameters": {"run": 1, "pd": {"kd": 0.1}}},
              "autopilot": {"ros__parameters": {"pd": {"kd": 0.2, "kp": 0.5}}},
              "/**/autopilot": {"ros__parameters": {"pd": {"kp": 0.6}}}}
    assert support.params_for(params, "autopilot", "/") == {"run": 1, "pd.kd": 0.2, "pd.kp": 0.6}
    # in a namespace rcl drops the plain section; the launch hands it over (after the file: it wins)
    assert support.params_for(params, "autopilot", "/n1") == {"run": 1, "pd.kd": 0.2, "pd.kp": 0.5}
    assert support.params_file_overrides(params, "autopilot", "/n1") == {"pd.kd": 0.2, "pd.kp": 0.5}
    assert support.params_file_overrides(params, "autopilot", "/") == {}
    assert support.params_for(params, "pilot", "/n1") == {"run": 1, "pd.kd": 0.1}


def test_section_matching_agrees_with_rcl(tmp_path):
    """The same keys, read by rclpy from a real --params-file in several namespaces."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.node import Node

    keys = ["plant", "/plant", "/**", "/**/plant", "/*/plant", "/nimble1/plant", "/nimble1/*", "/lab/*/plant",
            "mocap", "/**/mocap"]
    (tmp_path / "p.yaml").write_text("".join(f"{key}:\n  ros__parameters:\n    from_{i}: {i}\n"
                                             for i, key in enumerate(keys)))
    for namespace in ("/", "/nimble1", "/lab/nimble1"):
        context = rclpy.Context()
        rclpy.init(context=context, args=["--ros-args", "--params-file", str(tmp_path / "p.yaml"),
                                          "-r", f"__ns:={namespace}"])
        try:
            node = Node("plant", context=context, automatically_declare_parameters_from_overrides=True)
            got = {name for name in node.get_parameters_by_prefix("") if name.startswith("from_")}
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        want = {f"from_{i}" for i, key in enumerate(keys) if support.section_applies(key, "plant", namespace)}
        assert got == want, namespace


# -- the launch's other decisions ------------------------------------------------------------
def test_package_executables(tmp_path):
    for name, mode in (("autopilot", 0o755), ("my_mpc", 0o755), ("notes.txt", 0o644)):
        (tmp_path / name).write_text("#!/bin/sh\n")
        os.chmod(tmp_path / name, mode)
    (tmp_path / "folder").mkdir()
    assert support.package_executables(tmp_path) == ["autopilot", "my_mpc"]
    assert support.package_executables(tmp_path / "missing") == []


def test_unknown_argument_names_are_reported():
    assert support.unknown_arguments(["scenaro:=step_15", "run:=1", "launch-prefix:=gdb", "plain"]) == ["scenaro"]
    assert support.unknown_arguments([f"{name}:=x" for name in support.ARGUMENTS]) == []


@pytest.mark.parametrize("code, shutting_down, reason", [
    (0, False, None), (None, False, None), (3, True, None), (-2, True, None),
    (3, False, "plant exited with code 3: stopping the graph"),
    (-9, False, "plant was killed by signal 9: stopping the graph"),
])
def test_which_exits_fail_the_launch(code, shutting_down, reason):
    assert support.exit_failure("plant", code, shutting_down) == reason


def test_the_launch_file_uses_only_what_launch_support_has():
    """sil.launch.py cannot be imported here (no `launch` in CI): check its syntax and the names it takes from us."""
    tree = ast.parse((ROOT / "launch" / "sil.launch.py").read_text())
    used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name) and n.value.id == "support"}
    assert used and all(hasattr(support, name) for name in used), sorted(used)
    assert {"resolve", "node_parameters", "exit_failure", "ARGUMENTS"} <= used


# -- multi_robot.launch.py ---------------------------------------------------------------
def test_multi_robot_launch_takes_shipped_scenarios_by_name_per_robot(tmp_path):
    robots = support.resolve_robots("nimble1,nimble2=step_45@1", "hover_hold", "0", SCENARIOS, tmp_path)
    assert [(r.namespace, r.scenario.name, r.run) for r in robots] == [
        ("/nimble1", "hover_hold.yaml", 0), ("/nimble2", "step_45.yaml", 1)]
    assert all(r.scenario.is_absolute() for r in robots)


@pytest.mark.parametrize("robots, scenario, run, argument, words", [
    ("nimble1", "step_31", "0", "scenario", "shipped:"),
    ("nimble1,nimble2=nope", "step_15", "0", "scenario", "no shipped scenario"),
    ("nimble1,nimble1", "step_15", "0", "robots", "twice"),
    ("", "step_15", "0", "robots", "no robot"),
    ("nimble1", "step_15", "x", "run", "non-negative integer"),
    ("nimble1@99", "step_15", "0", "run", "runs"),
])
def test_multi_robot_launch_refuses_bad_arguments_in_one_line(tmp_path, robots, scenario, run, argument, words):
    with pytest.raises(LaunchArgumentError) as info:
        support.resolve_robots(robots, scenario, run, SCENARIOS, tmp_path)
    message = str(info.value)
    assert "\n" not in message and argument in message and words in message, message
