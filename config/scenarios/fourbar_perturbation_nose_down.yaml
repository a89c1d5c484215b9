# Vejdani et al. §6, Fig. 8-9: recovery from an initial nose-down pitch perturbation, the
# regulator updating the six durations once per wingbeat. The paper gives no size: 10 deg
# here (docs/fourbar.md §8 sweeps it). Paper: back to nominal "after about ten wingbeats",
# period change "about 4 %".
name: fourbar_perturbation_nose_down
description: "four-bar recovery from a 10 deg nose-down perturbation (§6)"
robot: fourbar
plant:
  params: fourbar/fourbar.yaml
perturbation: {kind: nose_down, size: 10.0}
wingbeats: 40
