"""controller (four-bar robot): the once-per-wingbeat discrete LQR (Vejdani et al. §5.2).

Takes the state at each wingbeat's start on ``section_state`` and answers it on
``actuator_controls`` (flapping_sil/ActuatorControls: the six durations, tick = the
wingbeat, stamped with the section's time). The gains are the scenario's design
(flapping_sil.analysis.fourbar_control), or a saved design (``gains_file``, from
``flapping-sil fourbar-hover``). A section state that is not finite is answered with the
trim's durations and a warning. Swap this node for your own controller: the contract is
those two topics (docs/messages.md).
"""

from __future__ import annotations

import sys

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from flapping_sil import topics
from flapping_sil.autopilot.fourbar_regulator import FourBarGains, OncePerWingbeatRegulator, section_coordinates
from flapping_sil.config import ConfigError
from flapping_sil.engine.fourbar_scenario import load_fourbar_run
from flapping_sil.models import fourbar as fb
from flapping_sil.msg import ActuatorControls
from flapping_sil.nodes import common, convert


class FourBarControllerNode(Node):
    message_driven = True

    def __init__(self) -> None:
        super().__init__("controller")
        self.declare_parameter("scenario", "", ParameterDescriptor(
            description="four-bar scenario YAML: its limit cycle and design (every node of the graph gets the same)",
            read_only=True))
        self.declare_parameter("gains_file", "", ParameterDescriptor(
            description="a saved design (.npz from flapping-sil fourbar-hover) instead of the scenario's", read_only=True))
        path = self.get_parameter("scenario").value
        if not path:
            raise ConfigError(self.get_name(), "scenario", "parameter not set: -p scenario:=path/to/fourbar_scenario.yaml")
        run = load_fourbar_run(path)
        gains_file = self.get_parameter("gains_file").value
        try:
            self.gains = FourBarGains.load(gains_file) if gains_file else run.design.gains
        except (OSError, ValueError) as exc:
            raise ConfigError(self.get_name(), "gains_file", f"cannot load {gains_file}: {exc}") from None
        self.regulator = OncePerWingbeatRegulator(self.gains)
        self.wingbeats = run.wingbeats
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
        if self.k >= self.wingbeats:            # the state after the last wingbeat: done
            common.flush(self.pub)
            self.finished = True
            return
        x = np.zeros(fb.N_STATE)
        x[:13] = convert.body_state(msg)
        try:
            u = self.regulator.step(section_coordinates(x, self.gains.attitude_star))
        except ValueError as exc:
            self.bad += 1
            self.get_logger().warning(f"wingbeat {self.k}: {exc}; answering with the trim's durations")
            u = self.gains.u_star.copy()
        out = ActuatorControls(tick=self.k, controls=[float(v) for v in u], names=list(fb.INPUT_NAMES))
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.child_frame_id
        self.pub.publish(out)
        self.k += 1


def main() -> None:
    sys.exit(common.run_node(FourBarControllerNode))


if __name__ == "__main__":
    main()
