"""Several robots in one simulation: which nodes it is made of, for ``flapping-sil run --robot``
and ``launch/multi_robot.launch.py`` alike. Plain data, no rclpy and no launch, so the tests
check what both start.

One lockstep clock for all robots, by a clock arbiter: every robot flies its own graph
(plant, mocap, pilot, autopilot) in its namespace, as a namespaced run does, except that its
plant is ``arbitrated`` and publishes no clock; the ``clock`` node (root namespace) publishes
the one global ``/clock`` as the least time over the robots still flying, and a plant steps
past tick k only once ``/clock`` has reached t_k (nodes/clock_node.py). With a bag, one
logger in the root namespace records every robot's topics, ``/clock`` and ``/diagnostics``
into one bag; it has no scenario of its own (the robots' flights may differ in length), so
it records until run (or launch) stops it once every other node has ended.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

from flapping_sil.cli.graph import NODES, NamespaceError, normalise_namespace

CLOCK_MODULE = "flapping_sil.nodes.clock_node"
LOGGER_MODULE = "flapping_sil.nodes.logger_node"


class RobotSpecError(ValueError):
    """A robot list that cannot be flown; the message says why and what is expected."""


@dataclass(frozen=True)
class Robot:
    """One robot of a simulation: its namespace, the scenario file it flies and its run index."""

    namespace: str
    scenario: Path
    run: int = 0

    @property
    def label(self) -> str:
        """How logs and ``--param`` name it: the namespace without the leading slash."""
        return self.namespace.lstrip("/")


ROBOT_SYNTAX = "NAME[=SCENARIO][@RUN], e.g. nimble1, nimble2=config/scenarios/step_45.yaml@1"


def parse_robot(text: str, scenario: Path, run: int = 0) -> Robot:
    """``NAME[=SCENARIO][@RUN]``: the robot's namespace, its own scenario file (default
    ``scenario``) and run index (default ``run``)."""
    rest, _, index = text.rpartition("@")
    if index.isdigit():                 # a run index (an @ inside a file name stays in it)
        text_without_run, run = rest, int(index)
    else:
        text_without_run = text
    name, eq, path = text_without_run.partition("=")
    if eq and not path:
        raise RobotSpecError(f"robot {text!r}: no scenario file after =; expected {ROBOT_SYNTAX}")
    try:
        namespace = normalise_namespace(name)
    except NamespaceError as exc:
        raise RobotSpecError(f"robot {text!r}: {exc}") from None
    if namespace == "/":
        raise RobotSpecError(f"robot {text!r}: a robot needs a namespace of its own; expected {ROBOT_SYNTAX}")
    return Robot(namespace, Path(path) if eq else Path(scenario), run)


def parse_robots(texts: Iterable[str], scenario: Path, run: int = 0) -> list[Robot]:
    """Every robot, each in a namespace of its own."""
    robots: list[Robot] = []
    for text in texts:
        robot = parse_robot(text, scenario, run)
        if any(r.namespace == robot.namespace for r in robots):
            raise RobotSpecError(f"robot {robot.namespace} is listed twice: each robot needs a namespace of its own")
        robots.append(robot)
    if not robots:
        raise RobotSpecError(f"no robot given; expected {ROBOT_SYNTAX}")
    return robots


@dataclass(frozen=True)
class NodeSpec:
    """One node of a simulation: what ``run`` starts as a process and the launch file declares."""

    label: str                 # in logs and --param: plant, nimble1/plant, clock, logger
    name: str                  # the node's name, also its executable (ros2 run flapping_sil NAME)
    module: str                # what run starts with python -m
    namespace: str = "/"
    parameters: tuple[tuple[str, Any], ...] = ()
    role: str = ""             # plant | clock | logger: what the exit status and the stop rules look at
    ends_itself: bool = True   # false: runs until stopped (the logger of a simulation)
    extra: tuple[str, ...] = field(default=())     # "name:=value" from --param, after ``parameters``

    def ros_args(self) -> list[str]:
        """Its --ros-args: namespace and parameters (the global /clock is not remapped)."""
        args = [] if self.namespace == "/" else ["-r", f"__ns:={self.namespace}"]
        for name, value in self.parameters:
            args += ["-p", f"{name}:={ros_value(value)}"]
        for assignment in self.extra:
            args += ["-p", assignment]
        return args


def ros_value(value: Any) -> str:
    """A parameter value as ``-p name:=VALUE`` takes it (YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(ros_value(v) for v in value) + "]"
    return str(value)


def simulation_nodes(robots: Sequence[Robot], bag: Path | None = None, controller: str | None = None) -> list[NodeSpec]:
    """The nodes of one simulation of ``robots``: the clock first (its start-up allowance
    then runs out before any plant's), the logger with ``bag``, then each robot's graph."""
    namespaces = [r.namespace for r in robots]
    waits = (("wait_for_nodes", ["/logger"]),) if bag is not None else ()
    nodes = [NodeSpec("clock", "clock", CLOCK_MODULE, parameters=(("robots", namespaces), *waits), role="clock")]
    if bag is not None:
        nodes.append(NodeSpec("logger", "logger", LOGGER_MODULE, role="logger", ends_itself=False,
                              parameters=(("bag", str(Path(bag).resolve())), ("namespaces", namespaces))))
    for robot in robots:
        flight = (("scenario", str(robot.scenario.resolve())), ("run", robot.run))
        for name, module in NODES:
            module = controller if name == "autopilot" and controller else module
            own = (("arbitrated", True),) if name == "plant" else ()
            nodes.append(NodeSpec(f"{robot.label}/{name}", name, module, robot.namespace,
                                  parameters=(*flight, *own, *waits), role="plant" if name == "plant" else ""))
    return nodes


def with_params(nodes: Sequence[NodeSpec], node_params: dict[str, list[str]]) -> list[NodeSpec]:
    """``--param`` assignments by node: ``plant`` (every robot's plant), ``nimble1/plant``
    (that robot's), ``clock``, ``logger``; an unknown node is an error naming the known ones."""
    labels = {n.label for n in nodes}
    names = {n.name for n in nodes}
    for key in node_params:
        if key.lstrip("/") not in labels and key not in names:
            raise RobotSpecError(f"--param for node {key!r}: this simulation has {', '.join(sorted(names))} "
                                 f"(every robot's) and {', '.join(sorted(labels - names))}")
    out = []
    for node in nodes:
        extra = [a for key, values in node_params.items() if key == node.name or key.lstrip("/") == node.label
                 for a in values]
        out.append(NodeSpec(node.label, node.name, node.module, node.namespace, node.parameters, node.role,
                            node.ends_itself, tuple(extra)))
    return out


class ExitWatch:
    """When a simulation stops, as run decides it (for the launch file, which sees one exit at a
    time): at once when a node fails, and once every node that ends by itself has ended
    (the logger is then stopped, having recorded everything)."""

    def __init__(self, nodes: Sequence[NodeSpec]) -> None:
        self.waiting = {n.label for n in nodes if n.ends_itself}

    def exited(self, label: str, code: int) -> str | None:
        """The reason to shut the simulation down after ``label`` exited with ``code``, if any."""
        if code != 0:
            return f"{label} exited with {code}: stopping the simulation"
        self.waiting.discard(label)
        return None if self.waiting else "every robot's flight is done"

    def launch_decision(self, label: str, code: int, shutting_down: bool) -> tuple[str, str] | None:
        """What the launch does after ``label`` exited with ``code``: ("fail", reason) — the
        launch must end with a failing status (ros2 launch returns 0 after a requested
        Shutdown, so the handler raises) —, ("stop", reason) — a complete simulation, shut
        down —, or None. Exits during a shutdown already under way (Ctrl-C) decide nothing."""
        if shutting_down:
            return None
        reason = self.exited(label, code)
        if reason is None:
            return None
        return ("fail" if code != 0 else "stop"), reason
