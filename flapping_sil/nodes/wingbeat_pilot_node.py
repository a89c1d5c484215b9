"""pilot (a wingbeat-resolved robot): plays the scenario's set points, one per wingbeat.

Sends each wingbeat's set point on ``pilot/velocity_setpoint`` (geometry_msgs/TwistStamped:
the commanded flight velocity in ``odom``, m/s; angular zero, no yaw command), in order:
the k-th message is wingbeat k's, stamped with the section time it was sent at. The
schedule is by wingbeat, so it runs one wingbeat ahead: wingbeat 0's once a controller
reads them, wingbeat k+1's when the state at the start of wingbeat k comes on
``section_state`` (the controller then has it before it needs it: the pilot is off the
plant-controller loop). The four-bar robot's set point is hover; the RoboBee's are its
scenario's ``set_point`` or ``set_points`` (flapping_sil.robots.robobee). Swap it for your
own pilot: the contract is those two topics (docs/messages.md); a pilot may as well
answer each section as it comes.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from flapping_sil import topics
from flapping_sil.nodes import common, convert
from flapping_sil.topics import Frames


class WingbeatPilotNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("pilot")
        self.run = common.declare_wingbeat_run(self, "its set points")
        self.frames = Frames.of(self.get_namespace())
        self.k = 0
        self.finished = False
        self.exit_code = 0
        qos = common.LOCKSTEP_QOS
        self.pub = self.create_publisher(TwistStamped, topics.relative(topics.TOPIC_VELOCITY_SETPOINT), qos)

        # Wingbeat 0's set point, and the sections (with them the plant's start, which waits
        # for this reader), only once a controller reads our set points: a late match would
        # hold the first wingbeat for as long as discovery takes to announce the two (seconds).
        def subscribe_when_matched() -> None:
            if self.pub.get_subscription_count() >= 1 and common.matched_everyone(self, self.pub):
                timer.cancel()
                self.send(common.stamp_of_time(0.0))
                self.create_subscription(Odometry, topics.relative(topics.TOPIC_SECTION_STATE), self.on_section, qos)

        timer = common.wall_timer(self, 0.02, subscribe_when_matched)

    def on_section(self, msg: Odometry) -> None:
        if not self.finished:
            self.send(msg.header.stamp)          # the next wingbeat's, at the start of this one

    def send(self, stamp) -> None:
        self.pub.publish(convert.velocity_setpoint_message(self.run.set_point_at(self.k), stamp, self.frames))
        self.k += 1
        if self.k >= self.run.wingbeats:
            # done with the last wingbeat's set point, before the last sections come: a
            # reader that leaves before acknowledging a sample holds its writer's flush (seconds)
            common.flush(self.pub)
            self.finished = True


def main() -> None:
    sys.exit(common.run_node(WingbeatPilotNode))


if __name__ == "__main__":
    main()
