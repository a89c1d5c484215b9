# Requirements for the RoboBee's once-per-wingbeat regulator at hover (flapping-sil tune;
# flapping_sil/analysis/wingbeat_tuning.py). Clawson et al. 2020 §V: a discrete LQR on the
# wingbeat map, Bryson's weights (analysis/robobee_control.py) scaled per state group.
# Every key but robot, scenario and cases is optional.
robot: robobee
scenario: robobee_perturbation_nose_down   # its set point (hover), weights and start

max_spectral_radius: 0.95

cases:
  - {kind: nose_down, size: 20}        # deg
  - {kind: roll, size: 20}             # deg
  - {kind: forward_gust, size: 0.3}    # m/s
  - {kind: lateral_gust, size: 0.3}    # m/s

recovery:
  wingbeats: 40                        # a third of a second at 120 Hz
  settle_wingbeats: 25
  settle_fraction: 0.05
  final_attitude_deg: 1.0
  final_position_m: 0.02
  max_saturated_wingbeats: 0           # the stroke never at its joint limit

search:
  decades: 2.0
