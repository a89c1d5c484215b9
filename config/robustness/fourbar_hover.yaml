# Robustness of the four-bar robot's once-per-wingbeat LQR (flapping-sil robustness;
# flapping_sil/analysis/wingbeat_robustness.py): the scenario's design (or --gains, a file
# flapping-sil tune wrote) under model uncertainty, from perturbed starts of the hover.
# Sizes are ours: the paper gives no error bars for Table 1; the stroke plane's height and
# the aerodynamic coefficients are the least certain (docs/fourbar.md).
robot: fourbar
scenario: fourbar_perturbation_nose_down
samples: 200
seed: 0
parameters:                      # a number: relative 1-sigma; {sigma: S}: absolute; normal, clipped at 3 sigma
  mass: 0.03
  inertia_xx: 0.10
  inertia_yy: 0.10
  inertia_zz: 0.10
  shoulder_height: {sigma: 0.002}     # m: the stroke plane off the CoM
  lift_cl0: 0.10
  drag_cd0: 0.10
perturbations:                   # each sample starts with one, its size uniform in the range: the cases of
  - {kind: nose_down, size: [-30, 30]}      # config/tuning/fourbar_lqr.yaml, either sign (deg, m/s)
  - {kind: roll, size: [-5, 5]}
  - {kind: forward_gust, size: [-0.25, 0.25]}
success:                         # the recovery measures of flapping-sil tune (docs/tuning.md)
  wingbeats: 60
  settle_wingbeats: 40
  final_attitude_deg: 3.0        # the design knows the nominal model only: some offset is expected
  final_position_m: 0.1
  max_saturated_wingbeats: 5
