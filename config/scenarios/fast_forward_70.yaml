# Kajak et al. 2019 §4.6: fast forward flight, 70° pitch set point at full throttle
# (22 Hz), with the nominal K_D and 2.5× K_D. Hold durations are ours.
name: fast_forward_70
description: "70° set point at full throttle, K_D nominal and 2.5x"
duration_s: 15.0
plant:
  params: nimble/closed_loop.yaml
  configuration: balanced
autopilot:
  params: autopilot/paparazzi_nimble.yaml
pilot:
  segments:
    - {kind: hold, duration: 1.0}
    - {kind: step, duration: 12.0, pitch_deg: 70, frequency_hz: 22.0}
    - {kind: step, duration: 2.0, pitch_deg: 0}
repeats:
  count: 5
  seed: 70
  # trial-to-trial variation, drawn from each run's seed (sizes are ours: the paper
  # gives none): initial pitch, pitch rate, u and w, and the pilot's timing
  initial_pitch_std_deg: 0.5
  initial_rate_std_deg_s: 2.0
  initial_speed_std: 0.05
  setpoint_delay_std_s: 0.02
variants:
  - {name: kd_nominal, autopilot: {pd: {kd: 0.0654}}}
  - {name: kd_2p5x, autopilot: {pd: {kd: 0.1635}}}
