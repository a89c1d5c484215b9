# The RoboBee in level forward flight at 0.5 m/s (a set point of its longitudinal envelope,
# docs/robobee.md §9), held by the regulator from a 0.2 m/s forward gust.
name: robobee_forward_05ms
description: "RoboBee level flight at 0.5 m/s, from a 0.2 m/s gust"
robot: robobee
plant:
  params: robobee/robobee.yaml
set_point: {speed: 0.5, climb_deg: 0.0}
perturbation: {kind: forward_gust, size: 0.2}
wingbeats: 120
