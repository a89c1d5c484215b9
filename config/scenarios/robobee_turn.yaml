# A 90-degree turn of the RoboBee's flight path (Clawson et al. 2020 §V-VII: longitudinal
# and lateral set points of the trim map): hover, then 0.5 m/s forward, then 0.5 m/s to
# the left, then hover again, each set point commanded by the pilot from its wingbeat on
# and held by the regulator around it. The body does not yaw: a coordinated turn needs
# yaw authority this model's inputs do not give (docs/robobee.md §7), so the robot turns
# its path by flying sideways, as a multicopter can.
name: robobee_turn
description: "RoboBee: hover, 0.5 m/s forward, a 90 deg turn to 0.5 m/s sideways, hover"
robot: robobee
plant:
  params: robobee/robobee.yaml
set_points:
  - {from_wingbeat: 0, speed: 0.0}
  - {from_wingbeat: 20, speed: 0.5, direction: longitudinal}
  - {from_wingbeat: 80, speed: 0.5, direction: lateral}
  - {from_wingbeat: 140, speed: 0.0}
wingbeats: 260
imu:
  params: sensors/imu_mpu6000.yaml
  seed: 1
