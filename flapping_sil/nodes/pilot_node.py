"""pilot: plays the scenario's set-point profile, one set point per tick.

Segments that end on an event (the flip's recapture at an integrated pitch) integrate
the gyro from /imu, as the pilot's switch on the real robot follows the on-board
attitude. Ends after the scenario's last tick.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import Imu

from flapping_sil.engine.lockstep import PilotSide
from flapping_sil.msg import PilotSetpoint
from flapping_sil.nodes import common


class PilotNode(Node):
    message_driven = True      # spun by nodes/spin.py: its work comes with its messages

    def __init__(self) -> None:
        super().__init__("pilot")
        self.plan = common.declare_flight(self)
        run = self.plan.run
        self.side = PilotSide(run, self.plan.settings, float(run.initial_state[run.plant.state_names.index("theta")]))
        self.next_tick = 0
        self.last: PilotSetpoint | None = None      # the last answer, for a repeated tick
        self.finished = False
        self.exit_code = 0
        mode = self.plan.mode
        self.pub = self.create_publisher(PilotSetpoint, common.TOPIC_SETPOINT,
                                         common.topic_qos(common.TOPIC_SETPOINT, mode))
        # the IMU (and with it tick 0) only once our writer reaches a recorder we wait for
        common.when_ready(self, common.declare_wait_for_nodes(self), [self.pub],
                          lambda: self.create_subscription(Imu, common.TOPIC_IMU, self.on_imu,
                                                           common.topic_qos(common.TOPIC_IMU, mode)))

    def on_imu(self, msg: Imu) -> None:
        k = common.tick_of_stamp(msg.header.stamp, self.plan.dt)
        if k == self.next_tick - 1 and self.last is not None:
            self.pub.publish(self.last)         # the plant sent its tick again (real time, start): so do we
            return
        if k < self.next_tick or (k > self.next_tick and self.plan.mode == "lockstep"):
            return                  # had it; in lockstep nothing is skipped (in real time a late tick may be)
        sp = self.side.setpoint(k, msg.angular_velocity.y)
        out = PilotSetpoint(tick=k, mode=int(sp["mode"]), pitch=sp["pitch_sp"], dihedral=sp["dihedral_sp"],
                            frequency=sp["freq_sp"])
        out.header.stamp = msg.header.stamp
        self.pub.publish(out)
        self.last = out
        self.next_tick = k + 1
        if self.next_tick >= self.plan.n_ticks:
            common.flush(self.pub)
            self.finished = True


def main() -> None:
    sys.exit(common.run_node(PilotNode))


if __name__ == "__main__":
    main()
