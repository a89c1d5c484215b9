# The four-bar robot's hover (Vejdani et al. §4-5): the symmetric limit cycle from trim
# (17.48 Hz at phi_0 = 70 deg), flown under the once-per-wingbeat LQR from rest on it.
name: fourbar_hover
description: "four-bar hover on its limit cycle, once-per-wingbeat LQR"
robot: fourbar
plant:
  params: fourbar/fourbar.yaml
controller:
  decades: 1.0            # Eq. 5's weight search bound (docs/fourbar.md §7)
perturbation: {kind: none}
wingbeats: 40
imu:
  params: sensors/imu_mpu6000.yaml
  samples_per_piece: 10   # 40 samples per wingbeat (~700 Hz)
  seed: 1
