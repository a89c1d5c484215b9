# Kajak et al. 2019 §3.6, the vertical climb: a flapping-frequency step from hover trim,
# OL parameter set. "Open loop" is the paper's validation (the model fed the recorded
# inputs); the robot itself climbed with its attitude loop holding θ_sp = 0, as here —
# with the dihedral held at neutral instead, the unstable robot tumbles within a second.
# Amplitude and timing are ours.
name: open_loop_climb
description: "vertical climb on a flapping-frequency step, attitude held at 0°"
duration_s: 3.0
plant:
  params: nimble/open_loop.yaml
pilot:
  segments:
    - {kind: hold, duration: 0.5}
    - {kind: step, duration: 1.5, pitch_deg: 0, frequency_hz: 20.0}
    - {kind: step, duration: 1.0, frequency_hz: 16.6}
repeats:
  count: 5
  seed: 362
  # trial-to-trial variation, drawn from each run's seed (sizes are ours: the paper
  # gives none): initial pitch, pitch rate, u and w, and the pilot's timing
  initial_pitch_std_deg: 0.5
  initial_rate_std_deg_s: 2.0
  initial_speed_std: 0.05
  setpoint_delay_std_s: 0.02
