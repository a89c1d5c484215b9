"""mocap: motion capture from ground truth — OptiTrack-like rate, latency, noise, dropouts.

Each sample is published on /mocap/odometry stamped at its exposure time, at the first
tick at or after its arrival (exposure + latency). In lockstep, /mocap/tick then says
"tick k done, N samples published so far", so the autopilot knows when it has all of
them even when a dropout sent nothing.
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import UInt64MultiArray

from flapping_sil.engine.batch import run_seeds
from flapping_sil.engine.faults import mocap_table
from flapping_sil.nodes import common, convert
from flapping_sil.sensors.mocap import MocapStream
from flapping_sil.topics import Frames


class MocapNode(Node):
    message_driven = True      # spun by nodes/spin.py: its work comes with its messages

    def __init__(self) -> None:
        super().__init__("mocap")
        self.plan = common.declare_flight(self)
        _, rng = run_seeds(self.plan.run.seed)
        self.params = self.plan.run.mocap
        self.frames = Frames.of(self.get_namespace())      # the pose of this robot's base_link
        self.stream = MocapStream(self.params, rng, mocap_table(self.plan.run.faults))   # the scenario's mocap faults
        theta0 = float(self.plan.run.initial_state[self.plan.run.plant.state_names.index("theta")])
        self.pitch = convert.PitchUnwrapper(theta0)
        self.next_tick = 0
        self.sent = 0
        self.last: UInt64MultiArray | None = None   # the last tick's count, for a repeated tick
        self.finished = False
        self.exit_code = 0
        mode = self.plan.mode
        self.pub = self.create_publisher(Odometry, common.TOPIC_MOCAP, common.topic_qos(common.TOPIC_MOCAP, mode))
        self.pub_tick = self.create_publisher(UInt64MultiArray, common.TOPIC_MOCAP_TICK,
                                              common.topic_qos(common.TOPIC_MOCAP_TICK, mode))
        # ground truth (and with it tick 0) only once our writers reach a recorder we wait for
        common.when_ready(self, common.declare_wait_for_nodes(self),
                          [self.pub, self.pub_tick],
                          lambda: self.create_subscription(Odometry, common.TOPIC_GROUND_TRUTH, self.on_truth,
                                                           common.topic_qos(common.TOPIC_GROUND_TRUTH, mode)))

    def on_truth(self, msg: Odometry) -> None:
        k = common.tick_of_stamp(msg.header.stamp, self.plan.dt)
        if k == self.next_tick - 1 and self.last is not None:
            # the plant sent its tick again (real time, start): so do we, the count only (a
            # sample sent twice would be counted twice; a lost one is lost, as in real time)
            self.pub_tick.publish(self.last)
            return
        if k < self.next_tick or (k > self.next_tick and self.plan.mode == "lockstep"):
            return                  # had it; in lockstep nothing is skipped (in real time a late tick may be)
        pose = convert.pose_vector(msg, self.pitch(msg.pose.pose.orientation))
        for sample in self.stream.push(k * self.plan.dt, pose):
            stamp = common.stamp_of_time(sample.exposure_time)
            self.pub.publish(convert.mocap_message(sample, stamp, self.params, self.frames))
            self.sent += 1
        self.last = UInt64MultiArray(data=[k, self.sent])
        self.pub_tick.publish(self.last)
        self.next_tick = k + 1
        if self.next_tick >= self.plan.n_ticks:
            common.flush(self.pub, self.pub_tick)
            self.finished = True


def main() -> None:
    sys.exit(common.run_node(MocapNode))


if __name__ == "__main__":
    main()
