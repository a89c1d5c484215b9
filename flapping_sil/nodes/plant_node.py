"""plant: the flapping-wing dynamics, actuators and IMU; owns sim time.

Lockstep (default): publish /imu, /ground_truth, /actuator_state for tick k (/clock at
``clock_rate_hz``, /tf at ``tf_rate_hz``), wait for the autopilot's command for tick k, integrate to
k+1, repeat, as fast as the graph answers; /tf_static goes out once, at start. Real
time: the same on the plant's own fixed 512 Hz wall-clock schedule, each step flying the
command due at its tick if it arrived in time (engine/realtime.py: late commands, command
latency and late steps are counted and reported; more late commands than
``timing_violations_allowed`` end the run with exit code 5, the timing contract broken). A
watchdog reports a silent autopilot on /diagnostics and, as configured, holds the last
command or ends the run (exit code 3).

Bad commands are reported the way diagnostic_updater does it: counted, and once a second
one status with the counts since the last report — non-finite commands (rejected, the last
valid one held) and commands outside the actuator's range (clipped by the model) — WARN,
or ERROR when more than ``bad_command_error_fraction`` of the ticks in that second were bad.

Arbitrated (``arbitrated:=true``, one robot of a multi-robot simulation): the clock node
owns /clock; the plant reports each tick on sim/tick and steps past tick k only once
/clock has reached t_k (nodes/clock_node.py).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from tf2_msgs.msg import TFMessage

from flapping_sil import topics
from flapping_sil.engine.faults import timeline
from flapping_sil.engine.lockstep import PlantSide
from flapping_sil.engine.realtime import CommandTimeline, TimingReport
from flapping_sil.msg import ActuatorCommand, FaultEvent
from flapping_sil.nodes import common, convert
from flapping_sil.nodes.clock_node import ArbitratedClock
from flapping_sil.nodes.step_gate import RecorderGate


#: Discovery time before tick 0 [s]: another graph's plant on the same names must be
#: known by then to be refused (Fast DDS on one machine finds its peers in ~0.1-0.3 s).
DISCOVERY_SETTLE_S = 0.5
#: Exit code of a real-time run whose timing contract was broken (too many late commands).
TIMING_VIOLATED = 5
#: Real time, before the controller's first answer: tick 0 is sent again this often [s].
TICK0_RESEND_S = 1.0


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        self.plan = common.declare_flight(self, sim_time=False)     # it owns the clock
        self.declare_parameter("watchdog_timeout_s", 2.0, ParameterDescriptor(
            description="silence of the autopilot after which the watchdog acts [s]; live (ros2 param set)",
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=3600.0, step=0.0)]))
        self.declare_parameter("bad_command_error_fraction", 0.1, ParameterDescriptor(
            description="share of the ticks of a one-second report with bad commands above which it is an ERROR",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)], read_only=True))
        self.declare_parameter("startup_timeout_s", 120.0, ParameterDescriptor(
            description="time allowed for the first command (node start-up, compilation) [s]; arbitrated, also "
                        "the longest wait for /clock (the clock node watches the robots itself, and names one that stalls)",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)], read_only=True))
        self.declare_parameter("controller_node", "", ParameterDescriptor(
            description="the node whose actuator commands fly the robot (name in this namespace, or "
                        "/ns/name); empty: the one node publishing them when the run starts. Commands "
                        "from any other publisher are reported, and in lockstep refused", read_only=True))
        self.declare_parameter("watchdog_action", "stop", ParameterDescriptor(
            description="stop: end the run with exit code 3; hold: keep the last command and go on",
            read_only=True))
        self.declare_parameter("arbitrated", False, ParameterDescriptor(
            description="false: this plant owns /clock; true: one robot of a multi-robot simulation, whose /clock the "
                        "clock node publishes: report each tick on sim/tick, step past tick k once /clock has reached it",
            read_only=True))
        self.declare_parameter("timing_violations_allowed", 0, ParameterDescriptor(
            description="real time: ticks that may fly a late command (one that missed its step) before the "
                        "run counts as not the lockstep flight: exit code 5 and an ERROR status",
            integer_range=[IntegerRange(from_value=0, to_value=1 << 40, step=1)], read_only=True))
        self.declare_parameter("tf_rate_hz", topics.TF_RATE_HZ, ParameterDescriptor(
            description="rate of odom -> base_link on /tf [Hz, sim time]: the tick rate divided by a whole "
                        "number (512, 256, 128, ...), 0 = no /tf (each message costs plant time in lockstep)",
            integer_range=[IntegerRange(from_value=0, to_value=100000, step=1)], read_only=True))
        self.declare_parameter("clock_rate_hz", topics.CLOCK_RATE_HZ, ParameterDescriptor(
            description="rate of /clock [Hz, sim time]: the tick rate divided by a whole number (512, 64, ...); "
                        "the lockstep nodes go by their messages' stamps, /clock only moves their sim-time "
                        "clocks, and each message costs every use_sim_time node a delivery",
            integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)], read_only=True))
        self.mode = self.plan.mode
        self.message_driven = True       # spun by nodes/spin.py (real time: on its schedule, due_in/on_due)
        self.wait_for_nodes = common.declare_wait_for_nodes(self)
        self.action = self.get_parameter("watchdog_action").value
        if self.action not in ("stop", "hold"):
            raise common.ConfigError(self.get_name(), "watchdog_action", f"{self.action!r} is not one of stop, hold")
        arbitrated = self.get_parameter("arbitrated").value
        if arbitrated and self.mode != "lockstep":
            raise common.ConfigError(self.get_name(), "arbitrated", "a shared clock needs mode lockstep")
        self.controller = self._qualified(self.get_parameter("controller_node").value)
        self.controller_gids: set[bytes] = set()     # the controller's command writers
        self.senders: dict[bytes, str] = {}          # publisher gid -> its node, as discovery names it
        self.foreign: dict[str, int] = {}            # other publishers' commands, since the last report
        self.foreign_total = 0
        self.timeout = self.get_parameter("watchdog_timeout_s").value
        self.startup_timeout = self.get_parameter("startup_timeout_s").value
        self.error_fraction = self.get_parameter("bad_command_error_fraction").value
        self.allowed_violations = self.get_parameter("timing_violations_allowed").value
        try:
            self.tf_every = topics.tf_every(self.get_parameter("tf_rate_hz").value, self.plan.settings.control_rate_hz)
        except ValueError as exc:
            raise common.ConfigError(self.get_name(), "tf_rate_hz", str(exc)) from None
        try:
            self.clock_every = topics.clock_every(self.get_parameter("clock_rate_hz").value,
                                                  self.plan.settings.control_rate_hz)
        except ValueError as exc:
            raise common.ConfigError(self.get_name(), "clock_rate_hz", str(exc)) from None
        self.frames = topics.Frames.of(self.get_namespace())
        self.add_on_set_parameters_callback(partial(common.set_watchdog_timeout, self))

        # With the one-tick computation delay, x_{k+1} needs only the command of tick k-1, so
        # the lockstep plant publishes tick k+1 while the controller still works on tick k:
        # two ticks in flight. It then applies each command as it comes, one tick late, which
        # is the batch engine's command_delay_ticks = 1 (the first period gets the held command).
        self.pipelined = self.mode == "lockstep" and self.plan.settings.command_delay_ticks == 1
        # in real time the command timeline applies the delay: each step picks the command of its tick
        settings = dataclasses.replace(self.plan.settings, command_delay_ticks=0) \
            if self.pipelined or self.mode == "realtime" else self.plan.settings
        self.side = PlantSide(self.plan.run, settings)
        self.command = self.side.held.copy()
        self.rejected = 0                     # non-finite commands, in all
        self.clipped = 0                      # finite commands outside the actuator range, in all
        self.reported = (0, 0, 0)             # (rejected, clipped, tick) at the last bad-command report
        self.bounds = np.array(self.plan.run.plant.input_bounds, dtype=float).reshape(-1, 2)
        self.timeline = CommandTimeline(self.side.held, self.plan.settings.command_delay_ticks)
        self.timing = TimingReport()
        self.timing_reported = (0, 0)       # (late command ticks, steps) at the last timing report
        self.published_ns = np.zeros(self.plan.n_ticks + 1, dtype=np.int64)   # real time: when each tick went out
        self.schedule_ns = 0                # real time: when tick 0 is due (the first command's arrival)
        self.last_tick: list = []           # (publisher, message) of the last tick, to send again
        self.finished = False
        self.exit_code = 0
        def qos(topic: str):
            return common.topic_qos(topic, self.mode)

        # arbitrated, this robot's clock-ish publisher is its tick report to the clock node
        self.clock = ArbitratedClock(self, self.plan.dt, self.plan.n_ticks) if arbitrated else None
        # lockstep: no further ahead of the recorder than its readers' histories can make up
        self.recorder = RecorderGate(self, self.plan.dt) if self.mode == "lockstep" else None
        self.gates = [gate for gate in (self.recorder, self.clock) if gate is not None]
        self.pub_clock = self.clock.pub if arbitrated else self.create_publisher(Clock, common.TOPIC_CLOCK,
                                                                                  qos(common.TOPIC_CLOCK))
        self.pub_imu = self.create_publisher(Imu, common.TOPIC_IMU, qos(common.TOPIC_IMU))
        self.pub_truth = self.create_publisher(Odometry, common.TOPIC_GROUND_TRUTH, qos(common.TOPIC_GROUND_TRUTH))
        self.pub_joints = self.create_publisher(JointState, common.TOPIC_ACTUATOR_STATE,
                                                qos(common.TOPIC_ACTUATOR_STATE))
        self.pub_diag = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.DIAGNOSTICS_QOS)
        self.pub_tf = self.create_publisher(TFMessage, common.TOPIC_TF, common.tf_qos(self.tf_every)) \
            if self.tf_every else None
        # as tf2's static broadcaster: once, now; transient local keeps it for whoever joins later
        self.pub_tf_static = self.create_publisher(TFMessage, common.TOPIC_TF_STATIC, common.TF_STATIC_QOS)
        self.pub_tf_static.publish(convert.tf_static_message(common.stamp_of_tick(0, self.plan.dt), self.frames))
        # the run's fault timeline (only a run with faults has the topic), each transition once, at its tick
        self.fault_events: dict[int, list] = {}
        for event in timeline(self.plan.run.faults, self.plan.dt, self.plan.n_ticks):
            self.fault_events.setdefault(event.tick, []).append(event)
        self.pub_faults = self.create_publisher(FaultEvent, common.TOPIC_FAULTS, qos(common.TOPIC_FAULTS)) \
            if self.plan.run.faults else None
        self.create_subscription(ActuatorCommand, common.TOPIC_COMMAND, self.on_command, qos(common.TOPIC_COMMAND))
        self.wall_start = time.perf_counter()
        # the watchdog measures the controller's silence from here: its last command, or in
        # lockstep the tick it was last asked (the plant's own time, a slow first step, is not the controller's)
        self.silent_since = time.perf_counter()
        self.answered = -1
        self.holding = False     # the watchdog is holding the last command
        self.started = False
        self.ready_since: float | None = None     # when the start-up conditions first held
        self.waiting_for = "the graph's first command"
        self.created = time.perf_counter()
        self.start_timer = self.create_timer(0.02, self.on_start_check)
        self.create_timer(0.05, self.on_watchdog)
        self.create_timer(1.0, self.report_bad_commands)
        if self.mode == "realtime":
            self.create_timer(1.0, self.report_timing)

    def on_start_check(self) -> None:
        """Tick 0 goes out once the graph is discovered: the IMU's readers (pilot and
        controller), the mocap on ground truth, a controller publishing commands and the
        nodes named in ``wait_for_nodes`` (a recorder that starts slower than the rest
        would otherwise join seconds late; transient-local QoS covers only whoever
        matches a little later)."""
        if time.perf_counter() - self.created < DISCOVERY_SETTLE_S:
            self.waiting_for = "discovery to settle"
            return
        other = self.other_publisher()
        if other and not other[0]:
            self.waiting_for = f"discovery to name the other publisher on {other[1]}"
            return
        if other:
            message = (f"refusing to start: {other[1]} already has a publisher, node {other[0]} (another graph on "
                       "the same names? give each run its own --namespace / namespace:=)")
            self.report(DiagnosticStatus.ERROR, message)
            self.get_logger().error(message)
            self.start_timer.cancel()
            common.flush(self.pub_diag)
            self.exit_code = 2
            self.finished = True
            return
        missing = common.missing_nodes(self, self.wait_for_nodes)
        if missing:
            self.waiting_for = "node " + ", ".join(missing)
            return
        if self.pub_imu.get_subscription_count() < 2 or self.pub_truth.get_subscription_count() < 1:
            self.waiting_for = "the pilot, controller and mocap"
            return
        if not self.find_controller():
            return
        # the rest of the graph is there: give discovery as long again to show another graph's
        # plant, whose answers lag when it is busy flying (seen on a loaded machine)
        if self.ready_since is None:
            self.ready_since = time.perf_counter()
        if time.perf_counter() - self.ready_since < DISCOVERY_SETTLE_S:
            self.waiting_for = "discovery to settle"
            return
        # /tf too: it is volatile, so a recorder matched late would miss its first transforms
        if not all(common.matched_everyone(self, pub) for pub in self.tick_publishers):
            self.waiting_for = "matching every subscriber"
            return
        self.start_timer.cancel()
        self.started = True
        self.wall_start = self.silent_since = time.perf_counter()
        self.get_logger().info(f"graph discovered: flying {self.plan.scenario.name} run "
                               f"{self.plan.run.metadata} for {self.plan.n_ticks} ticks ({self.mode}, "
                               f"controller {self.controller})")
        self.publish_tick()
        if self.pipelined:
            self.step(self.command)                 # tick 1 flies the held command
        if self.mode == "realtime":
            self.create_timer(TICK0_RESEND_S, self.resend_tick0)

    def _qualified(self, name: str) -> str:
        """A node name as /namespace/name: a plain name is in this node's namespace."""
        if not name or name.startswith("/"):
            return name
        return f"{self.get_namespace().rstrip('/')}/{name}"

    def command_writers(self) -> list[tuple[str, bytes]]:
        """(node, gid) of every publisher of the command topic, as discovery names them now."""
        topic = self.resolve_topic_name(common.TOPIC_COMMAND)
        return [(f"{i.node_namespace.rstrip('/')}/{i.node_name}", bytes(i.endpoint_gid))
                for i in self.get_publishers_info_by_topic(topic)]

    def find_controller(self) -> bool:
        """True once the controller's command writer is known: ``controller_node``, or the only
        node publishing commands. Two candidates and none configured: refuse to guess."""
        writers = [(n, g) for n, g in self.command_writers() if not n.split("/")[-1].startswith("_NODE_NAME_UNKNOWN")]
        nodes = sorted({n for n, _ in writers})
        if self.controller:
            ours = [g for n, g in writers if n == self.controller]
            if not ours:
                self.waiting_for = f"the controller {self.controller} (controller_node)"
                return False
        elif len(nodes) == 1:
            self.controller = nodes[0]
            ours = [g for n, g in writers if n == self.controller]
        elif not nodes:
            self.waiting_for = "a controller publishing actuator commands"
            return False
        else:
            raise common.ConfigError(self.get_name(), "controller_node", (
                f"several nodes publish actuator commands ({', '.join(nodes)}): name the controller with "
                "-p controller_node:=NAME"))
        self.controller_gids = set(ours)
        self.senders.update({g: n for n, g in writers})
        return True

    def sender(self, info: dict) -> str:
        """The node that published a message (its gid looked up once, then remembered)."""
        gid = bytes(info["publisher_gid"]["data"]) if info.get("publisher_gid") else b""
        if gid not in self.senders:
            self.senders.update({g: n for n, g in self.command_writers()})
            self.senders.setdefault(gid, f"an unknown node (gid {gid.hex()})")
        return self.senders[gid]

    @property
    def tick_publishers(self) -> list:
        """The publishers of the tick's messages (/tf: of every tf_every-th)."""
        return [pub for pub in (self.pub_clock, self.pub_imu, self.pub_truth, self.pub_joints, self.pub_tf)
                if pub is not None]

    def other_publisher(self) -> tuple[str, str] | None:
        """(node, topic) of another node publishing one of this plant's topics, if any (node ""
        while discovery has not named it yet): two lockstep graphs on the same names would each
        fly the other's ticks. Not /tf and /tf_static: every robot of a domain publishes there."""
        for pub in (self.pub_imu, self.pub_truth, self.pub_joints, self.pub_clock):
            infos = self.get_publishers_info_by_topic(pub.topic_name)
            if len(infos) < 2:                          # ours alone
                continue
            if any(i.node_name.startswith("_NODE_NAME_UNKNOWN") for i in infos):
                return "", pub.topic_name              # discovery has not named them yet: ask again
            # ours is among them, under the same name when the other graph's plant is a /plant too
            names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]
            names.remove(self.get_fully_qualified_name())
            return names[0], pub.topic_name
        return None

    def publish_tick(self) -> None:
        k = self.side.k
        stamp = common.stamp_of_tick(k, self.plan.dt)
        y, imu = self.side.outputs()
        for event in self.fault_events.pop(k, ()):          # popped: a tick sent again sends none again
            self.pub_faults.publish(convert.fault_message(event, stamp))
        if self.clock is not None:
            self.clock.report(k)
        messages = [] if self.clock is not None or k % self.clock_every else [(self.pub_clock, Clock(clock=stamp))]
        messages += [(self.pub_imu, convert.imu_message(imu, stamp, self.frames)),
                    (self.pub_truth, convert.ground_truth_message(y, stamp, self.frames)),
                    (self.pub_joints, convert.actuator_state_message(self.side.x, self.side.plant.state_names, stamp))]
        if self.pub_tf is not None and k % self.tf_every == 0:
            messages.append((self.pub_tf, convert.tf_message(y, stamp, self.frames)))
        for pub, msg in messages:
            pub.publish(msg)
        if self.mode == "realtime":
            self.published_ns[k] = time.time_ns()
            if k == 0:                           # sent again until the controller answers
                self.last_tick = messages
        if self.mode == "lockstep" and self.answered >= 0 and not self.holding:
            self.silent_since = time.perf_counter()

    def on_command(self, msg: ActuatorCommand, info: dict) -> None:
        held = next((gate for gate in self.gates if gate.holding), None)
        if held is not None:
            held.defer(lambda: self.on_command(msg, info))   # handled in order once the held step has run
            return
        gid = bytes(info["publisher_gid"]["data"]) if info.get("publisher_gid") else b""
        if self.started and gid not in self.controller_gids:
            name = self.sender(info)
            if name == self.controller:                # the controller's second writer, say
                self.controller_gids.add(gid)
            else:
                self.foreign[name] = self.foreign.get(name, 0) + 1   # reported once a second
                self.foreign_total += 1
                if self.mode == "lockstep":
                    return                             # only the controller flies a lockstep run
        values = (msg.dihedral, msg.frequency_left, msg.frequency_right)
        if not common.finite(*values):
            self.rejected += 1                   # reported once a second (report_bad_commands)
            if self.mode == "lockstep" and msg.tick == self.awaited:
                self.answered = msg.tick
                self.heard()
                self.step(self.command)          # hold the last valid command
            return
        if self.bounds.size and np.any((np.array(values) < self.bounds[:, 0]) | (np.array(values) > self.bounds[:, 1])):
            self.clipped += 1                    # the model clips it; reported once a second
        if self.mode == "realtime":
            arrived = int(info.get("received_timestamp") or time.time_ns())
            if self.answered < 0:                  # the schedule starts with the controller's first answer
                self.wall_start = time.perf_counter()
                self.schedule_ns = arrived
            if self.timeline.add(msg.tick, values, arrived) and 0 <= msg.tick < len(self.published_ns) \
                    and self.published_ns[msg.tick]:
                self.timing.command_latency((arrived - int(self.published_ns[msg.tick])) * 1e-6)
            self.answered = max(self.answered, msg.tick)
            self.heard()
            return
        if msg.tick != self.awaited:
            return                                 # a replay or duplicate of another tick
        if self.answered < 0:                      # the real-time factor excludes start-up
            self.wall_start = time.perf_counter() - self.plan.dt
        self.answered = msg.tick
        self.command = np.array(values)
        self.heard()
        self.step(self.command)

    @property
    def awaited(self) -> int:
        """The tick whose command the lockstep plant needs next."""
        return self.side.k - 1 if self.pipelined else self.side.k

    def heard(self) -> None:
        """The controller answered: the watchdog starts counting afresh."""
        self.silent_since = time.perf_counter()
        if self.holding:
            self.holding = False
            self.report(DiagnosticStatus.OK, f"actuator commands back at tick {self.side.k}")

    def step(self, command: np.ndarray) -> None:
        if any(gate.hold(self.side.k, lambda: self.step(command)) for gate in self.gates):
            return                              # stepped once the recorder / the clock allows it
        self.side.advance(command)
        if self.side.k >= self.plan.n_ticks:
            if self.clock is not None:
                self.clock.report(self.side.k)  # done: the clock no longer waits for this robot
            self.finish(0, "run complete")
        else:
            self.publish_tick()

    def due_in(self) -> float | None:
        """Real time: seconds until the next step is due (nodes/spin.py); None: no schedule yet."""
        if self.mode != "realtime" or self.finished or not self.started or self.answered < 0:
            return None
        due = self.schedule_ns + round((self.side.k + 1) * self.plan.dt * 1e9)
        return (due - time.time_ns()) * 1e-9

    def on_due(self) -> None:
        """Every step that is due, each one dt (a plant that ran late catches up, step by
        step), each flying the command its tick is due (engine/realtime.py)."""
        now = time.time_ns()
        dt_ns = self.plan.dt * 1e9
        while not self.finished:
            k = self.side.k
            due = self.schedule_ns + round((k + 1) * dt_ns)
            if now < due:
                break
            command, ticks_late = self.timeline.select(k, due)
            self.timing.step(ticks_late, (now - due) * 1e-9, self.plan.dt)
            self.step(command)

    def resend_tick0(self) -> None:
        """Real time, before the controller's first answer: tick 0 again, the same messages.
        A volatile reader can lose a writer's first sample (docs/architecture.md, QoS), and
        without tick 0 nobody answers; the nodes answer a repeated tick again."""
        if self.started and self.answered < 0 and not self.finished:
            for pub, msg in self.last_tick:
                pub.publish(msg)

    def on_watchdog(self) -> None:
        if self.finished:
            return
        if self.recorder is not None:
            self.recorder.release()              # a recorder that left the graph holds nobody back
        held = next((gate for gate in self.gates if gate.holding), None)
        if held is not None:
            # the controller has answered; the recorder or the other robots are late
            if held.waited() >= self.startup_timeout:
                message = f"waited {held.waited():.2f} s for {held.awaited()}"
                self.report(DiagnosticStatus.ERROR, message + ": ending the run")
                self.get_logger().error(message + ": ending the run")
                self.finish(3, "watchdog")
            return
        limit = self.startup_timeout if self.answered < 0 else self.timeout
        silent = time.perf_counter() - self.silent_since
        if silent < limit:
            return
        message = f"no actuator command for {silent:.2f} s at tick {self.side.k}"
        if not self.started:
            message += f" (still waiting for {self.waiting_for})"
        if self.action == "stop":
            self.report(DiagnosticStatus.ERROR, message + ": ending the run")
            self.get_logger().error(message + ": ending the run")
            self.finish(3, "watchdog")
        else:
            if not self.holding:
                self.holding = True
                self.report(DiagnosticStatus.WARN, message + ": holding the last command")
                self.get_logger().warning(message + ": holding the last command")
            if self.mode == "lockstep":
                self.step(self.command)          # one held tick per watchdog period

    def report_bad_commands(self) -> None:
        """One status a second with the bad commands since the last one (none: no report)."""
        rejected, clipped, tick = self.rejected - self.reported[0], self.clipped - self.reported[1], self.reported[2]
        foreign, self.foreign = self.foreign, {}
        if self.finished or not (rejected or clipped or foreign):
            return
        ticks = max(1, self.side.k - tick)
        parts = []
        if rejected or clipped:
            parts.append(f"bad actuator commands over the last {ticks} ticks: {rejected} non-finite (rejected, "
                         f"the last valid one held), {clipped} outside the actuator range (clipped)")
        if foreign:
            what = "refused" if self.mode == "lockstep" else "applied, but they are not the controller's"
            parts.append("actuator commands from " + ", ".join(f"{n} ({c})" for n, c in sorted(foreign.items()))
                         + f", not the controller {self.controller}: {what}")
        bad = rejected + clipped + sum(foreign.values())
        level = DiagnosticStatus.ERROR if bad / ticks > self.error_fraction else DiagnosticStatus.WARN
        self.report(level, "; ".join(parts), rejected_since_last=rejected, clipped_since_last=clipped,
                    foreign_since_last=sum(foreign.values()))
        self.reported = (self.rejected, self.clipped, self.side.k)

    def report_timing(self) -> None:
        """Real time, once a second while commands come late: how many since the last report
        (WARN; ERROR once the run has more than ``timing_violations_allowed``)."""
        late, steps = (self.timing.late_command_ticks - self.timing_reported[0],
                       self.timing.steps - self.timing_reported[1])
        self.timing_reported = (self.timing.late_command_ticks, self.timing.steps)
        if self.finished or not late:
            return
        level = DiagnosticStatus.ERROR if self.timing.violated(self.allowed_violations) else DiagnosticStatus.WARN
        message = (f"{late} of the last {steps} ticks flew a late command (this run: "
                   f"{self.timing.summary()})")
        self.report(level, message, late_commands_since_last=late, **self.timing.values())
        self.get_logger().warning(message, throttle_duration_sec=5.0)

    def finish(self, code: int, reason: str) -> None:
        self.report_bad_commands()
        wall = time.perf_counter() - self.wall_start
        sim = self.side.k * self.plan.dt
        timing = {}
        if self.mode == "realtime":
            timing = self.timing.values()
            if code == 0 and self.timing.violated(self.allowed_violations):
                code, reason = TIMING_VIOLATED, (f"timing contract broken: {self.timing.late_command_ticks} ticks "
                                                 f"flew a late command (allowed: {self.allowed_violations}); the "
                                                 "flight is not the lockstep one")
                self.get_logger().error(reason)
        self.report(DiagnosticStatus.OK if code == 0 else DiagnosticStatus.ERROR, reason,
                    real_time_factor=sim / wall if wall > 0 else math.inf, **timing)
        self.get_logger().info(f"{reason}: {self.side.k} ticks, {sim:.3f} s simulated in {wall:.3f} s "
                               f"(real-time factor {sim / wall:.2f}), {self.rejected} commands rejected, {self.clipped} clipped, "
                               f"{self.foreign_total} from other nodes than the controller"
                               + (f"; timing: {self.timing.summary()}" if self.mode == "realtime" else ""))
        common.flush(self.pub_diag, self.pub_tf_static, *self.tick_publishers)
        self.exit_code = code
        self.finished = True

    def report(self, level: int, message: str, **values: float) -> None:
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(), hardware_id="flapping_sil",
                                  message=message)
        fields = {"tick": self.side.k, "rejected_commands": self.rejected, "clipped_commands": self.clipped,
                  **values}
        status.values = [KeyValue(key=k, value=f"{v}") for k, v in fields.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = common.stamp_of_tick(self.side.k, self.plan.dt)
        self.pub_diag.publish(array)


def main() -> None:
    sys.exit(common.run_node(PlantNode))


if __name__ == "__main__":
    main()
