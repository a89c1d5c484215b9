"""What every node shares: the run it flies, QoS, stamps, parameter descriptors."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flapping_sil.config import ConfigError, check_value
from flapping_sil.engine.batch import EngineSettings, RunSpec
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario
from flapping_sil import topics
from flapping_sil.topics import LAG_TICKS, TOPIC_CLOCK, TOPIC_DIAGNOSTICS, TOPIC_TF, TOPIC_TF_STATIC  # noqa: F401

# The nodes' topic names: robot topics relative to the node's namespace (several robots
# in one domain), /clock, /diagnostics, /tf and /tf_static global (flapping_sil/topics.py).
(TOPIC_IMU, TOPIC_GROUND_TRUTH, TOPIC_ACTUATOR_STATE, TOPIC_MOCAP, TOPIC_MOCAP_TICK, TOPIC_SETPOINT, TOPIC_COMMAND,
 TOPIC_STATUS) = (topics.relative(t) for t in topics.ROBOT_TOPICS)

# Lockstep traffic: every message matters and each tick waits for it, so reliable, and
# transient local so a reader that matches a moment late still gets the first ticks
# (consumers key everything by tick and ignore what they had). A reliable keep-last
# writer drops its oldest sample when a slow reader (the recorder, on a busy machine)
# has not acknowledged it yet, so the history is deep: LAG_TICKS ticks of lag before
# anything is lost (a few MB per writer).
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LAG_TICKS,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /clock: the same. Sim-time subscribers (best effort or reliable, volatile) still match a
# transient-local writer and get only new ticks; a recorder that matches a moment late
# gets the ticks it missed. /diagnostics: reliable, and transient local so a monitor that
# matches a moment late (a node that fails at start-up reports at once) still gets the
# last reports; volatile readers such as diagnostic_aggregator match it too.
CLOCK_QOS = LOCKSTEP_QOS
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /tf and /tf_static as tf2 offers them, so tf2 listeners, rviz and rosbag2 match as usual:
# /tf reliable and volatile (deeper than tf2's 100: topics.tf_depth), /tf_static reliable,
# transient local, depth 1 (the one message of every static transform, for late joiners).
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topics.TF_STATIC_DEPTH,
                           reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def tf_qos(every: int) -> QoSProfile:
    """/tf's QoS when it has a message every ``every`` ticks (topics.tf_every)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topics.tf_depth(every),
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


#: /tf's QoS at the plant's default rate and the default tick rate.
TF_QOS = tf_qos(topics.tf_every(topics.TF_RATE_HZ, EngineSettings().control_rate_hz))



@dataclasses.dataclass(frozen=True)
class FlightPlan:
    """The scenario run a node takes part in (every node of a graph loads the same one)."""

    scenario: Scenario
    run: RunSpec
    settings: EngineSettings

    @property
    def n_ticks(self) -> int:
        return self.scenario.n_ticks

    @property
    def dt(self) -> float:
        return 1.0 / self.settings.control_rate_hz


def declare_flight(node: Node) -> FlightPlan:
    """Declare ``scenario`` and ``run`` and load that run; a bad file ends the node clearly."""
    node.declare_parameter("scenario", "", ParameterDescriptor(
        description="scenario YAML (config/scenarios/*.yaml); every node of a graph must get the same",
        read_only=True))
    node.declare_parameter("run", 0, ParameterDescriptor(
        description="index of the run (variant x repeat) of the scenario to fly",
        integer_range=[IntegerRange(from_value=0, to_value=100000, step=1)], read_only=True))
    node.declare_parameter("command_delay_ticks", -1, ParameterDescriptor(
        description="1: the plant applies each command one tick late (computation delay; the lockstep "
                    "plant then pipelines two ticks); 0: at once; -1: as the scenario's engine.command_delay_ticks",
        integer_range=[IntegerRange(from_value=-1, to_value=1, step=1)], read_only=True))
    path = node.get_parameter("scenario").value
    if not path:
        raise ConfigError(node.get_name(), "scenario", "parameter not set: -p scenario:=path/to/scenario.yaml")
    scenario = load_scenario(path)
    runs = build_runs(scenario)
    index = node.get_parameter("run").value
    if index >= len(runs):
        raise ConfigError(path, "run", f"{index} is out of range: the scenario has {len(runs)} runs")
    settings = scenario.settings()
    delay = node.get_parameter("command_delay_ticks").value
    if delay >= 0:
        settings = dataclasses.replace(settings, command_delay_ticks=delay)
    return FlightPlan(scenario, runs[index], settings)


def stamp_of_time(t: float):
    """builtin_interfaces/Time of sim time ``t`` [s], to the nanosecond."""
    from builtin_interfaces.msg import Time

    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_of_tick(k: int, dt: float):
    """builtin_interfaces/Time of tick k (integer nanoseconds, so ticks map back exactly)."""
    return stamp_of_time(k * dt)


