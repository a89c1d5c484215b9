"""What every node shares: the run it flies, QoS, stamps, parameter descriptors."""

from __future__ import annotations

import dataclasses
import faulthandler
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSCompatibility, QoSProfile, ReliabilityPolicy,
                       qos_check_compatible)

from flapping_sil.config import ConfigError, check_value
from flapping_sil.engine.batch import EngineSettings, RunSpec
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario
from flapping_sil import topics
from flapping_sil.topics import LAG_TICKS, TOPIC_CLOCK, TOPIC_DIAGNOSTICS, TOPIC_TF, TOPIC_TF_STATIC  # noqa: F401

# The nodes' topic names: robot topics relative to the node's namespace (several robots
# in one domain), /clock, /diagnostics, /tf and /tf_static global (flapping_sil/topics.py).
(TOPIC_IMU, TOPIC_GROUND_TRUTH, TOPIC_ACTUATOR_STATE, TOPIC_MOCAP, TOPIC_MOCAP_TICK, TOPIC_SETPOINT, TOPIC_COMMAND,
 TOPIC_STATUS) = (topics.relative(t) for t in topics.ROBOT_TOPICS)
TOPIC_FAULTS = topics.relative(topics.TOPIC_FAULTS)


def qos_profile(spec: topics.TopicQos) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=ReliabilityPolicy[spec.reliability.upper()],
                      durability=DurabilityPolicy[spec.durability.upper()])


def topic_qos(topic: str, mode: str) -> QoSProfile:
    """The profile of ``topic`` (a TOPIC_* name, relative or not) in ``mode``: the table in
    flapping_sil/topics.py, one choice per topic and mode (docs/architecture.md, QoS)."""
    return qos_profile(topics.topic_qos(topic if topic.startswith("/") else "/" + topic, mode))


# The lockstep profiles (replay and the recorder's view of the SIL's lockstep offers).
LOCKSTEP_QOS = topic_qos(topics.TOPIC_IMU, "lockstep")
CLOCK_QOS = topic_qos(topics.TOPIC_CLOCK, "lockstep")
DIAGNOSTICS_QOS = qos_profile(topics.DIAGNOSTICS_QOS)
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
    mode: str = "lockstep"         # lockstep | realtime: pacing and QoS (topics.TOPIC_QOS)

    @property
    def n_ticks(self) -> int:
        return self.scenario.n_ticks

    @property
    def dt(self) -> float:
        return 1.0 / self.settings.control_rate_hz


def declare_flight(node: Node, sim_time: bool = True) -> FlightPlan:
    """Declare ``scenario``, ``run`` and ``mode`` and load that run; a bad file ends the node
    clearly. In lockstep a node with ``sim_time`` follows the plant's /clock
    (:func:`follow_sim_time`); the plant, which owns that clock, and the recorder pass False."""
    node.declare_parameter("mode", "lockstep", ParameterDescriptor(
        description="lockstep: every node waits for each tick, on sim time (/clock); realtime: the plant "
                    "ticks at 512 Hz of wall time. Every node of a graph must get the same (QoS depends on it)",
        read_only=True))
    mode = node.get_parameter("mode").value
    if mode not in topics.MODES:
        raise ConfigError(node.get_name(), "mode", f"{mode!r} is not one of {', '.join(topics.MODES)}")
    if sim_time and mode == "lockstep":
        follow_sim_time(node)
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
    return FlightPlan(scenario, runs[index], settings, mode)


def declare_wingbeat_run(node: Node, reads: str, sim_time: bool = True):
    """A wingbeat robot's node: its read-only ``scenario`` parameter (``reads``: what the node
    takes from it) and the run it describes (flapping_sil.engine.wingbeat_run.WingbeatRun);
    a missing or bad file ends the node clearly. With ``sim_time`` the node follows the
    plant's /clock (:func:`follow_sim_time`); the plant, which owns it, passes False."""
    from flapping_sil.engine.wingbeat_run import load_wingbeat_run

    node.declare_parameter("scenario", "", ParameterDescriptor(
        description=f"scenario YAML of a wingbeat-resolved robot (config/scenarios/fourbar_*.yaml, robobee_*.yaml): "
                    f"{reads}; every node of the graph must get the same", read_only=True))
    if sim_time:
        follow_sim_time(node)
    path = node.get_parameter("scenario").value
    if not path:
        raise ConfigError(node.get_name(), "scenario", "parameter not set: -p scenario:=path/to/scenario.yaml")
    return load_wingbeat_run(path)


