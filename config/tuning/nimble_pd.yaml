# Requirements for the DelFly Nimble's pitch PD gains (flapping-sil tune; flapping_sil/analysis/tuning.py).
# Every key is optional (the defaults are these); unknown keys are refused. Kajak et al. 2019 §4.

gains:                       # the search box
  kp_min: 0.2                # rad of dihedral per rad
  kp_max: 1.5
  kd_min: 0.02               # s
  kd_max: 0.4
  cutoff_min_hz: 0           # the command filter's cut-off: both 0 = not searched (the
  cutoff_max_hz: 0           # scenario's 15 Hz); e.g. 5 and 40 to search it too

stability:                   # §4.1: the linearised closed loop (PD + 15 Hz command filter) at level-flight trims
  speed_min: 0.0             # m/s
  speed_max: 6.0             # about the speed of the 70° flight's 52° pitch in level flight
  points: 13
  min_damping: 0.05          # no mode anywhere in the range below this damping ratio

step:                        # §4.3: the 30° step, first repeat
  scenario: step_30_nominal
  max_response_time_s: 0.4   # to 90 % of the step
  max_overshoot_deg: 15.0

fast_flight:                 # §4.6: 70° at full throttle; the oscillation 8-12 s into the hold
  scenario: fast_forward_70
  max_oscillation_deg: 2.0   # the claim's "stable" (analysis/claims.py: amplitude ≤ 2°)
