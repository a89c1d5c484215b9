# Recovery from a 0.25 m/s forward gust at the start of a downstroke.
name: fourbar_perturbation_gust
description: "four-bar recovery from a 0.25 m/s forward gust"
robot: fourbar
plant:
  params: fourbar/fourbar.yaml
perturbation: {kind: forward_gust, size: 0.25}
wingbeats: 60
