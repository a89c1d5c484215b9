# The RoboBee's hover (Clawson et al. 2020 §V, Eq. 55-56) under its once-per-wingbeat
# regulator, from a 5 deg roll off the hover orbit (the lateral plane; the model gives the
# yaw input no authority at hover: docs/robobee.md §4).
name: robobee_hover
description: "RoboBee hover, once-per-wingbeat regulator, from a 5 deg roll"
robot: robobee
plant:
  params: robobee/robobee.yaml
set_point: {speed: 0.0, climb_deg: 0.0}
perturbation: {kind: roll, size: 5.0}
wingbeats: 60
imu:
  params: sensors/imu_mpu6000.yaml
  seed: 1