def tick_of_stamp(stamp, dt: float) -> int:
    return round((stamp.sec * 1_000_000_000 + stamp.nanosec) / (dt * 1e9))


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def descriptor_for(field: dataclasses.Field, prefix: str = "") -> ParameterDescriptor:
    """A ROS parameter descriptor from a parameter record's field declaration."""
    meta = field.metadata
    desc = ParameterDescriptor(description=(meta.get("doc") or field.name) + (f" [{meta['unit']}]" if meta.get("unit") else ""))
    lo, hi = meta.get("lo"), meta.get("hi")
    if isinstance(field.default, float) and (lo is not None or hi is not None):
        # open-ended ranges as ±inf (rclpy enforces those), so `ros2 param describe` shows them
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if lo is None else float(lo), to_value=math.inf if hi is None else float(hi), step=0.0)]
    return desc


def record_setter(record_fields: dict[str, tuple[Any, dataclasses.Field]],
                  apply: Callable[[dict[str, Any]], None]) -> Callable[[list], SetParametersResult]:
    """An on-set-parameters callback validating each value with the field's declaration
    (type, finiteness, range) and handing accepted values to ``apply``."""

    def callback(params: list) -> SetParametersResult:
        accepted: dict[str, Any] = {}
        for p in params:
            if p.name not in record_fields:
                continue
            _, field = record_fields[p.name]
            try:
                accepted[p.name] = check_value(field, p.value, "parameter", p.name)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if accepted:
            try:
                apply(accepted)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return callback


def flush(*publishers, timeout_s: float = 5.0) -> None:
    """Block until reliable subscribers have acknowledged everything published, so a
    node that is done does not take its last messages with it."""
    from rclpy.duration import Duration

    for pub in publishers:
        pub.wait_for_all_acked(Duration(seconds=timeout_s))


def declare_wait_for_nodes(node: Node) -> list[str]:
    """Declare ``wait_for_nodes``: nodes this one's first messages wait for (a recorder)."""
    from rclpy.parameter import Parameter

    param = node.declare_parameter("wait_for_nodes", Parameter.Type.STRING_ARRAY, ParameterDescriptor(
        description="nodes (name or /namespace/name) that must be in the graph with their subscriptions "
                    "before this node's first message, e.g. [logger] so a recorder misses nothing and gets "
                    "every topic in order", read_only=True))
    names = list(param.value or ())
    for name in names:
        if not name or any(c.isspace() for c in name) or name.endswith("/"):
            raise ConfigError(node.get_name(), "wait_for_nodes", f"{name!r} is not a node name (e.g. logger or /ns/logger)")
    return names


def missing_nodes(node: Node, wanted: Sequence[str]) -> list[str]:
    """Those of ``wanted`` not yet in this node's view of the graph with subscriptions of
    their own: a plain name is a node in this node's namespace (another robot's logger
    is not ours), /namespace/name any node."""
    own = node.get_namespace().rstrip("/")
    missing = list(wanted)
    for name, namespace in node.get_node_names_and_namespaces():
        full = f"{namespace.rstrip('/')}/{name}"
        for w in [w for w in missing if (w.startswith("/") and w == full) or (w == name and namespace.rstrip("/") == own)]:
            if node.get_subscriber_names_and_types_by_node(name, namespace):
                missing.remove(w)
    return missing


def when_ready(node: Node, wanted: Sequence[str], publishers: Sequence[Any], then: Callable[[], None]) -> None:
    """Call ``then`` once ``wanted`` nodes are in this node's graph view and each publisher is
    matched with every reader known on its topic; at once when nothing is wanted. Discovery
    is per process: the plant seeing the recorder does not mean this node's writers do."""
    if not wanted:
        then()
        return

    def check() -> None:
        if missing_nodes(node, wanted) or not all(matched_everyone(node, pub) for pub in publishers):
            return
        timer.cancel()
        then()

    timer = node.create_timer(0.02, check)


def matched_everyone(node: Node, publisher) -> bool:
    """True once ``publisher`` is matched with every reader the graph knows on its topic
    (a logger started before the graph must not miss the first tick). The publisher's own
    resolved name: count_subscribers does not apply remappings (/clock into a namespace)."""
    return publisher.get_subscription_count() >= node.count_subscribers(publisher.topic_name)


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def run_node(factory: Callable[[], Node]) -> int:
    """Init rclpy, spin the node until it finishes, shut down cleanly; returns the exit code.
    A node whose ``message_driven`` is true is spun by :mod:`flapping_sil.nodes.spin`."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from rclpy.exceptions import ParameterException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

    name = Path(sys.argv[0]).stem
    try:
        rclpy.init(args=sys.argv)
    except _impl.RCLError as exc:
        print(f"[{name}] cannot start: {exc} (check --params-file and --ros-args)", file=sys.stderr)
        return 2
    code = 0
    node = None
    executor = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if getattr(node, "message_driven", False):
            from flapping_sil.nodes.spin import spin_until_finished

            spin_until_finished(node, executor)
        while rclpy.ok() and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.1)
        code = getattr(node, "exit_code", 0)
    except ConfigError as exc:
        print(f"[{name}] configuration error: {exc}", file=sys.stderr)
        code = 2
    except ParameterException as exc:
        print(f"[{name}] parameter error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = getattr(node, "exit_code", 0) if node is not None else 0
    except _impl.RCLError as exc:
        if rclpy.ok():                   # a real middleware failure, not a stop mid-callback
            raise
        print(f"[{name}] stopped while publishing ({exc})", file=sys.stderr)
        code = getattr(node, "exit_code", 0) if node is not None else 0
    finally:
        if executor is not None:
            executor.shutdown()   # now, not in __del__ after the context is gone (a traceback)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code
