"""What ``sil.launch.py`` checks and resolves before it starts a node (plain Python, no ``launch``).

Every node of the graph loads the same scenario run and parameters file, so a bad argument
would make each of them fail with the same message; the launch file checks its arguments
here first and stops with one line instead. Also here: which parameters each node gets
(a namespaced graph keeps the params file's plain ``plant:`` sections, see
:func:`params_file_overrides`) and which node exits end the launch with an error.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from flapping_sil.cli.graph import NamespaceError, normalise_namespace
from flapping_sil.topics import MODES  # the graph's modes, set on every node

#: The launch file's arguments, in the order ``--show-args`` lists them.
ARGUMENTS = ("scenario", "run", "mode", "controller", "namespace", "bag", "params_file")
#: The graph's other roles: executables of the package that are no controller.
NOT_CONTROLLERS = frozenset({"plant", "mocap", "pilot", "logger", "replay", "flapping-sil", "clock",
                             "wingbeat_plant", "wingbeat_mocap", "wingbeat_pilot",
                             "wingbeat_controller"})
#: The nodes of a graph, the plant first (the run is the plant's); the controller runs as "autopilot".
GRAPH_NODES = ("plant", "mocap", "pilot", "autopilot")

_SCENARIO_SUFFIXES = (".yaml", ".yml")


class GraphFailure(RuntimeError):
    """A node of the graph failed; raised inside the launch, it makes ``ros2 launch`` exit 1."""


class LaunchArgumentError(ValueError):
    """A launch argument the graph cannot run with; the message is the one line to print."""

    def __init__(self, argument: str, value: str, problem: str, launch_file: str = "sil.launch.py") -> None:
        super().__init__(f"{launch_file}: {argument}:={value}: {problem}")


@dataclasses.dataclass(frozen=True)
class GraphConfig:
    """The checked arguments of one launch."""

    scenario: Path            # absolute path of the scenario YAML
    scenario_name: str
    run: int
    n_runs: int
    mode: str                 # lockstep or realtime, the whole graph's: mode:=, else the params file's
    controller: str
    namespace: str            # normalised: "/" or "/nimble1"
    bag: Path | None          # absolute, not existing yet; None: no logger
    params_file: Path         # absolute
    params: dict[str, Any]    # the params file, parsed

    def summary(self) -> str:
        recording = f"recording to {self.bag}" if self.bag else "no bag"
        return (f"flying {self.scenario_name} run {self.run} of {self.n_runs} ({self.mode}), controller "
                f"{self.controller}, namespace {self.namespace}, {recording}, parameters {self.params_file}")

    @property
    def nodes(self) -> tuple[str, ...]:
        return graph_nodes(recording=self.bag is not None)


def graph_nodes(recording: bool) -> tuple[str, ...]:
    """Names of the graph's nodes, the plant first; recording, the logger last."""
    return GRAPH_NODES + (("logger",) if recording else ())


def package_executables(directory: Path) -> list[str]:
    """The executables in ``directory`` (the package's lib/flapping_sil/, where ros2 run looks)."""
    if not directory.is_dir():
        return []
    return sorted(p.name for p in directory.iterdir() if p.is_file() and os.access(p, os.X_OK))


def shipped_scenarios(scenarios_dir: Path, robot: str = "nimble") -> list[str]:
    """Names of ``robot``'s scenarios in ``scenarios_dir`` (file names without .yaml), sorted."""
    if not scenarios_dir.is_dir():
        return []
    from flapping_sil.config import ConfigError
    from flapping_sil.engine.wingbeat_run import scenario_robot

    def robot_of(path: Path) -> str | None:
        try:
            return scenario_robot(path)
        except ConfigError:
            return None                      # a broken file is nobody's

    return sorted(p.stem for p in scenarios_dir.iterdir()
                  if p.suffix in _SCENARIO_SUFFIXES and p.is_file() and robot_of(p) == robot)


