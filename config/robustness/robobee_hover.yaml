# Robustness of the RoboBee's once-per-wingbeat regulator at hover (flapping-sil robustness;
# flapping_sil/analysis/wingbeat_robustness.py): the scenario's design (or --gains, a file
# flapping-sil tune wrote) under model uncertainty, from perturbed starts. Sizes are ours:
# Clawson et al. 2020 give no error bars; the passive hinge and the aerodynamic coefficients
# are the least certain of its parameters (docs/robobee.md §3).
robot: robobee
scenario: robobee_perturbation_nose_down
samples: 100
seed: 0
parameters:                      # relative 1-sigma, normal, clipped at 3 sigma
  mass: 0.03
  inertia_xx: 0.10
  inertia_yy: 0.10
  hinge_height: 0.10
  hinge_stiffness: 0.10
  lift_cl0: 0.10
  drag_cd0: 0.10
perturbations:                   # the cases of config/tuning/robobee_lqr.yaml, either sign (deg, m/s)
  - {kind: nose_down, size: [-20, 20]}
  - {kind: roll, size: [-20, 20]}
  - {kind: forward_gust, size: [-0.3, 0.3]}
  - {kind: lateral_gust, size: [-0.3, 0.3]}
success:
  wingbeats: 40
  settle_wingbeats: 30
  final_attitude_deg: 3.0
  final_position_m: 0.05
  max_saturated_wingbeats: 2
