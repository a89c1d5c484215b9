"""autopilot: the Paparazzi-style pitch loop at 512 Hz (reference, PD, command filter,
attitude source: truth, mocap or on-board estimate) — the default controller.

For tick k it waits for the IMU sample, the pilot's set point, the mocap's tick report
(and, flying on truth, the ground truth), then publishes the actuator command and its
status. Gains and filter settings are parameters that can be changed while running
(``ros2 param set /autopilot pd.kd 0.05``); invalid values are refused with a reason and
accepted ones take effect at the next tick.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import UInt64MultiArray

from flapping_sil.config import check_value
from flapping_sil.engine.lockstep import AutopilotSide
from flapping_sil.models import plant as out
from flapping_sil.msg import ActuatorCommand, AutopilotStatus, PilotSetpoint
from flapping_sil.nodes import common, convert
from flapping_sil.sensors.mocap import MocapSample

TUNABLE_SECTIONS = ("reference", "pd", "command_filter")


class AutopilotNode(Node):
    message_driven = True      # spun by nodes/spin.py: its work comes with its messages

    def __init__(self) -> None:
        super().__init__("autopilot")
        self.plan = common.declare_flight(self)
        self.wait_for_nodes = common.declare_wait_for_nodes(self)   # the first command waits for them
        run = self.plan.run
        self.side = AutopilotSide(run, self.plan.settings)
        theta0 = float(run.initial_state[run.plant.state_names.index("theta")])
        self.truth_pitch = convert.PitchUnwrapper(theta0)
        self.mocap_pitch = convert.PitchUnwrapper(theta0)
        self.needs_truth = self.side.params.attitude_source == "truth"
        self.k = 0
        self.imu: dict[int, np.ndarray] = {}
        self.truth: dict[int, np.ndarray] = {}
        self.setpoints: dict[int, dict[str, float]] = {}
        self.mocap_totals: dict[int, int] = {}     # tick -> samples the mocap sent up to it
        self.mocap_consumed = 0
        self.mocap_samples: list[MocapSample] = []  # received, not yet handed to the loop
        self.skipped = 0                             # ticks whose inputs never came (real time)
        self.mocap_lost = 0                          # mocap samples announced but never received (real time)
        self.unsent = 0                              # ticks computed but not sent: a newer one waited (real time)
        self.last_answer: list = []                  # (publisher, message) of the last tick answered
        self.batched = False                         # steps once per wake-up (after_take), not per message
        self.finished = False
        self.exit_code = 0
        self._declare_tunables()
        def qos(topic: str):
            return common.topic_qos(topic, self.plan.mode)

        self.pub_cmd = self.create_publisher(ActuatorCommand, common.TOPIC_COMMAND, qos(common.TOPIC_COMMAND))
        self.pub_status = self.create_publisher(AutopilotStatus, common.TOPIC_STATUS, qos(common.TOPIC_STATUS))
        self.create_subscription(Imu, common.TOPIC_IMU, self.on_imu, qos(common.TOPIC_IMU))
        self.create_subscription(PilotSetpoint, common.TOPIC_SETPOINT, self.on_setpoint, qos(common.TOPIC_SETPOINT))
        self.create_subscription(Odometry, common.TOPIC_MOCAP, self.on_mocap, qos(common.TOPIC_MOCAP))
        self.create_subscription(UInt64MultiArray, common.TOPIC_MOCAP_TICK, self.on_mocap_tick,
                                 qos(common.TOPIC_MOCAP_TICK))
        if self.needs_truth:
            self.create_subscription(Odometry, common.TOPIC_GROUND_TRUTH, self.on_truth, qos(common.TOPIC_GROUND_TRUTH))
        # The first command waits until every known reader is matched (see try_step).
        self.start_timer = common.wall_timer(self, 0.02, self.try_step)

    # -- parameters ---------------------------------------------------------------
    def _declare_tunables(self) -> None:
        self.tunables = {}
        given: dict[str, float] = {}            # values from -p or a params file, not the scenario's
        for section in TUNABLE_SECTIONS:
            record = getattr(self.side.params, section)
            for f in dataclasses.fields(record):
                if f.type not in ("float", float):
                    continue
                name = f"{section}.{f.name}"
                value = self.declare_parameter(name, getattr(record, f.name), common.descriptor_for(f)).value
                self.tunables[name] = (section, f)
                if value != getattr(record, f.name):
                    given[name] = check_value(f, value, "parameter", name)
        if given:
            # a gain given at start-up (-p, a params file) flies from tick 0: the declared
            # values are the ones flown
            self._apply(given)
        self.add_on_set_parameters_callback(common.record_setter(self.tunables, self._apply))

    def _apply(self, values: dict) -> None:
        params = self.side.params
        for name, value in values.items():
            section, f = self.tunables[name]
            params = dataclasses.replace(params, **{section: dataclasses.replace(getattr(params, section),
                                                                                    **{f.name: value})})
        for section in TUNABLE_SECTIONS:
            validate = getattr(getattr(params, section), "validate", None)
            if validate is not None:
                validate("parameter", f"{section}.")
        params.validate("parameter", "")
        self.side.params = params
        self.side.p = params.as_array()
        self.get_logger().info(f"parameters updated: {values}")

    # -- inputs -------------------------------------------------------------------
    def on_imu(self, msg: Imu) -> None:
        k = common.tick_of_stamp(msg.header.stamp, self.plan.dt)
        if k >= self.k:
            self.imu[k] = convert.imu_vector(msg)
            self.inputs_arrived()
        elif k == self.k - 1 and self.last_answer:
            for pub, out in self.last_answer:        # the plant sent its tick again: so do we
                pub.publish(out)

    def on_truth(self, msg: Odometry) -> None:
        k = common.tick_of_stamp(msg.header.stamp, self.plan.dt)
        if k >= self.k:
            y = np.zeros(self.plan.run.plant.n_output)
            y[out.OUT_PITCH] = self.truth_pitch(msg.pose.pose.orientation)
            y[out.OUT_RATE_Q] = msg.twist.twist.angular.y
            self.truth[k] = y
            self.inputs_arrived()

    def on_setpoint(self, msg: PilotSetpoint) -> None:
        if msg.tick >= self.k:
            self.setpoints[msg.tick] = {"pitch_sp": msg.pitch, "dihedral_sp": msg.dihedral,
                                        "freq_sp": msg.frequency, "mode": float(msg.mode)}
            self.inputs_arrived()

    def on_mocap(self, msg: Odometry) -> None:
        pitch = self.mocap_pitch(msg.pose.pose.orientation)
        measurement = np.zeros(10)
        measurement[4] = pitch
        self.mocap_samples.append(MocapSample(-1, common.seconds(msg.header.stamp), 0.0, measurement))
        self.inputs_arrived()

    def on_mocap_tick(self, msg: UInt64MultiArray) -> None:
        tick, total = int(msg.data[0]), int(msg.data[1])
        if tick >= self.k:
            self.mocap_totals[tick] = total
            self.inputs_arrived()

    def inputs_arrived(self) -> None:
        """Step now, or, spun by nodes/spin.py, once everything queued is taken (after_take):
        behind in real time, every input of the backlog is in before the ticks are computed,
        so only the newest command goes out."""
        if not self.batched:
            self.try_step()

    def after_take(self) -> None:
        """nodes/spin.py, after each wake-up's messages: the ticks they completed."""
        self.batched = True
        self.try_step()

    def before_step(self, k: int) -> None:
        """Hook for a controller that adapts per tick (scheduled_pd's gain schedule)."""

    # -- the tick -------------------------------------------------------------------
    def try_step(self) -> None:
        if self.k == 0:
            if common.missing_nodes(self, self.wait_for_nodes) or not (
                    common.matched_everyone(self, self.pub_cmd) and common.matched_everyone(self, self.pub_status)):
                return
            self.start_timer.cancel()
        while not self.finished:
            if not self.ready(self.k) and not self.skip_to_ready():
                break
            k = self.k
            self.before_step(k)
            new = self.mocap_totals.pop(k) - self.mocap_consumed
            arrived, self.mocap_samples = self.mocap_samples[:new], self.mocap_samples[new:]
            self.mocap_consumed += new
            self.mocap_lost += new - len(arrived)        # real time only: the radio link dropped them
            y = self.truth.pop(k, None)
            sp = self.setpoints.pop(k)
            command, status = self.side.step(y if y is not None else np.zeros(self.plan.run.plant.n_output),
                                             self.imu.pop(k), arrived, sp)
            self.k = k + 1
            if self.plan.mode == "realtime" and self.k < self.plan.n_ticks and self.ready(self.k):
                # behind in real time: the numerics of every tick, the command of the newest only
                # (an older one would miss its step anyway, and publishing is what costs)
                self.unsent += 1
                continue
            stamp = common.stamp_of_tick(k, self.plan.dt)
            cmd = ActuatorCommand(tick=k, dihedral=float(command[0]), frequency_left=float(command[1]),
                                  frequency_right=float(command[2]))
            cmd.header.stamp = stamp
            self.pub_cmd.publish(cmd)
            st = AutopilotStatus(tick=k, pitch_setpoint=sp["pitch_sp"], pitch_ref=status["theta_ref"],
                                 rate_ref=status["q_ref"], accel_ref=status["a_ref"],
                                 pitch_measured=status["theta_meas"], rate_measured=status["q_meas"],
                                 command_raw=status["cmd_raw"], command_filtered=status["cmd_filtered"],
                                 saturated=bool(status["cmd_saturated"]),
                                 attitude_source=self.side.params.attitude_source)
            st.header.stamp = stamp
            self.pub_status.publish(st)
            self.last_answer = [(self.pub_cmd, cmd), (self.pub_status, st)]
            if self.k >= self.plan.n_ticks:
                if self.mocap_lost:
                    self.get_logger().warning(f"{self.mocap_lost} mocap samples never arrived (best effort in real time)")
                if self.unsent:
                    self.get_logger().warning(f"behind in real time: {self.unsent} ticks computed but their "
                                              "commands not sent (a newer tick was waiting)")
                common.flush(self.pub_cmd, self.pub_status)
                self.finished = True

    def skip_to_ready(self) -> bool:
        """Real time can outrun this node: once a later tick has all its inputs while the
        current one lacks some (lost from the queue), go on with the later one, as a late
        autopilot loop would. Never happens in lockstep (the plant waits for each tick)."""
        later = next((j for j in sorted(self.imu) if j > self.k and self.ready(j)), None)
        if later is None:
            return False
        for inputs in (self.imu, self.truth, self.setpoints, self.mocap_totals):
            for j in [j for j in inputs if j < later]:
                del inputs[j]
        self.skipped += later - self.k
        self.get_logger().warning(f"inputs of ticks {self.k}..{later - 1} never arrived: going on at "
                                  f"tick {later} ({self.skipped} skipped so far)", throttle_duration_sec=1.0)
        self.k = later
        return True

    def ready(self, k: int) -> bool:
        """All of tick k's inputs are in. In real time the mocap samples come best effort
        (topics.TOPIC_QOS): the tick goes on with those that arrived, the rest are lost."""
        if not (k in self.imu and k in self.setpoints and (not self.needs_truth or k in self.truth)
                and k in self.mocap_totals):
            return False
        return (self.plan.mode == "realtime"
                or self.mocap_consumed + len(self.mocap_samples) >= self.mocap_totals[k])


def main() -> None:
    sys.exit(common.run_node(AutopilotNode))


if __name__ == "__main__":
    main()
