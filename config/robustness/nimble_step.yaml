# Robustness of the shipped Nimble gains (flapping-sil robustness; flapping_sil/analysis/robustness.py):
# the nominal 30° step of Kajak et al. 2019 §4.3 under model uncertainty and random faults.
# Sizes are ours: the uncertainty about that of the paper's identification (§3.5 gives no
# error bars; c_corr is the least certain, docs/model.md), the faults what a lab flight meets.
scenario: step_30_nominal
samples: 200
seed: 0
parameters:                  # relative 1-sigma, normal, clipped at 3 sigma
  drag_bx: 0.10
  drag_bz: 0.10
  cop_above_com: 0.15
  inertia_yy: 0.10
  dihedral_correction: 0.30
faults:                      # each drawn with its probability; [lo, hi]: uniform
  - {kind: wind, probability: 0.5, start_s: [0.8, 3.5], duration_s: [0.2, 0.8], x: [-1.5, 1.5], z: [-0.5, 0.5],
     shape: one_minus_cosine}
  - {kind: imu_bias, probability: 0.3, start_s: [0.5, 3.0], gyro_y: [-0.05, 0.05]}
  - {kind: mocap_dropout, probability: 0.3, start_s: [0.5, 4.0], duration_s: [0.05, 0.4]}
  - {kind: mocap_latency, probability: 0.2, start_s: [0.5, 4.0], duration_s: [0.1, 0.5], extra_s: [0.01, 0.08]}
  - {kind: thrust_loss, probability: 0.2, start_s: [0.5, 4.0], duration_s: [0.2, 1.5], fraction: [0.05, 0.3],
     propulsor: left}
  - {kind: actuator_slow, probability: 0.2, start_s: [0.5, 4.0], duration_s: [0.2, 1.5], factor: [0.2, 0.8]}
  - {kind: actuator_stuck, probability: 0.1, start_s: [0.8, 4.0], duration_s: [0.05, 0.3]}
  - {kind: com_shift, probability: 0.2, start_s: [0.5, 4.0], forward_m: [-0.003, 0.003]}
success:                     # the nominal flight peaks at 14° of |θ − θ_ref| in the step's transient
  max_tracking_error_deg: 25
  max_pitch_deg: 80
  final_error_deg: 3
  max_altitude_loss_m: 1.0
  start_window_s: 0.5
  final_window_s: 0.5
