# Kajak et al. 2019 §4.3: forward pitch step of 30° from hover (balanced robot, nominal
# gains), repeated with realistic variation; trials are aligned where θ_ref reaches 10°.
# The hold durations (3 s hover, so that the front-heavy robot settles at the zero set
# point, 2 s at the set point, 2 s back at 0°) are ours: the
# paper's flights were limited by the flight arena, not by a stated protocol.
name: configurations_30
description: "30° step with balanced, front-heavy and bottom-heavy battery placement (§4.4)"
duration_s: 7.0
plant:
  params: nimble/closed_loop.yaml
  configuration: balanced
autopilot:
  params: autopilot/paparazzi_nimble.yaml
engine:
  substeps: 1
pilot:
  segments:
    - {kind: hold, duration: 3.0}
    - {kind: step, duration: 2.0, pitch_deg: 30}
    - {kind: step, duration: 2.0, pitch_deg: 0}
repeats:
  count: 5
  seed: 44
  # trial-to-trial variation, drawn from each run's seed (sizes are ours: the paper
  # gives none): initial pitch, pitch rate, u and w, and the pilot's timing
  initial_pitch_std_deg: 0.5
  initial_rate_std_deg_s: 2.0
  initial_speed_std: 0.05
  setpoint_delay_std_s: 0.02
variants:
  - {name: balanced, configuration: balanced}
  - {name: front_heavy, configuration: front_heavy}
  - {name: bottom_heavy, configuration: bottom_heavy}