def follow_sim_time(node: Node) -> None:
    """use_sim_time true unless given: the node's clock (now(), its timers, its log stamps)
    is the plant's /clock, as the stamps of the lockstep messages are. Start-up checks run
    on the steady clock (:func:`wall_timer`): sim time does not move before tick 0."""
    from rclpy.parameter import Parameter

    if "use_sim_time" not in node._parameter_overrides:      # a user's explicit choice stands
        node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def wall_timer(node: Node, period_s: float, callback: Callable[[], None]):
    """A timer on the steady clock: start-up checks and watchdogs measure real waiting,
    whatever the node's clock (sim time stands still until the plant's first tick)."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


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


def flush(*publishers, timeout_s: float = 5.0) -> bool:
    """Wait until reliable subscribers have acknowledged everything published, so a node
    that is done does not take its last messages with it; True if they all did.

    One deadline for all publishers, waited for in short slices: the wait is in the
    middleware, where no signal handler runs, so a SIGINT during it must not wait for the
    whole timeout (seen in CI: a node stuck there outlived SIGINT and SIGTERM)."""
    import rclpy
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for pub in publishers:
        while not pub.wait_for_all_acked(Duration(seconds=FLUSH_SLICE_S)):
            if time.monotonic() >= deadline or not rclpy.ok():
                return False
    return True


#: Slice of :func:`flush`'s wait [s]: how long a stop request may wait for the middleware.
FLUSH_SLICE_S = 0.05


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

    timer = wall_timer(node, 0.02, check)


def matched_everyone(node: Node, publisher) -> bool:
    """True once ``publisher`` is matched with every reader the graph knows on its topic
    whose QoS it can match (a logger started before the graph must not miss the first tick;
    a reader asking for more than is offered, e.g. transient local of the volatile /tf,
    never matches and is not waited for). The publisher's own resolved name: graph queries
    do not apply remappings (/clock into a namespace)."""
    readers = [info for info in node.get_subscriptions_info_by_topic(publisher.topic_name)
               if qos_check_compatible(publisher.qos_profile, info.qos_profile)[0] != QoSCompatibility.ERROR]
    return publisher.get_subscription_count() >= len(readers)


def set_watchdog_timeout(node: Node, params: list) -> SetParametersResult:
    """A node's live ``watchdog_timeout_s`` (the descriptor has checked its range already):
    the new value goes to ``node.timeout`` at once."""
    for p in params:
        if p.name == "watchdog_timeout_s":
            node.timeout = float(p.value)
            node.get_logger().info(f"watchdog timeout now {node.timeout:g} s")
    return SetParametersResult(successful=True)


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
    faulthandler.enable()        # a crash in compiled code (seen once in CI: a plant's SIGSEGV at start) says where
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
        _report_start_failure(name, f"configuration error: {exc}")
        code = 2
    except ParameterException as exc:
        print(f"[{name}] parameter error: {exc}", file=sys.stderr)
        _report_start_failure(name, f"parameter error: {exc}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = getattr(node, "exit_code", 0) if node is not None else 0
    except _impl.RCLError as exc:
        if rclpy.ok():                   # a real middleware failure, not a stop mid-callback
            raise
        print(f"[{name}] stopped while publishing ({exc})", file=sys.stderr)
        code = getattr(node, "exit_code", 0) if node is not None else 0
    finally:
        _ignore_further_interrupts()
        close_outputs = getattr(node, "close_outputs", None)
        if close_outputs is not None:          # a bag is finished however long it takes
            close_outputs()
            code = code or getattr(node, "exit_code", 0)
        arm_teardown_watchdog(name, 1 if sys.exc_info()[0] is not None else code)
        report_outputs = getattr(node, "report_outputs", None)
        if report_outputs is not None:         # its /rosout line, inside the time limit
            report_outputs()
        if executor is not None:
            executor.shutdown()   # now, not in __del__ after the context is gone (a traceback)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
        _ignore_further_interrupts()       # rclpy's shutdown may have put Python's handler back
        _disarm_teardown_watchdog()
    return code


#: How long a node's middleware teardown may take before the process exits without it [s].
TEARDOWN_LIMIT_S = 3.0


_watchdog: threading.Timer | None = None


def arm_teardown_watchdog(name: str, code: int) -> None:
    """Exit with ``code`` if the teardown that follows does not end within TEARDOWN_LIMIT_S.
    Its work is done and its messages flushed: a middleware that hangs while destroying
    the node (seen in CI: a finished node outlived SIGINT and SIGTERM, was killed, and a
    complete run counted as failed) must not turn that into a failure. A hang inside a
    call that holds the interpreter lock stops the Python timer too (seen once in CI: a
    logger whose bag was finished outlived every signal); for a node whose work succeeded,
    faulthandler's thread (C, lock-free) then prints where it hung and the kernel's alarm
    ends the process (topics.ABANDONED_TEARDOWN_EXIT). Arming again restarts the clock."""
    global _watchdog

    def abandon() -> None:
        print(f"[{name}] middleware teardown still running after {TEARDOWN_LIMIT_S:g} s: exiting without it",
              file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(code)

    _disarm_teardown_watchdog()
    _watchdog = threading.Timer(TEARDOWN_LIMIT_S, abandon)
    _watchdog.daemon = True
    _watchdog.start()
    if code == 0 and threading.current_thread() is threading.main_thread():
        faulthandler.dump_traceback_later(TEARDOWN_LIMIT_S + 1.0, file=sys.stderr)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(math.ceil(TEARDOWN_LIMIT_S + 1.5))


def _disarm_teardown_watchdog() -> None:
    global _watchdog
    if _watchdog is not None:
        _watchdog.cancel()
        _watchdog = None
    if threading.current_thread() is threading.main_thread():
        signal.alarm(0)
        faulthandler.cancel_dump_traceback_later()


def _ignore_further_interrupts() -> None:
    """The node is stopping: a second SIGINT (ros2 launch sends one after its first) must
    not break the teardown with a KeyboardInterrupt traceback; SIGKILL still ends it, and
    a teardown that hangs ends after TEARDOWN_LIMIT_S."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


