"""controller (a wingbeat-resolved robot): the once-per-wingbeat regulator of the scenario's
robot (the four-bar's discrete LQR, Vejdani et al. §5.2; the RoboBee's trim map with its
nonzero-set-point regulator, Clawson et al. 2020 §V).

Takes the state at each wingbeat's start on ``section_state`` and the pilot's set point for
it on ``pilot/velocity_setpoint`` (the commanded flight velocity; the k-th of each is
wingbeat k's: both come in order, reliably), and answers on ``actuator_controls`` (flapping_sil/ActuatorControls: the
robot's inputs by name, tick = the wingbeat, stamped with the section's time). The gains
are the scenario's design (the RoboBee's: one per commanded velocity, designed ahead for
the scenario's set points and when first commanded for any other), or a saved one
(``gains_file``: the .npz of ``flapping-sil fourbar-hover``, or a RoboBee RegulatorGains
file, which flies its own set point only). A section state that is not finite, or a set
point the robot cannot fly, is answered with the last command (the trim's at the start)
and a warning. Swap this node for your own controller: the contract is those three
topics (docs/messages.md).
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from flapping_sil import topics
from flapping_sil.config import ConfigError
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common, convert
from flapping_sil.topics import Frames


class WingbeatControllerNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("controller")
        self.run = common.declare_wingbeat_run(self, "its design")
        self.declare_parameter("gains_file", "", ParameterDescriptor(
            description="a saved design (.npz) instead of the scenario's", read_only=True))
        gains_file = self.get_parameter("gains_file").value
        try:
            self.controller = self.run.make_controller(gains_file or None)
        except (OSError, ValueError, TypeError) as exc:
            raise ConfigError(self.get_name(), "gains_file", f"cannot load {gains_file}: {exc}") from None
        # one answer from a throw-away copy: a cold numba cache compiles the regulator now,
        # not in the first wingbeat, where the graph would wait for it
        self.run.make_controller(gains_file or None).step(self.run.body(self.run.make_plant().x),
                                                          self.run.set_point_at(0))
        self.frames = Frames.of(self.get_namespace())
        self.k = 0
        self.bad = 0
        self.last = self.run.trim_command.copy()       # answered when a wingbeat cannot be computed
        self.sections: list[Odometry] = []             # in order, until their set point comes
        self.set_points: list[TwistStamped] = []       # in order, until their section comes
        self.finished = False
        self.exit_code = 0
        qos = common.LOCKSTEP_QOS
        self.pub = self.create_publisher(ActuatorControls, topics.relative(topics.TOPIC_ACTUATOR_CONTROLS), qos)
        self.create_subscription(Odometry, topics.relative(topics.TOPIC_SECTION_STATE), self.on_section, qos)
        self.create_subscription(TwistStamped, topics.relative(topics.TOPIC_VELOCITY_SETPOINT), self.on_set_point,
                                 qos)

    def on_section(self, msg: Odometry) -> None:
        if self.finished:
            return
        self.sections.append(msg)
        self.answer()

    def on_set_point(self, msg: TwistStamped) -> None:
        if not self.finished:
            self.set_points.append(msg)
            self.answer()

    def answer(self) -> None:
        """Every wingbeat whose section and set point are both in."""
        while self.sections and self.set_points and not self.finished:
            section, set_point = self.sections.pop(0), self.set_points.pop(0)
            try:
                u = self.controller.step(convert.body_state(section), convert.velocity_setpoint(set_point, self.frames))
            except ValueError as exc:
                self.bad += 1
                self.get_logger().warning(f"wingbeat {self.k}: {exc}; answering with the last command")
                u = self.last
            self.last = np.asarray(u, dtype=float).copy()
            out = ActuatorControls(tick=self.k, controls=[float(v) for v in u], names=list(self.run.input_names))
            out.header.stamp = section.header.stamp
            out.header.frame_id = section.child_frame_id
            self.pub.publish(out)
            self.k += 1
            if self.k >= self.run.wingbeats:
                # done with the last command, not at the state after it: a reader that leaves
                # before acknowledging a sample holds its writer's flush (seconds)
                common.flush(self.pub)
                self.finished = True
                return


def main() -> None:
    sys.exit(common.run_node(WingbeatControllerNode))


if __name__ == "__main__":
    main()
