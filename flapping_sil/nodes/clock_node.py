"""clock: the one /clock of a multi-robot simulation, and the plant's side of it.

Each robot flies its own lockstep graph in its namespace, with its plant ``arbitrated``: the
plant publishes no clock; it reports every tick it publishes on ``<robot>/sim/tick``
(``[time_ns, end_ns]``: the time its state has reached and the end of its flight) and steps
past tick k only once ``/clock`` has reached t_k. This node publishes ``/clock`` as the
least time over the robots still flying (``flapping_sil.engine.sim_clock``): one sim time
for every robot's nodes, no robot more than one tick ahead of another, and each robot's
flight the same numbers as its solo run. It knows nothing of the robots beyond their
namespaces (``robots``, read-only) and ends, with exit code 0, once every robot's flight is done.

A robot that never reports (its plant is not running, or waits for something) ends the
simulation after ``startup_timeout_s``, which also covers every robot's first step (its
nodes' first messages, as the plant allows for its first command); later, a clock that
stands still for ``watchdog_timeout_s`` (live) ends it, naming the robots it waits for
(exit code 3 either way, as a plant's watchdog).
The default, 5 s, is longer than the plants' own watchdog (2 s), so a robot whose
controller went silent is reported by its plant, which knows why. A second publisher of
``/clock`` (another simulation, or a plant owning its clock, in this domain) is refused
before the first tick is published (exit code 2).
"""

from __future__ import annotations

import sys
import time
from functools import partial

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_namespace import validate_namespace
from rosgraph_msgs.msg import Clock
from std_msgs.msg import UInt64MultiArray

from flapping_sil import topics
from flapping_sil.config import ConfigError
from flapping_sil.engine.sim_clock import ClockArbiter, may_step, tick_ns
from flapping_sil.nodes import common
from flapping_sil.nodes.step_gate import StepGate

#: The clock and the robots' reports: only the newest value matters (time only grows), so
#: a reader keeps one; reliable, so the last one (a robot's end) is never lost; transient
#: local, so a reader that matches late still gets it.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Exit codes, as the plant's: a robot (or the clock) silent too long; a configuration error.
STALLED = 3
REFUSED = 2


def nanoseconds(msg: Clock) -> int:
    return msg.clock.sec * 1_000_000_000 + msg.clock.nanosec


