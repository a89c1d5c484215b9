"""The one clock of a multi-robot simulation, and the node list run and the launch file build (no ROS)."""

from __future__ import annotations

import ast
import random
from pathlib import Path

import pytest

from flapping_sil.cli.simulation import (ExitWatch, Robot, RobotSpecError, parse_robot, parse_robots,
                                         simulation_nodes, with_params)
from flapping_sil.engine.sim_clock import ClockArbiter, may_step, tick_ns

ROOT = Path(__file__).resolve().parents[1]
DT = 1 / 512


def test_the_clock_is_the_least_time_over_the_robots_still_flying():
    clock = ClockArbiter(["/a", "/b"])
    end_a, end_b = tick_ns(3, DT), tick_ns(5, DT)
    assert clock.report("/a", tick_ns(0, DT), end_a, 0.0) is None        # /b has not reported yet
    assert clock.missing == ["/b"] and clock.holding() == ["/b"]
    assert clock.report("/b", tick_ns(0, DT), end_b, 0.0) == 0           # both at tick 0: the clock runs
    assert clock.report("/a", tick_ns(1, DT), end_a, 0.1) is None        # /b still at 0
    assert clock.holding() == ["/b"]
    assert clock.report("/a", tick_ns(1, DT), end_a, 0.2) is None        # a duplicate changes nothing
    assert clock.report("/b", tick_ns(1, DT), end_b, 0.3) == tick_ns(1, DT)
    assert clock.holding() == ["/a", "/b"]
    for k in (2, 3):                                                     # /a flies to its end (tick 3)
        clock.report("/a", tick_ns(k, DT), end_a, 0.4)
    assert clock.holding() == ["/b"] and not clock.done
    # /a is done: the clock follows /b alone, past /a's end
    assert [clock.report("/b", tick_ns(k, DT), end_b, 0.5) for k in (2, 3, 4)] == [tick_ns(k, DT) for k in (2, 3, 4)]
    assert clock.report("/b", end_b, end_b, 0.6) is None and clock.done and clock.holding() == []
    assert clock.silent_for("/a", 1.0) == pytest.approx(0.6)


def test_robots_at_other_rates_share_the_clock_in_nanoseconds():
    clock = ClockArbiter(["/fast", "/slow"])
    clock.report("/fast", 0, tick_ns(1000, 1 / 1000), 0.0)
    clock.report("/slow", 0, tick_ns(500, 1 / 500), 0.0)
    clock.report("/fast", tick_ns(1, 1 / 1000), tick_ns(1000, 1 / 1000), 0.0)
    assert clock.report("/slow", tick_ns(1, 1 / 500), tick_ns(500, 1 / 500), 0.0) == 1_000_000
    assert not may_step(1, 1 / 500, 1_000_000) and may_step(1, 1 / 1000, 1_000_000)