def resolve_scenario(value: str, scenarios_dir: Path, cwd: Path, robot: str = "nimble",
                     launch_file: str = "sil.launch.py") -> Path:
    """``scenario:=``: a shipped scenario's name (``step_30_nominal``, ``.yaml`` optional) or
    a path to a YAML file (absolute or relative to ``cwd``); a file of that name in ``cwd``
    comes first. Returns an absolute path. Errors list ``robot``'s shipped scenarios."""
    def error(problem: str) -> LaunchArgumentError:
        return LaunchArgumentError("scenario", value, problem, launch_file)

    if not value.strip():
        raise error("empty: give a shipped scenario's name or a path to a YAML file")
    path = Path(value).expanduser()
    path = path if path.is_absolute() else cwd / path
    if path.is_file():
        return path.resolve()
    shipped = shipped_scenarios(scenarios_dir, robot)
    name = value[:-len(Path(value).suffix)] if Path(value).suffix in _SCENARIO_SUFFIXES else value
    if "/" not in value and name in shipped:
        return next(scenarios_dir / f"{name}{s}" for s in _SCENARIO_SUFFIXES
                    if (scenarios_dir / f"{name}{s}").is_file()).resolve()
    if "/" in value:
        raise error(f"file not found ({path})")
    listing = ", ".join(shipped) if shipped else f"none found in {scenarios_dir}"
    raise error(f"no shipped scenario of that name and no such file; shipped: {listing}")


def parse_run(value: str) -> int:
    """``run:=``: a non-negative integer (its upper bound is the scenario's number of runs)."""
    if not re.fullmatch(r"\s*\+?\d+\s*", value):
        raise LaunchArgumentError("run", value, "expected the index of a run, a non-negative integer (0, 1, ...)")
    return int(value)


def check_mode(value: str) -> str | None:
    """``mode:=``: lockstep or realtime; empty means the params file's, else lockstep (None)."""
    if not value:
        return None
    if value not in MODES:
        raise LaunchArgumentError("mode", value, f"expected one of {', '.join(MODES)}")
    return value


def check_controller(value: str, executables: Iterable[str]) -> str:
    """``controller:=``: an executable of the package that is not one of the graph's other roles."""
    available = set(executables)
    controllers = sorted(available - NOT_CONTROLLERS)
    if value in NOT_CONTROLLERS:
        raise LaunchArgumentError("controller", value, f"is not a controller but another part of the graph; "
                                                       f"controllers: {', '.join(controllers)}")
    if value not in available:
        raise LaunchArgumentError("controller", value, f"no executable of that name in flapping_sil; "
                                                       f"controllers: {', '.join(controllers) or 'none found'}")
    return value


def check_bag(value: str, cwd: Path) -> Path | None:
    """``bag:=``: empty for no logger, else a folder that does not exist yet (absolute)."""
    if not value:
        return None
    path = Path(value).expanduser()
    path = (path if path.is_absolute() else cwd / path).resolve()
    if path.exists():
        raise LaunchArgumentError("bag", value, f"{path} already exists: the logger writes a new bag folder "
                                                "(choose another name or remove it)")
    return path


def load_params_file(value: str, cwd: Path) -> tuple[Path, dict[str, Any]]:
    """``params_file:=``: a ROS 2 parameters YAML (``node: {ros__parameters: {...}}``), parsed."""
    path = Path(value).expanduser()
    path = (path if path.is_absolute() else cwd / path).resolve()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LaunchArgumentError("params_file", value, f"file not found ({path})") from None
    except OSError as exc:
        raise LaunchArgumentError("params_file", value, f"cannot be read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise LaunchArgumentError("params_file", value, f"malformed YAML{where}: "
                                                        f"{getattr(exc, 'problem', None) or exc}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise LaunchArgumentError("params_file", value, "expected a mapping of node names to {ros__parameters: ...}")
    for key, section in data.items():
        if not (isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict)):
            raise LaunchArgumentError("params_file", value, f"section {key!r} has no ros__parameters mapping "
                                                            "(expected node: {ros__parameters: {name: value}})")
    return path, data


def _tokens_match(pattern: list[str], name: list[str]) -> bool:
    """rcl's node-name wildcards, token by token: ``*`` one token, ``**`` any number of them."""
    if not pattern:
        return not name
    if pattern[0] == "**":
        return any(_tokens_match(pattern[1:], name[i:]) for i in range(len(name) + 1))
    return bool(name) and pattern[0] in ("*", name[0]) and _tokens_match(pattern[1:], name[1:])


