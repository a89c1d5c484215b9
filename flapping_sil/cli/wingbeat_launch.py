"""``ros2 launch flapping_sil wingbeat.launch.py``: the graph of a wingbeat-resolved robot
(the four-bar robot, the RoboBee) — its launch arguments, checked before a node starts (as
cli/launch_support.py does for sil.launch.py), and its nodes. Plain Python, no launch
import, so the checks are tested without ros2 launch."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping

from flapping_sil.cli.graph import WINGBEAT_RECORDED, NamespaceError, normalise_namespace
from flapping_sil.cli.launch_support import LaunchArgumentError, check_bag, resolve_scenario, shipped_scenarios

LAUNCH_FILE = "wingbeat.launch.py"
ARGUMENTS = ("scenario", "controller", "namespace", "bag")
#: Executables of the package that are no wingbeat controller.
NOT_WINGBEAT_CONTROLLERS = frozenset({"plant", "mocap", "pilot", "autopilot", "scheduled_pd", "logger", "replay",
                                      "clock", "flapping-sil", "wingbeat_plant", "wingbeat_pilot", "wingbeat_mocap"})


@dataclasses.dataclass(frozen=True)
class WingbeatLaunch:
    scenario: Path
    scenario_name: str
    robot: str
    wingbeats: int
    controller: str
    namespace: str
    bag: Path | None

    def summary(self) -> str:
        recording = f"recording to {self.bag}" if self.bag else "no bag"
        return (f"flying {self.scenario_name} ({self.robot}, {self.wingbeats} wingbeats), controller "
                f"{self.controller}, namespace {self.namespace}, {recording}")

    def nodes(self) -> list[tuple[str, str, dict[str, Any]]]:
        """(executable, node name, parameters) of every node, the plant first."""
        waits = {"wait_for_nodes": ["logger"]} if self.bag else {}
        nodes = [("wingbeat_plant", "plant", {"scenario": str(self.scenario), **waits}),
                 ("wingbeat_mocap", "mocap", {"scenario": str(self.scenario), **waits}),
                 ("wingbeat_pilot", "pilot", {"scenario": str(self.scenario)}),
                 (self.controller, "controller", {"scenario": str(self.scenario)})]
        if self.bag:
            nodes.append(("logger", "logger", {"bag": str(self.bag), "topics": list(WINGBEAT_RECORDED)}))
        return nodes


def check_controller(value: str, executables: Iterable[str]) -> str:
    available = set(executables)
    controllers = sorted(available - NOT_WINGBEAT_CONTROLLERS)
    if value not in available or value in NOT_WINGBEAT_CONTROLLERS:
        raise LaunchArgumentError("controller", value, "not a wingbeat controller of flapping_sil; controllers: "
                                                       f"{', '.join(controllers) or 'none found'}", LAUNCH_FILE)
    return value


def shipped(scenarios_dir: Path) -> list[str]:
    """Every wingbeat robot's shipped scenarios."""
    from flapping_sil.engine.wingbeat_run import ROBOTS

    return sorted(name for robot in ROBOTS for name in shipped_scenarios(scenarios_dir, robot))


def resolve(arguments: Mapping[str, str], scenarios_dir: Path, executables: Iterable[str], cwd: Path) -> WingbeatLaunch:
    """Check every argument of :data:`ARGUMENTS`; the first bad one raises LaunchArgumentError."""
    from flapping_sil.config import ConfigError
    from flapping_sil.engine.wingbeat_run import ROBOTS, load_wingbeat_run

    try:
        namespace = normalise_namespace(arguments["namespace"])
    except NamespaceError as exc:
        raise LaunchArgumentError("namespace", arguments["namespace"], str(exc), LAUNCH_FILE) from None
    controller = check_controller(arguments["controller"], executables)
    try:
        bag = check_bag(arguments["bag"], cwd)
    except LaunchArgumentError as exc:
        raise LaunchArgumentError("bag", arguments["bag"], str(exc).split(": ", 2)[-1], LAUNCH_FILE) from None
    value = arguments["scenario"]
    scenario = None
    for robot in ROBOTS:                       # a shipped name of any wingbeat robot, or a path
        try:
            scenario = resolve_scenario(value, scenarios_dir, cwd, robot, LAUNCH_FILE)
            break
        except LaunchArgumentError as exc:
            error = exc
    if scenario is None:
        if "/" in value or not value.strip():
            raise error
        raise LaunchArgumentError("scenario", value, "no shipped scenario of that name and no such file; shipped: "
                                                     + ", ".join(shipped(scenarios_dir)), LAUNCH_FILE)
    try:
        run = load_wingbeat_run(scenario)
    except (ConfigError, FileNotFoundError) as exc:
        raise LaunchArgumentError("scenario", str(scenario), str(exc), LAUNCH_FILE) from None
    return WingbeatLaunch(scenario, run.name, run.robot, run.wingbeats, controller, namespace, bag)
