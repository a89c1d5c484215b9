"""mocap (a wingbeat-resolved robot): motion capture of the flight from its ground truth.

Feeds every ``ground_truth`` sample (the 6-DOF body state the plant sends at each IMU
sample) to the scenario's motion capture (flapping_sil.sensors.mocap: fixed exposure
rate, latency, noise, dropouts; the scenario's ``mocap`` section, by default the robot's
own system) and publishes each sample that has arrived on ``mocap/odometry``
(nav_msgs/Odometry in ``mocap``, pose only, stamped at its exposure time), as the
Nimble's mocap node does. Ends after the flight's last ground-truth sample. The shipped
controllers fly on the section's state (the paper's regulators); a controller of your own
may fly on this instead.
"""

from __future__ import annotations

import sys

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node

from flapping_sil import topics
from flapping_sil.engine.wingbeat_run import mocap_pose
from flapping_sil.nodes import common, convert
from flapping_sil.sensors.mocap import MocapStream
from flapping_sil.topics import Frames


class WingbeatMocapNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("mocap")
        self.run = common.declare_wingbeat_run(self, "its motion capture")
        self.stream = MocapStream(self.run.mocap, np.random.default_rng(self.run.mocap_seed))
        # a throw-away stream through a few exposures: a cold numba cache compiles the
        # measurement now, not while the graph waits
        warm = MocapStream(self.run.mocap, np.random.default_rng(0))
        pose = mocap_pose(self.run.body(self.run.make_plant().x))
        for t in (0.0, 0.5 / self.run.mocap.rate_hz, 2.5 / self.run.mocap.rate_hz):
            warm.push(t, pose)
        self.frames = Frames.of(self.get_namespace())
        self.expected = 1 + self.run.wingbeats * self.run.samples_per_wingbeat   # the start, then every sample
        self.received = 0
        self.finished = False
        self.exit_code = 0
        qos = common.LOCKSTEP_QOS
        self.pub = self.create_publisher(Odometry, topics.relative(topics.TOPIC_MOCAP), qos)
        # ground truth (and with it the plant's start, which waits for this reader) only once
        # our writer reaches a recorder we wait for
        common.when_ready(self, common.declare_wait_for_nodes(self), [self.pub],
                          lambda: self.create_subscription(Odometry, topics.relative(topics.TOPIC_GROUND_TRUTH),
                                                           self.on_truth, qos))

    def on_truth(self, msg: Odometry) -> None:
        if self.finished:
            return
        for sample in self.stream.push(common.seconds(msg.header.stamp), mocap_pose(convert.body_state(msg))):
            self.pub.publish(convert.mocap_message(sample, common.stamp_of_time(sample.exposure_time),
                                                   self.run.mocap, self.frames))
        self.received += 1
        if self.received >= self.expected:
            common.flush(self.pub)
            self.finished = True


def main() -> None:
    sys.exit(common.run_node(WingbeatMocapNode))


if __name__ == "__main__":
    main()
