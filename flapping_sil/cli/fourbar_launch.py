"""``ros2 launch flapping_sil fourbar.launch.py``: the four-bar graph's launch arguments,
checked before a node starts (as cli/launch_support.py does for sil.launch.py), and its nodes.
Plain Python, no launch import, so the checks are tested without ros2 launch."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping

from flapping_sil.cli.graph import FOURBAR_RECORDED, NamespaceError, normalise_namespace
from flapping_sil.cli.launch_support import LaunchArgumentError, check_bag, resolve_scenario

LAUNCH_FILE = "fourbar.launch.py"
ARGUMENTS = ("scenario", "controller", "namespace", "bag")
#: Executables of the package that are no four-bar controller.
NOT_FOURBAR_CONTROLLERS = frozenset({"plant", "mocap", "pilot", "autopilot", "scheduled_pd", "logger", "replay",
                                     "clock", "flapping-sil", "fourbar_plant"})


@dataclasses.dataclass(frozen=True)
class FourBarLaunch:
    scenario: Path
    scenario_name: str
    wingbeats: int
    controller: str
    namespace: str
    bag: Path | None

    def summary(self) -> str:
        recording = f"recording to {self.bag}" if self.bag else "no bag"
        return (f"flying {self.scenario_name} ({self.wingbeats} wingbeats), controller {self.controller}, "
                f"namespace {self.namespace}, {recording}")

    def nodes(self) -> list[tuple[str, str, dict[str, Any]]]:
        """(executable, node name, parameters) of every node, the plant first."""
        waits = {"wait_for_nodes": ["logger"]} if self.bag else {}
        nodes = [("fourbar_plant", "plant", {"scenario": str(self.scenario), **waits}),
                 (self.controller, "controller", {"scenario": str(self.scenario)})]
        if self.bag:
            nodes.append(("logger", "logger", {"bag": str(self.bag), "topics": list(FOURBAR_RECORDED)}))
        return nodes


def check_controller(value: str, executables: Iterable[str]) -> str:
    available = set(executables)
    controllers = sorted(available - NOT_FOURBAR_CONTROLLERS)
    if value not in available or value in NOT_FOURBAR_CONTROLLERS:
        raise LaunchArgumentError("controller", value, "not a four-bar controller of flapping_sil; controllers: "
                                                       f"{', '.join(controllers) or 'none found'}", LAUNCH_FILE)
    return value


def resolve(arguments: Mapping[str, str], scenarios_dir: Path, executables: Iterable[str], cwd: Path) -> FourBarLaunch:
    """Check every argument of :data:`ARGUMENTS`; the first bad one raises LaunchArgumentError."""
    from flapping_sil.config import ConfigError
    from flapping_sil.engine.fourbar_scenario import ROBOT, load_fourbar_run

    try:
        namespace = normalise_namespace(arguments["namespace"])
    except NamespaceError as exc:
        raise LaunchArgumentError("namespace", arguments["namespace"], str(exc), LAUNCH_FILE) from None
    controller = check_controller(arguments["controller"], executables)
    try:
        bag = check_bag(arguments["bag"], cwd)
    except LaunchArgumentError as exc:
        raise LaunchArgumentError("bag", arguments["bag"], str(exc).split(": ", 2)[-1], LAUNCH_FILE) from None
    scenario = resolve_scenario(arguments["scenario"], scenarios_dir, cwd, ROBOT, LAUNCH_FILE)
    try:
        run = load_fourbar_run(scenario)
    except (ConfigError, FileNotFoundError) as exc:
        raise LaunchArgumentError("scenario", str(scenario), str(exc), LAUNCH_FILE) from None
    return FourBarLaunch(scenario, run.name, run.wingbeats, controller, namespace, bag)