def test_a_robot_list_is_checked():
    with pytest.raises(ValueError, match="at least one robot"):
        ClockArbiter([])
    with pytest.raises(ValueError, match="/a is listed twice"):
        ClockArbiter(["/a", "/b", "/a"])
    with pytest.raises(KeyError):
        ClockArbiter(["/a"]).report("/b", 0, 1, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_no_robot_runs_more_than_one_tick_ahead_and_none_deadlocks(seed):
    """Robots of different flight lengths, stepped in a random order by the rule the plants
    follow (step past tick k once the clock has reached t_k): at every moment each robot is
    at most one tick ahead of the clock, the clock never goes back, and all finish."""
    rng = random.Random(seed)
    ends = {"/a": 40, "/b": 25, "/c": 33}
    clock = ClockArbiter(list(ends))
    k = dict.fromkeys(ends, 0)
    now = 0.0
    published = -1
    for robot in ends:
        value = clock.report(robot, tick_ns(0, DT), tick_ns(ends[robot], DT), now)
        published = value if value is not None else published
    while not clock.done:
        ready = [r for r in ends if k[r] < ends[r] and may_step(k[r], DT, published)]
        assert ready, "deadlock: nobody may step"
        robot = rng.choice(ready)
        k[robot] += 1
        now += 1.0
        value = clock.report(robot, tick_ns(k[robot], DT), tick_ns(ends[robot], DT), now)
        if value is not None:
            assert value > published
            published = value
        for r in ends:
            if k[r] < ends[r]:
                assert tick_ns(k[r], DT) <= published + tick_ns(1, DT) + 1, (r, k, published)
    assert k == ends


def test_robot_specs_name_a_namespace_a_scenario_and_a_run():
    default = Path("A.yaml")
    assert parse_robot("nimble1", default, 2) == Robot("/nimble1", default, 2)
    assert parse_robot("/lab/nimble2=B.yaml@3", default) == Robot("/lab/nimble2", Path("B.yaml"), 3)
    assert parse_robot("n3=dir@home/C.yaml", default) == Robot("/n3", Path("dir@home/C.yaml"), 0)
    assert parse_robot("n4@1", default) == Robot("/n4", default, 1)
    for bad, why in (("/", "namespace of its own"), ("1robot", "not valid"), ("n=", "no scenario file"),
                     ("a b", "not valid")):
        with pytest.raises(RobotSpecError, match=why):
            parse_robot(bad, default)
    with pytest.raises(RobotSpecError, match="listed twice"):
        parse_robots(["nimble1", "/nimble1=B.yaml"], default)
    with pytest.raises(RobotSpecError, match="no robot"):
        parse_robots([], default)


def test_a_simulation_is_a_clock_one_logger_and_a_graph_per_robot():
    robots = [Robot("/nimble1", Path("A.yaml"), 0), Robot("/nimble2", Path("B.yaml"), 1)]
    nodes = simulation_nodes(robots, bag=Path("out/bag"))
    assert [n.label for n in nodes] == ["clock", "logger", "nimble1/plant", "nimble1/mocap", "nimble1/pilot",
                                        "nimble1/autopilot", "nimble2/plant", "nimble2/mocap", "nimble2/pilot",
                                        "nimble2/autopilot"]
    clock, logger, plant = nodes[0], nodes[1], nodes[6]
    assert clock.ros_args() == ["-p", "robots:=[/nimble1,/nimble2]", "-p", "wait_for_nodes:=[/logger]"]
    assert dict(logger.parameters)["namespaces"] == ["/nimble1", "/nimble2"] and not logger.ends_itself
    assert "scenario" not in dict(logger.parameters)           # the flights may differ in length
    args = plant.ros_args()
    assert args[:2] == ["-r", "__ns:=/nimble2"]
    assert not any("clock" in a for a in args)                 # the global /clock, not remapped
    assert {"arbitrated:=true", "run:=1", "wait_for_nodes:=[/logger]",
            f"scenario:={Path('B.yaml').resolve()}"} <= set(args)
    assert [n.role for n in nodes].count("plant") == 2
    # without a bag nothing waits for a logger
    assert not any("wait_for_nodes" in a for n in simulation_nodes(robots) for a in n.ros_args())
    # a swapped controller is every robot's
    assert {n.module for n in simulation_nodes(robots, controller="my.ctrl") if n.name == "autopilot"} == {"my.ctrl"}


def test_params_go_to_every_robots_node_or_to_one():
    robots = [Robot("/nimble1", Path("A.yaml")), Robot("/nimble2", Path("A.yaml"))]
    nodes = with_params(simulation_nodes(robots), {"plant": ["watchdog_timeout_s:=1.0"],
                                                  "nimble2/plant": ["startup_timeout_s:=5.0"],
                                                  "clock": ["watchdog_timeout_s:=9.0"]})
    extra = {n.label: n.extra for n in nodes}
    assert extra["nimble1/plant"] == ("watchdog_timeout_s:=1.0",)
    assert extra["nimble2/plant"] == ("watchdog_timeout_s:=1.0", "startup_timeout_s:=5.0")
    assert extra["clock"] == ("watchdog_timeout_s:=9.0",) and extra["nimble1/mocap"] == ()
    assert nodes[1].ros_args()[-2:] == ["-p", "watchdog_timeout_s:=1.0"]     # after the simulation's own
    with pytest.raises(RobotSpecError, match="nimble3/plant"):
        with_params(simulation_nodes(robots), {"nimble3/plant": ["x:=1"]})


def test_the_launch_files_stop_rule_is_runs():
    watch = ExitWatch(simulation_nodes([Robot("/a", Path("A.yaml")), Robot("/b", Path("A.yaml"))], bag=Path("b")))
    ends = ["clock", "a/plant", "a/mocap", "a/pilot", "a/autopilot", "b/plant", "b/mocap", "b/pilot"]
    assert all(watch.exited(label, 0) is None for label in ends)
    assert watch.exited("b/autopilot", 0) == "every robot's flight is done"     # then the logger is stopped
    failing = ExitWatch(simulation_nodes([Robot("/a", Path("A.yaml"))]))
    assert failing.exited("a/plant", 3) == "a/plant exited with 3: stopping the simulation"


def test_the_launch_fails_on_a_failed_node_and_ignores_exits_during_a_shutdown():
    """Regression (ros2cli check): a SIGKILLed autopilot stopped the simulation but the launch
    exited 0, because ros2 launch returns 0 after a requested Shutdown: a failure is raised."""
    nodes = simulation_nodes([Robot("/a", Path("A.yaml")), Robot("/b", Path("A.yaml"))])
    watch = ExitWatch(nodes)
    assert watch.launch_decision("b/autopilot", -9, shutting_down=False) == (
        "fail", "b/autopilot exited with -9: stopping the simulation")
    done = ExitWatch(nodes)
    labels = [n.label for n in nodes if n.ends_itself]
    assert all(done.launch_decision(label, 0, False) is None for label in labels[:-1])
    assert done.launch_decision(labels[-1], 0, False) == ("stop", "every robot's flight is done")
    ctrl_c = ExitWatch(nodes)           # Ctrl-C: every node stops, cleanly or not; nothing more to decide
    assert all(ctrl_c.launch_decision(label, code, True) is None for label in labels for code in (0, -2))


def test_the_multi_robot_launch_file_builds_on_the_plain_functions():
    """launch is not installed here: the file must at least compile and take its node list
    from cli.simulation (what the tests above check) rather than a copy of its own."""
    path = ROOT / "launch" / "multi_robot.launch.py"
    tree = ast.parse(path.read_text(), str(path))
    def imported(module: str) -> set[str]:
        return {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.module == module for alias in node.names}

    assert {"simulation_nodes", "ExitWatch"} <= imported("flapping_sil.cli.simulation")
    # the robots through launch_support.resolve_robots (parse_robots, scenario names, checks)
    assert {"resolve_robots", "GraphFailure"} <= imported("flapping_sil.cli.launch_support")
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
