# Kajak et al. 2019 §4.3 and §4.6: every trial starts near hover (zero attitude set point,
# the thrust that equals the weight); the gains tuned for fast forward flight (2.5 × K_D)
# "still stabilize the robot at hover". 4 s at θ_sp = 0 from a disturbed start (3° std of
# initial pitch, ours: larger than the other scenarios' 0.5° so that holding is tested).
name: hover_hold
description: "hover at zero set point from a disturbed start, K_D nominal and 2.5x"
duration_s: 4.0
plant:
  params: nimble/closed_loop.yaml
  configuration: balanced
autopilot:
  params: autopilot/paparazzi_nimble.yaml
pilot:
  segments:
    - {kind: hold, duration: 4.0}
repeats:
  count: 5
  seed: 17
  initial_pitch_std_deg: 3.0
  initial_rate_std_deg_s: 5.0
  initial_speed_std: 0.1
  setpoint_delay_std_s: 0.0
variants:
  - {name: kd_nominal, autopilot: {pd: {kd: 0.0654}}}
  - {name: kd_2p5x, autopilot: {pd: {kd: 0.1635}}}
