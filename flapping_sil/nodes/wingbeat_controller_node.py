"""controller (a wingbeat-resolved robot): the once-per-wingbeat regulator of the scenario's
robot (the four-bar's discrete LQR, Vejdani et al. §5.2; the RoboBee's nonzero-set-point
regulator, Clawson et al. 2020 §V).

Takes the state at each wingbeat's start on ``section_state`` and answers it on
``actuator_controls`` (flapping_sil/ActuatorControls: the robot's inputs by name, tick =
the wingbeat, stamped with the section's time). The gains are the scenario's design, or a
saved one (``gains_file``: the .npz of ``flapping-sil fourbar-hover``, or a RoboBee
RegulatorGains file). A section state that is not finite is answered with the trim's
command and a warning. Swap this node for your own controller: the contract is those two
topics (docs/messages.md).
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from flapping_sil import topics
from flapping_sil.config import ConfigError
from flapping_sil.engine.wingbeat_run import load_wingbeat_run
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common, convert


class WingbeatControllerNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("controller")
        self.declare_parameter("scenario", "", ParameterDescriptor(
            description="scenario YAML of a wingbeat-resolved robot: its set point and design (every node of the "
                        "graph gets the same)", read_only=True))
        self.declare_parameter("gains_file", "", ParameterDescriptor(
            description="a saved design (.npz) instead of the scenario's", read_only=True))
        path = self.get_parameter("scenario").value
        if not path:
            raise ConfigError(self.get_name(), "scenario", "parameter not set: -p scenario:=path/to/scenario.yaml")
        self.run = load_wingbeat_run(path)
        gains_file = self.get_parameter("gains_file").value
        try:
            self.controller = self.run.make_controller(gains_file or None)
        except (OSError, ValueError, TypeError) as exc:
            raise ConfigError(self.get_name(), "gains_file", f"cannot load {gains_file}: {exc}") from None
        self.k = 0
        self.bad = 0
        self.finished = False
        self.exit_code = 0
        qos = common.LOCKSTEP_QOS
        self.pub = self.create_publisher(ActuatorControls, topics.relative(topics.TOPIC_ACTUATOR_CONTROLS), qos)
        self.create_subscription(Odometry, topics.relative(topics.TOPIC_SECTION_STATE), self.on_section, qos)

    def on_section(self, msg: Odometry) -> None:
        if self.finished:
            return
        if self.k >= self.run.wingbeats:        # the state after the last wingbeat: done
            common.flush(self.pub)
            self.finished = True
            return
        try:
            u = self.controller.step(convert.body_state(msg))
        except ValueError as exc:
            self.bad += 1
            self.get_logger().warning(f"wingbeat {self.k}: {exc}; answering with the trim's command")
            u = self.run.trim_command.copy()
        out = ActuatorControls(tick=self.k, controls=[float(v) for v in u], names=list(self.run.input_names))
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.child_frame_id
        self.pub.publish(out)
        self.k += 1


def main() -> None:
    sys.exit(common.run_node(WingbeatControllerNode))


if __name__ == "__main__":
    main()
