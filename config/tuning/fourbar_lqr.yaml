# Requirements for the four-bar robot's once-per-wingbeat LQR (flapping-sil tune;
# flapping_sil/analysis/wingbeat_tuning.py). Vejdani et al. §5.2 (Eq. 5) and §6.
# Every key but robot, scenario and cases is optional (the defaults are these).
robot: fourbar
scenario: fourbar_perturbation_nose_down   # its plant, limit cycle, Bryson weights and start; its design: "scenario's"

max_spectral_radius: 0.95        # Eq. 5's measure: the largest closed-loop |λ| of the wingbeat map

cases:                           # perturbed starts on the limit cycle's section (analysis/perturbations.py):
  - {kind: nose_down, size: 10}  #   the columns of docs/fourbar.md §7's hand sweep, which chose the
  - {kind: nose_down, size: 30}  #   scenario's one-decade design (deg; §6's nose-down and larger)
  - {kind: roll, size: 5}        # deg
  - {kind: forward_gust, size: 0.25}   # m/s

recovery:                        # the nonlinear closed loop (the batch loop) from each case
  wingbeats: 60
  settle_wingbeats: 30           # §6: "all the time intervals approach their nominal values"
  settle_fraction: 0.05          #   by then, within 5 % of their largest deviation
  final_attitude_deg: 1.0
  final_position_m: 0.05
  max_saturated_wingbeats: 0     # no duration at its 25 % / 175 % bound

search:
  decades: 2.0                   # each state group's weight within ±2 decades of Bryson's
