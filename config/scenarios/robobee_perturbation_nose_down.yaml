# The RoboBee's recovery from a 10 deg nose-down perturbation of its hover orbit, the
# regulator updating the four inputs of Eq. (13) once per wingbeat.
name: robobee_perturbation_nose_down
description: "RoboBee recovery from a 10 deg nose-down perturbation at hover"
robot: robobee
plant:
  params: robobee/robobee.yaml
set_point: {speed: 0.0, climb_deg: 0.0}
perturbation: {kind: nose_down, size: 10.0}
wingbeats: 60