def stamp_of_ns(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def tick_topic(robot: str) -> str:
    """Where robot ``robot`` (a namespace) reports its ticks."""
    return robot.rstrip("/") + topics.TOPIC_SIM_TICK


class ArbitratedClock(StepGate):
    """An arbitrated plant's side of the clock node: report each published tick, and hold a
    step past tick k until ``/clock`` has reached t_k (the step then runs from the clock's callback,
    followed by what was deferred meanwhile: with the one-tick delay, the next command may come first)."""

    def __init__(self, node: Node, dt: float, n_ticks: int) -> None:
        super().__init__()
        self.dt = dt
        self.end_ns = tick_ns(n_ticks, dt)
        self.pub = node.create_publisher(UInt64MultiArray, topics.TOPIC_SIM_TICK.lstrip("/"),
                                         common.topic_qos(topics.TOPIC_SIM_TICK, "lockstep"))
        node.create_subscription(Clock, common.TOPIC_CLOCK, self.on_clock, LATEST_QOS)
        self.clock_ns = -1

    def report(self, k: int) -> None:
        """This robot has reached tick k (k = n_ticks: its flight is done)."""
        self.pub.publish(UInt64MultiArray(data=[tick_ns(k, self.dt), self.end_ns]))

    def allows(self, k: int) -> bool:
        return may_step(k, self.dt, self.clock_ns)

    def awaited(self) -> str:
        k = self.held_tick
        return f"/clock to reach tick {k} ({tick_ns(k, self.dt) * 1e-9:.3f} s) (is the clock node running?)"

    def on_clock(self, msg: Clock) -> None:
        self.clock_ns = max(self.clock_ns, nanoseconds(msg))
        self.release()


class ClockNode(Node):
    message_driven = True      # spun by nodes/spin.py: its work comes with the robots' reports

    def __init__(self) -> None:
        super().__init__("clock")
        robots = self.declare_parameter("robots", Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description="namespaces of the robots of this simulation (e.g. [/nimble1, /nimble2]): /clock is the "
                        "least time over those still flying", read_only=True)).value
        self.declare_parameter("startup_timeout_s", 120.0, ParameterDescriptor(
            description="time allowed for every robot's first tick (node start-up, compilation) [s]",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)], read_only=True))
        self.declare_parameter("watchdog_timeout_s", 5.0, ParameterDescriptor(
            description="the clock standing still this long ends the simulation [s]; keep it above the plants' "
                        "watchdog_timeout_s, so a plant reports its own silent controller first; live",
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=3600.0, step=0.0)]))
        self.robots = [self._robot(r) for r in robots or ()]
        if not self.robots:
            raise ConfigError(self.get_name(), "robots", "parameter not set: -p robots:=[/nimble1,/nimble2]")
        try:
            self.arbiter = ClockArbiter(self.robots)
        except ValueError as exc:
            raise ConfigError(self.get_name(), "robots", str(exc)) from None
        self.startup_timeout = self.get_parameter("startup_timeout_s").value
        self.timeout = self.get_parameter("watchdog_timeout_s").value
        self.add_on_set_parameters_callback(partial(common.set_watchdog_timeout, self))
        self.finished = False
        self.exit_code = 0
        self.created = self.advanced_at = time.perf_counter()
        self.advances = 0                  # clock values published
        self.pub_clock = self.create_publisher(Clock, common.TOPIC_CLOCK, common.CLOCK_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.DIAGNOSTICS_QOS)
        # the reports (and with them the first tick) once /clock reaches a recorder we wait for
        common.when_ready(self, common.declare_wait_for_nodes(self), [self.pub_clock], self.subscribe)
        self.create_timer(0.05, self.on_watchdog)

    def _robot(self, name: str) -> str:
        namespace = "/" + name.strip().strip("/")
        try:
            validate_namespace(namespace)
        except InvalidNamespaceException as exc:      # its first line says what is wrong
            reason = str(exc).splitlines()[0].removeprefix("Invalid namespace: ")
            raise ConfigError(self.get_name(), "robots", f"{name!r} is not a namespace: {reason}") from None
        if namespace == "/":
            raise ConfigError(self.get_name(), "robots", "a robot needs a namespace of its own, not the root")
        return namespace

    def subscribe(self) -> None:
        for robot in self.robots:
            self.create_subscription(UInt64MultiArray, tick_topic(robot),
                                     lambda msg, robot=robot: self.on_report(robot, msg), LATEST_QOS)
        self.get_logger().info(f"one clock for {len(self.robots)} robots: {', '.join(self.robots)}")

    def on_report(self, robot: str, msg: UInt64MultiArray) -> None:
        if self.finished:
            return
        if len(msg.data) != 2:
            self.fail(REFUSED, f"{tick_topic(robot)} carries {list(msg.data)}, not [time_ns, end_ns]: "
                               "is its plant arbitrated (arbitrated:=true)?")
            return
        first = self.arbiter.clock_ns < 0
        clock = self.arbiter.report(robot, int(msg.data[0]), int(msg.data[1]), time.perf_counter())
        if clock is not None:
            other = self.other_publisher() if first else None
            if other is not None:
                self.fail(REFUSED, f"refusing to start: {common.TOPIC_CLOCK} already has a publisher, node {other} "
                                   "(another simulation, or a plant that owns its clock, in this domain?)")
                return
            self.pub_clock.publish(Clock(clock=stamp_of_ns(clock)))
            self.advanced_at = time.perf_counter()
            self.advances += 1
            if first:
                self.get_logger().info("every robot has reported its first tick: the clock runs")
        if self.arbiter.done:
            self.report(DiagnosticStatus.OK, f"simulation complete: every robot's flight is done "
                                             f"(clock at {self.arbiter.clock_ns * 1e-9:.3f} s)")
            self.get_logger().info(f"simulation complete: {len(self.robots)} robots, clock at "
                                   f"{self.arbiter.clock_ns * 1e-9:.3f} s")
            common.flush(self.pub_clock, self.pub_diag)
            self.finished = True

    def other_publisher(self) -> str | None:
        """Another node publishing /clock, by name when discovery has named it."""
        me = self.get_fully_qualified_name()
        for info in self.get_publishers_info_by_topic(self.pub_clock.topic_name):
            name = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            if name != me:
                return "(not yet named)" if info.node_name.startswith("_NODE_NAME_UNKNOWN") else name
        return None

    def on_watchdog(self) -> None:
        if self.finished:
            return
        now = time.perf_counter()
        missing = self.arbiter.missing
        if missing:
            if now - self.created >= self.startup_timeout:
                self.fail(STALLED, f"no tick from robot {', '.join(missing)} in {now - self.created:.1f} s (its plant "
                                   "is not running, or still waits for its graph: see its log): ending the simulation")
            return
        # until every robot has made its first step, start-up allowances hold (first messages, compilation)
        limit = self.startup_timeout if self.advances < 2 else self.timeout
        if now - self.advanced_at >= limit:
            self.fail(STALLED, f"the clock has stood at {self.arbiter.clock_ns * 1e-9:.3f} s for "
                               f"{now - self.advanced_at:.2f} s: robot {', '.join(self.arbiter.holding())} reported "
                               "no tick since (its plant stalled?): ending the simulation")

    def fail(self, code: int, message: str) -> None:
        self.get_logger().error(message)
        self.report(DiagnosticStatus.ERROR, message)
        common.flush(self.pub_diag, timeout_s=2.0)
        self.exit_code = code
        self.finished = True

    def report(self, level: int, message: str) -> None:
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(), hardware_id="flapping_sil",
                                  message=message)
        clock = max(self.arbiter.clock_ns, 0)
        status.values = [KeyValue(key="clock_s", value=f"{clock * 1e-9}"),
                         KeyValue(key="robots", value=",".join(self.robots))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_of_ns(clock)
        self.pub_diag.publish(array)


def main() -> None:
    sys.exit(common.run_node(ClockNode))


if __name__ == "__main__":
    main()
