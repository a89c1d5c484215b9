"""plant (a wingbeat-resolved robot: the four-bar robot, the RoboBee): dynamics and IMU;
owns sim time.

Lockstep, one exchange per wingbeat (Vejdani et al. §5.2, Clawson et al. 2020 §V: the
controller acts once per wingbeat): publish the state at the start of wingbeat k on
``section_state`` (nav_msgs/Odometry, stamped at the section's sim time), wait for the
controller's ``actuator_controls`` with tick k (flapping_sil/ActuatorControls, the robot's
inputs by name), fly the wingbeat, publish the next section and then ``imu``
(sensor_msgs/Imu) and ``ground_truth`` (nav_msgs/Odometry, the 6-DOF state) at every IMU
sample through the wingbeat flown (the controller works on the section meanwhile);
``/clock`` and ``/tf`` (odom → base_link) at every section (the controller's rate: /clock
only moves the nodes' sim-time clocks, and each message costs every use_sim_time node a
delivery), ``/tf_static`` once. A command the robot cannot fly (non-finite, out of its
domain, the wrong length or names) is refused with a warning and the last valid one flown
again (the trim's at the start); no command within ``watchdog_timeout_s`` ends the run
(exit code 3). A recorder on ``recorder/progress`` holds the plant back, as for the
Nimble's plant (nodes/step_gate.py). The robot comes from the scenario
(flapping_sil.engine.wingbeat_run).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu
from tf2_msgs.msg import TFMessage

from flapping_sil import topics
from flapping_sil.config import ConfigError
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common, convert
from flapping_sil.nodes.step_gate import RecorderGate
from flapping_sil.topics import Frames

#: Exit code of a run whose controller fell silent.
WATCHDOG_EXPIRED = 3
#: How long the plant waits for its readers before it says what it waits for [s].
START_REPORT_S = 5.0
#: Wingbeats the plant may run ahead of what a recorder has received.
RECORDER_LAG_WINGBEATS = 4


class SectionRecorderGate(RecorderGate):
    """The recorder's back-pressure by wingbeats: the flight of wingbeat k waits until the
    recorder has every per-sample topic up to the start of wingbeat k + 1 − lag."""

    def __init__(self, node: Node, lag: int = RECORDER_LAG_WINGBEATS) -> None:
        super().__init__(node, 1.0, lag)
        self.section_ns: list[int] = [0]

    def due_ns(self, k: int) -> int | None:
        due = k + 1 - self.lag
        return None if due < 0 else self.section_ns[due]


def read_only(description: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=True)


class WingbeatPlantNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("plant")
        self.declare_parameter("mode", "lockstep", read_only("lockstep only: the plant waits for each wingbeat's command"))
        self.declare_parameter("watchdog_timeout_s", 10.0, ParameterDescriptor(
            description="end the run (exit code 3) when no command came for this long [s, wall clock]",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)]))
        self.add_on_set_parameters_callback(self._on_set)
        wanted = common.declare_wait_for_nodes(self)
        if self.get_parameter("mode").value != "lockstep":
            raise ConfigError(self.get_name(), "mode", "the wingbeat graph runs in lockstep only")
        # the plant owns /clock: it stays on wall time (its watchdog measures real silence)
        self.run = common.declare_wingbeat_run(self, "the robot, its start and its IMU", sim_time=False)
        self.side = self.run.make_plant()
        # one wingbeat on a throw-away copy: a cold numba cache (a fresh install) compiles
        # now, not in the first wingbeat, where the graph would wait and the run's timing count it
        self.run.make_plant().fly(self.run.trim_command.copy())
        self.timeout = float(self.get_parameter("watchdog_timeout_s").value)
        self.frames = Frames.of(self.get_namespace())
        self.held = self.run.trim_command.copy()          # flown when a command is refused
        self.refused = 0
        self.finished = False
        self.exit_code = 0
        qos = common.LOCKSTEP_QOS
        self.pub_clock = self.create_publisher(Clock, topics.TOPIC_CLOCK, common.CLOCK_QOS)
        self.pub_imu = self.create_publisher(Imu, topics.relative(topics.TOPIC_IMU), qos)
        self.pub_truth = self.create_publisher(Odometry, topics.relative(topics.TOPIC_GROUND_TRUTH), qos)
        self.pub_section = self.create_publisher(Odometry, topics.relative(topics.TOPIC_SECTION_STATE), qos)
        # REP-105 on TF: odom -> base_link at every section, the static frames once
        self.pub_tf = self.create_publisher(TFMessage, topics.TOPIC_TF, common.TF_QOS)
        self.pub_tf_static = self.create_publisher(TFMessage, topics.TOPIC_TF_STATIC, common.TF_STATIC_QOS)
        self.pub_tf_static.publish(convert.tf_static_message(common.stamp_of_time(0.0), self.frames))
        self.sub = self.create_subscription(ActuatorControls, topics.relative(topics.TOPIC_ACTUATOR_CONTROLS),
                                            self.on_controls, qos)
        self.gate = SectionRecorderGate(self)
        self.started = False
        self.waiting_since = time.monotonic()
        common.wall_timer(self, 0.2, self.check_watchdog)
        publishers = [self.pub_clock, self.pub_imu, self.pub_truth, self.pub_section, self.pub_tf]
        common.when_ready(self, wanted, publishers, lambda: self._start_when_controller_matches(bool(wanted)))

    def _on_set(self, params: list) -> SetParametersResult:
        return common.set_watchdog_timeout(self, params)

    # -- start ---------------------------------------------------------------------------
    def _start_when_controller_matches(self, recording: bool) -> None:
        """Section 0 goes out once a pilot and a controller read the sections, a mocap the
        ground truth, and a controller writes commands (and a recorder, if one is awaited, reads the commands too), so none
        is lost."""
        def ready() -> bool:
            return (self.pub_section.get_subscription_count() >= need and self.sub.get_publisher_count() >= 1
                    and self.pub_truth.get_subscription_count() >= need - 1       # the mocap (and the recorder)
                    and (not recording or len(self.get_subscriptions_info_by_topic(self.sub.topic_name)) >= 2))

        def check() -> None:
            if ready():
                timer.cancel()
                self.started = True
                self.waiting_since = self.started_at = time.monotonic()
                self.publish_section()
            elif not said and time.monotonic() - asked > START_REPORT_S:
                said.append(True)
                self.get_logger().info(
                    f"waiting for the graph: {self.pub_section.get_subscription_count()} of {need} readers of "
                    f"{self.pub_section.topic_name} (a pilot, a controller{', the recorder' if recording else ''}), "
                    f"{self.pub_truth.get_subscription_count()} of {need - 1} of {self.pub_truth.topic_name} (the "
                    f"mocap{', the recorder' if recording else ''}), {self.sub.get_publisher_count()} writer of "
                    f"{self.sub.topic_name}")

        need = 3 if recording else 2
        said: list[bool] = []
        asked = time.monotonic()
        timer = common.wall_timer(self, 0.02, check)

    # -- the exchange --------------------------------------------------------------------
    def publish_section(self) -> None:
        stamp = common.stamp_of_time(self.side.time)
        self.pub_clock.publish(Clock(clock=stamp))
        if self.side.k == 0:
            self.pub_truth.publish(convert.body_state_message(self.run.body(self.side.x), stamp, self.frames))
        body = self.run.body(self.side.x)
        self.pub_tf.publish(convert.body_tf_message(body, stamp, self.frames))
        self.pub_section.publish(convert.body_state_message(body, stamp, self.frames))

    def on_controls(self, msg: ActuatorControls) -> None:
        if not self.started or self.finished:
            return
        k = self.side.k
        if msg.tick != k:
            return                              # a repeat or one we had: lockstep keys by wingbeat
        u = self._checked(msg)
        if self.gate.hold(k, lambda: self.fly(u)):
            return
        self.fly(u)

    def _checked(self, msg: ActuatorControls) -> np.ndarray:
        problem = None
        if list(msg.names) != list(self.run.input_names):
            problem = f"names {list(msg.names)} are not {list(self.run.input_names)}"
        else:
            try:
                return self.run.check_command(np.array(msg.controls, dtype=float)).copy()
            except ValueError as exc:
                problem = str(exc)
        self.refused += 1
        self.get_logger().warning(f"wingbeat {msg.tick}: command refused ({problem}); flying the last valid "
                                  f"one again ({self.refused} refused so far)")
        return self.held.copy()

    def fly(self, u: np.ndarray) -> None:
        self.held = u
        samples = self.side.fly(u)
        self.gate.section_ns.append(tick_ns_of(self.side.time))
        self.waiting_since = time.monotonic()
        # the section first: the controller works on it while the samples go out
        self.publish_section()
        for t, x, imu in zip(samples.time, samples.states, samples.imu):
            stamp = common.stamp_of_time(float(t))
            self.pub_imu.publish(convert.imu_message(imu, stamp, self.frames))
            self.pub_truth.publish(convert.body_state_message(self.run.body(x), stamp, self.frames))
        if self.side.k >= self.run.wingbeats:
            wall = time.monotonic() - self.started_at
            common.flush(self.pub_clock, self.pub_imu, self.pub_truth, self.pub_section, self.pub_tf, self.pub_tf_static)
            self.get_logger().info(f"flew {self.side.k} wingbeats ({self.side.time:.4f} s of sim time in {wall:.3f} s, "
                                   f"real-time factor {self.side.time / wall:.2f}); {self.refused} commands refused")
            self.finished = True

    def check_watchdog(self) -> None:
        if self.finished:
            return
        if self.gate.holding:
            self.gate.release()
            self.waiting_since = time.monotonic()
            return
        if self.started and time.monotonic() - self.waiting_since > self.timeout:
            self.get_logger().error(f"no command for wingbeat {self.side.k} within {self.timeout:g} s: "
                                    "the controller is silent; ending the run")
            self.exit_code = WATCHDOG_EXPIRED
            self.finished = True


def tick_ns_of(t: float) -> int:
    """A sim time [s] in nanoseconds, rounded as its stamp is."""
    return round(t * 1e9)


def main() -> None:
    sys.exit(common.run_node(WingbeatPlantNode))


if __name__ == "__main__":
    main()
