# Motion capture for the RoboBee (flapping_sil.sensors.mocap.MocapParams). Clawson et al.
# (2020) flew the RoboBee in a Vicon system (§IX, the DMD data) without giving its rate or
# latency. SI units throughout (m, rad, s). Every key is optional; unknown keys are rejected.

# ASSUMPTION: 500 Hz exposures, fast enough to see the 120 Hz wingbeat's section (four
# frames a wingbeat), within what current Vicon cameras stream at full field of view.
rate_hz: 500.0

# ASSUMPTION: one frame of camera latency (2 ms) plus 1 ms for solving and streaming, as
# for the OptiTrack file's reasoning (config/sensors/mocap_optitrack.yaml).
latency_s: 0.003

phase_s: 0.0

# ASSUMPTION: 0.1 mm per axis (a 3 cm robot in a small, dense capture volume) and 2 mrad per
# Euler angle (a few markers on a 1-2 cm constellation).
position_noise_std: 0.0001                     # m
attitude_noise_std: 0.002                      # rad

# ASSUMPTION: 1 % of samples lost (wing occlusion), in bursts of 3 samples on average.
dropout_probability: 0.01
mean_burst_length: 3.0                         # samples
