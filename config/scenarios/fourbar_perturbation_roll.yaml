# Recovery from a 5 deg roll perturbation: the lateral plane, where this robot's control
# authority is weakest (docs/fourbar.md §7-8; the paper shows the nose-down case only).
name: fourbar_perturbation_roll
description: "four-bar recovery from a 5 deg roll perturbation"
robot: fourbar
plant:
  params: fourbar/fourbar.yaml
perturbation: {kind: roll, size: 5.0}
wingbeats: 60