def section_applies(key: str, node: str, namespace: str) -> bool:
    """Whether the params file section ``key`` applies to ``node`` in ``namespace`` as rcl reads it
    (``/ns/node``, ``/**``, ``/**/node``, ``/*/node``; a key without a leading slash is ``/key``)."""
    full = f"{namespace.rstrip('/')}/{node}"
    return _tokens_match([t for t in str(key).split("/") if t], [t for t in full.split("/") if t])


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameter mappings as the dotted names ROS gives them (pd: {kd: ..} -> pd.kd)."""
    flat: dict[str, Any] = {}
    for name, value in values.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{name}."))
        else:
            flat[f"{prefix}{name}"] = value
    return flat


def params_file_overrides(params: Mapping[str, Any], node: str, namespace: str) -> dict[str, Any]:
    """Parameters of the file's sections written for a graph in the root namespace
    (``plant:``, no leading slash) that rcl would not apply to ``node`` in ``namespace``:
    rcl reads ``plant:`` as ``/plant``, so moved to /nimble1 the node would silently lose
    them. The launch hands them to the node itself; empty in the root namespace."""
    if normalise_namespace(namespace) == "/":
        return {}
    values: dict[str, Any] = {}
    for key, section in params.items():
        if not str(key).startswith("/") and section_applies(key, node, "/") \
                and not section_applies(key, node, namespace):
            values.update(_flatten(section["ros__parameters"]))
    return values


def params_for(params: Mapping[str, Any], node: str, namespace: str) -> dict[str, Any]:
    """What the params file gives ``node`` in ``namespace``: every section that applies, in
    file order (later ones win, as in rcl), then the root-namespace sections it would lose."""
    values: dict[str, Any] = {}
    for key, section in params.items():
        if section_applies(key, node, namespace):
            values.update(_flatten(section["ros__parameters"]))
    values.update(params_file_overrides(params, node, namespace))
    return values


def graph_mode_in(params: Mapping[str, Any], nodes: Iterable[str], namespace: str, value: str) -> str | None:
    """The mode the params file gives the graph's nodes (None: it sets none). The mode is
    the whole graph's (the nodes' QoS and clock depend on it), so sections that give
    different nodes different modes are an error, as is a mode that is none of MODES."""
    modes = {node: params_for(params, node, namespace).get("mode") for node in nodes}
    given = {node: m for node, m in modes.items() if m is not None}
    for node, m in given.items():
        if m not in MODES:
            raise LaunchArgumentError("params_file", value, f"{node}: mode: {m!r} is not one of {', '.join(MODES)}")
    if len(set(given.values())) > 1:
        listing = ", ".join(f"{node} {m}" for node, m in given.items())
        raise LaunchArgumentError("params_file", value, f"sets mode {listing}: the mode is the whole graph's; "
                                                        "set it with mode:= instead")
    return next(iter(given.values()), None)


def check_flight(scenario: Path, run: int) -> tuple[str, int]:
    """Load the scenario as every node will (declare_flight); its name and number of runs.
    A bad file is the scenario argument's error, a run past the last one the run's."""
    from flapping_sil.config import ConfigError
    from flapping_sil.engine.scenario import build_runs, load_scenario

    try:
        loaded = load_scenario(scenario)
        runs = build_runs(loaded)
        loaded.settings()
    except ConfigError as exc:
        raise LaunchArgumentError("scenario", str(scenario), str(exc)) from None
    except FileNotFoundError as exc:                       # config_dir() not found, with where it looked
        raise LaunchArgumentError("scenario", str(scenario), str(exc)) from None
    if run >= len(runs):
        raise LaunchArgumentError("run", str(run), f"{loaded.name} has {len(runs)} runs (0..{len(runs) - 1})")
    return loaded.name, len(runs)


def resolve(arguments: Mapping[str, str], scenarios_dir: Path, executables: Iterable[str], cwd: Path) -> GraphConfig:
    """Check every launch argument (names as in :data:`ARGUMENTS`); the first bad one raises
    :class:`LaunchArgumentError`, whose message names the argument, its value and what is wrong."""
    try:
        namespace = normalise_namespace(arguments["namespace"])
    except NamespaceError as exc:
        raise LaunchArgumentError("namespace", arguments["namespace"], str(exc)) from None
    mode = check_mode(arguments["mode"])
    controller = check_controller(arguments["controller"], executables)
    run = parse_run(arguments["run"])
    bag = check_bag(arguments["bag"], cwd)
    params_file, params = load_params_file(arguments["params_file"], cwd)
    file_mode = graph_mode_in(params, graph_nodes(recording=bag is not None), namespace, arguments["params_file"]) if mode is None else None
    scenario = resolve_scenario(arguments["scenario"], scenarios_dir, cwd)
    name, n_runs = check_flight(scenario, run)
    return GraphConfig(scenario=scenario, scenario_name=name, run=run, n_runs=n_runs,
                       mode=mode or file_mode or MODES[0], controller=controller, namespace=namespace, bag=bag,
                       params_file=params_file, params=params)


def node_parameters(config: GraphConfig, node: str) -> list[Any]:
    """``parameters=`` of a launch_ros Node: the params file, then what the launch sets on
    ``node`` (later entries win). With a bag every node but the logger waits for the logger."""
    own: dict[str, Any] = {"scenario": str(config.scenario), "run": config.run}
    own.update(params_file_overrides(config.params, node, config.namespace))
    if config.bag is not None:
        if node == "logger":
            own["bag"] = str(config.bag)
        else:
            own["wait_for_nodes"] = ["logger"]
    # every node: its QoS and clock depend on it (a mode:= wins over the file, as -p would)
    own["mode"] = config.mode
    return [str(config.params_file), own]


def remappings(namespace: str) -> list[tuple[str, str]]:
    """Each lockstep run owns its clock: a namespaced one publishes and reads it in its namespace."""
    ns = normalise_namespace(namespace)
    return [] if ns == "/" else [("/clock", f"{ns}/clock")]


def unknown_arguments(argv: Iterable[str], declared: Iterable[str] = ARGUMENTS) -> list[str]:
    """Names of ``name:=value`` command-line arguments that are none of ``declared``
    (launch itself ignores them: a mistyped ``scenaro:=`` would fly the default)."""
    known = set(declared) | {"launch-prefix", "launch-prefix-filter"}     # added by ros2 launch's own options
    names = [a.split(":=", 1)[0] for a in argv if ":=" in a]
    return [n for n in names if n not in known]


def exit_failure(node: str, returncode: int | None, shutting_down: bool) -> str | None:
    """Why the launch fails when ``node`` exited with ``returncode`` (None: it does not).
    While the launch is shutting down (Ctrl-C, or after another failure) nodes stop because
    they were told to; before that, any non-zero exit ends the flight, as in ``flapping-sil run``."""
    if shutting_down or returncode in (0, None):
        return None
    if returncode < 0:
        return f"{node} was killed by signal {-returncode}: stopping the graph"
    return f"{node} exited with code {returncode}: stopping the graph"


def resolve_robots(robots: str, scenario: str, run: str, scenarios_dir: Path, cwd: Path) -> list:
    """multi_robot.launch.py's ``robots:=``, ``scenario:=`` and ``run:=``, checked before any
    node starts: each robot's scenario (its own, or ``scenario:=``) by shipped name or path,
    loaded as the nodes will, and its run in range; a bad one is one line, exit 1."""
    from flapping_sil.cli.simulation import RobotSpecError, parse_robots

    default = resolve_scenario(scenario, scenarios_dir, cwd)
    try:
        parsed = parse_robots([t for t in robots.split(",") if t.strip()], default, parse_run(run))
    except RobotSpecError as exc:
        raise LaunchArgumentError("robots", robots, str(exc)) from None
    resolved = []
    for robot in parsed:
        path = robot.scenario if robot.scenario == default else resolve_scenario(str(robot.scenario), scenarios_dir, cwd)
        check_flight(path, robot.run)
        resolved.append(replace(robot, scenario=path))
    return resolved