#: How long a node that cannot start waits for /diagnostics readers to get its report [s]:
#: at least a third of it for discovery. 1 s (half for discovery) lost the report now and
#: then on a loaded machine (CI: the monitor not yet discovered when the report went out).
FAILURE_REPORT_WAIT_S = 3.0


def _report_start_failure(program: str, message: str) -> None:
    """One ERROR on /diagnostics naming the node and why it could not start, so a monitor
    sees what the console line says. Published by a stand-in node (the real one never
    finished constructing; one of the same name in this process gets nothing delivered,
    seen with Fast DDS), the status named as the real node; a best effort: the exit
    status already says it."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

    name = program.removeprefix("flapping-sil-").removesuffix("_node")
    try:
        node = rclpy.create_node(f"{name}_start_failure")
    except Exception:                   # noqa: BLE001 — a name rcl refuses: the console line stays
        return
    try:
        pub = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, DIAGNOSTICS_QOS)
        start = time.monotonic()
        # discovery first (a third of the wait), then until every reader known is matched; a
        # stop signal (the graph stopping on this very failure) ends the wait and the report
        while time.monotonic() - start < FAILURE_REPORT_WAIT_S and (
                time.monotonic() - start < FAILURE_REPORT_WAIT_S / 3 or not matched_everyone(node, pub)):
            if not rclpy.ok():
                return
            time.sleep(0.02)
        array = DiagnosticArray(status=[DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                                         name=f"{node.get_namespace().rstrip('/')}/{name}",
                                                         hardware_id="flapping_sil", message=message)])
        array.header.stamp = node.get_clock().now().to_msg()
        pub.publish(array)
        flush(pub, timeout_s=FAILURE_REPORT_WAIT_S)
    except (_impl.RCLError, _impl.InvalidHandle):   # the latter: the shutdown destroyed the publisher mid-call
        if rclpy.ok():
            raise                        # not a stop mid-report: a real middleware failure
    finally:
        node.destroy_node()
