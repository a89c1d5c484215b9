# DelFly Nimble, closed-loop parameter set: Kajak et al. 2019, Table 2 ("CL" column), with
# c_corr (Eq. 17) identified against the paper's own claims (flapping-sil claims; the
# calibration and its admissible interval: docs/reproduction.md). Table 2's literal set,
# c_corr = 0.175 s/m, is config/nimble/closed_loop_table2.yaml.
# SI units (Table 2 gives g and mm: m = 29.4 g, l_w = 81 mm, l_z = 27.1 mm).
mass: 0.0294                # kg
inertia_yy: 1.26e-4         # kg m^2 (CL fit, §3.5)
drag_bx: 4.21e-3            # N s^2/m (wind-tunnel fit, §3.5)
drag_bz: 9.16e-4            # N s^2/m
hinge_to_cop: 0.081         # m, l_w
cop_above_com: 0.0271       # m, l_z (CL fit)
cop_forward_of_com: 0.0     # m, balanced robot
dihedral_omega_n: 40.0      # rad/s, in flight (24 on the bench), §3.4
dihedral_zeta: 0.634
dihedral_limit_deg: 18.0    # ±9600 pprz command ↔ ±18° (inferred from the airframe file)
dihedral_correction: 0.094  # s/m, c_corr of Eq. 17, calibrated: every claim passes on
                            # [0.093, 0.100]; Table 2 prints 0.175 (docs/reproduction.md)
flapping_tau: 0.0796        # s, §3.4
thrust_c1: 0.0114           # N/Hz per wing pair, Eq. 15
thrust_c2: -0.0449          # N per wing pair
freq_min_hz: 0.0
freq_max_hz: 22.0           # §2
gravity: 9.81               # m/s^2 (Paparazzi's value)
drag_model: linear          # the paper's; quasi_steady continues it beyond |v| = U (docs/model.md §11)
flap_amplitude_deg: 40.0    # Φ in U = Φ f R (Fig. 5)
wing_length: 0.14           # m, R (Table 1)
