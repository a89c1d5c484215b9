"""scheduled_pd: the example of swapping the controller — the Paparazzi pitch loop with
K_D scheduled over forward speed (flapping_sil.autopilot.schedule).

Same topics as the autopilot (docs/controller-interface.md). The speed comes from
/ground_truth: a SIL-only design choice (the robot would use a speed estimate), made
so the example stays short. The schedule owns K_D: ``pd.kd`` is refused (it would be
overwritten every tick); ``schedule.kd`` (one gain per ``schedule.speeds`` entry, read-only)
is live, e.g. ``ros2 param set /autopilot schedule.kd "[0.07, 0.08, ...]"``. Start it with
``flapping-sil run SCENARIO --controller flapping_sil.nodes.scheduled_pd_node``.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from flapping_sil.autopilot import paparazzi as ap
from flapping_sil.autopilot.pd import PD_P_KD, schedule_speed
from flapping_sil.autopilot.schedule import GainSchedule, design_kd_schedule
from flapping_sil.nodes import common
from flapping_sil.nodes.autopilot_node import AutopilotNode


class ScheduledPDNode(AutopilotNode):
    def __init__(self) -> None:
        super().__init__()
        self.needs_truth = True
        self.speed: dict[int, float] = {}
        self.schedule = design_kd_schedule(self.plan.run.plant.record, self.side.params.pd.kp)
        self.get_logger().info("K_D schedule: " + ", ".join(
            f"{v:.1f} m/s: {kd:.4f} s" for v, kd in zip(self.schedule.speeds, self.schedule.kd)))
        self.declare_parameter("schedule.speeds", [float(v) for v in self.schedule.speeds], ParameterDescriptor(
            description="forward speeds of the K_D schedule [m/s] (designed at start-up)", read_only=True))
        designed = [float(k) for k in self.schedule.kd]
        given = self.declare_parameter("schedule.kd", designed, ParameterDescriptor(
            description="K_D at each schedule.speeds entry [s], interpolated between, held beyond; live"))
        # given at start-up (-p, a params file): checked and flown, as when set while running
        if self.get_parameter("pd.kd").value != self.plan.run.autopilot.pd.kd:
            raise common.ConfigError(self.get_name(), "pd.kd", "is scheduled over forward speed on this controller: "
                                                              "give schedule.kd instead")
        if list(given.value) != designed:
            result = self.on_schedule_parameters([given])
            if not result.successful:
                raise common.ConfigError(self.get_name(), "schedule.kd", result.reason)
        self.add_on_set_parameters_callback(self.on_schedule_parameters)
        self.create_subscription(Odometry, common.TOPIC_GROUND_TRUTH, self.on_speed,
                                 common.topic_qos(common.TOPIC_GROUND_TRUTH, self.plan.mode))

    def on_schedule_parameters(self, params: list) -> SetParametersResult:
        """Refuse what the schedule would overwrite; apply a new schedule.kd."""
        for p in params:
            if p.name == "pd.kd":
                return SetParametersResult(successful=False, reason=(
                    "pd.kd is scheduled over forward speed on this controller: set schedule.kd instead"))
            if p.name == "schedule.kd":
                kd = np.asarray(p.value, dtype=float)
                if kd.shape != self.schedule.speeds.shape or not all(math.isfinite(k) and 0.0 <= k <= 1.0 for k in kd):
                    return SetParametersResult(successful=False, reason=(
                        f"schedule.kd needs {len(self.schedule.speeds)} gains in [0, 1] s, one per schedule.speeds entry"))
                self.schedule = GainSchedule(self.schedule.speeds, kd)
                self.get_logger().info(f"K_D schedule now {kd.tolist()}")
        return SetParametersResult(successful=True)

    def on_speed(self, msg: Odometry) -> None:
        k = common.tick_of_stamp(msg.header.stamp, self.plan.dt)
        v = msg.twist.twist.linear
        self.speed[k] = schedule_speed(v.x, v.z)
        self.on_truth(msg)

    def before_step(self, k: int) -> None:
        if k in self.speed:
            self.side.p[ap.AP_P_PD + PD_P_KD] = self.schedule(self.speed.pop(k))


def main() -> None:
    sys.exit(common.run_node(ScheduledPDNode))


if __name__ == "__main__":
    main()
