# Kajak et al. 2019 §3.5: steady trimmed flights for the drag coefficients b_x, b_z
# (flapping-sil identify --trims). The paper flew 5 trims in a wind tunnel at 1-2.4 m/s;
# here free flight holds four pitch set points, 8 s each, at the pitch and frequency of
# the level-flight trims of Table 2's CL parameters at 1.0, 1.5, 2.0 and 2.4 m/s
# (flapping_sil.analysis.trim.level_flight_trim: 13.5°, 19.5°, 25.0°, 28.9° at 16.39,
# 16.19, 15.95, 15.75 Hz). The PD loop has no integrator, so each hold settles a little
# off its set point and a little off level: the identification needs steadiness only.
name: steady_flights
description: "four trimmed forward flights, 8 s each, for the drag fit of §3.5"
duration_s: 33.0
plant:
  params: nimble/closed_loop.yaml
  configuration: balanced
autopilot:
  params: autopilot/paparazzi_nimble.yaml
pilot:
  segments:
    - {kind: hold, duration: 1.0}
    - {kind: step, duration: 8.0, pitch_deg: 13.5, frequency_hz: 16.39}
    - {kind: step, duration: 8.0, pitch_deg: 19.5, frequency_hz: 16.19}
    - {kind: step, duration: 8.0, pitch_deg: 25.0, frequency_hz: 15.95}
    - {kind: step, duration: 8.0, pitch_deg: 28.9, frequency_hz: 15.75}
repeats:
  count: 5
  seed: 35
  # trial-to-trial variation, drawn from each run's seed (sizes are ours): initial pitch,
  # pitch rate, u and w, and the pilot's timing; each repeat's four trims count
  initial_pitch_std_deg: 0.5
  initial_rate_std_deg_s: 2.0
  initial_speed_std: 0.05
  setpoint_delay_std_s: 0.02
