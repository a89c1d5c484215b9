# Every kind of fault once (flapping_sil/engine/faults.py, docs/faults.md) on the nominal
# 30° step of Kajak et al. 2019 §4.3: a gust, an IMU gyro bias and a dropout, a mocap
# blackout and a latency spike, a weak wing pair, a slow then briefly stuck dihedral servo,
# and the CoM moving forward (a battery sliding). Sizes and times are ours, chosen to be
# felt but flyable with the shipped gains.
name: faults_tour
description: "the nominal 30° step through one fault of every kind"
duration_s: 6.0
plant:
  params: nimble/closed_loop.yaml
  configuration: balanced
autopilot:
  params: autopilot/paparazzi_nimble.yaml
pilot:
  segments:
    - {kind: hold, duration: 1.0}
    - {kind: step, duration: 3.0, pitch_deg: 30}
    - {kind: step, duration: 2.0, pitch_deg: 0}
faults:
  - {name: gust, kind: wind, start_s: 1.5, duration_s: 0.6, x: -1.5, z: 0.5, shape: one_minus_cosine}
  - {name: gyro_bias, kind: imu_bias, start_s: 1.0, duration_s: 2.0, gyro_y: 0.03}
  - {name: mocap_blackout, kind: mocap_dropout, start_s: 2.0, duration_s: 0.25}
  - {name: weak_left_pair, kind: thrust_loss, start_s: 2.5, duration_s: 1.0, fraction: 0.15, propulsor: left}
  - {name: slow_servo, kind: actuator_slow, start_s: 3.0, duration_s: 1.0, factor: 0.4}
  - {name: radio_lag, kind: mocap_latency, start_s: 3.2, duration_s: 0.3, extra_s: 0.04}
  - {name: imu_glitch, kind: imu_dropout, start_s: 3.6, duration_s: 0.03}
  - {name: servo_jam, kind: actuator_stuck, start_s: 4.2, duration_s: 0.15}
  - {name: battery_slides, kind: com_shift, start_s: 4.5, forward_m: 0.002}
repeats:
  count: 5
  seed: 4242
  # trial-to-trial variation, drawn from each run's seed (sizes are ours: the paper
  # gives none): initial pitch, pitch rate, u and w, and the pilot's timing
  initial_pitch_std_deg: 0.5
  initial_rate_std_deg_s: 2.0
  initial_speed_std: 0.05
  setpoint_delay_std_s: 0.02
