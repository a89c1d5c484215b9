# RoboBee, wingbeat-resolved model of Clawson et al. 2020 (§III-IV). Neither the paper nor
# its reference [56] prints a complete parameter set; each value below says where it comes
# from: "published" (a RoboBee paper or a public RoboBee model), "chosen" (inside a
# published range), or "default" (nothing published: proposed here). docs/robobee.md
# discusses each choice. SI units unless a key says otherwise.
mass: 80.0e-6               # kg, published: 80 mg (81 mg in Fuller et al. 2015); body + wings
inertia_xx: 1.42e-9         # kg m^2, published (public RoboBee models)
inertia_yy: 1.34e-9         # kg m^2, published
inertia_zz: 0.45e-9         # kg m^2, published (about the long body axis)
hinge_height: 8.0e-3        # m, d: chosen, published range 7-9 mm
wing_mass: 0.52e-6          # kg, chosen: 0.5-1.0 mg published; 0.52 mg gives the stroke-axis
                            # inertia 48.6 mg mm^2, inside the published 45-51 mg mm^2
wing_membrane_fraction: 0.36   # chosen: the rest on the leading-edge spar gives the published
                               # pitch-axis inertia, 1.5 mg mm^2 (a uniform wing: 4.2)
hinge_stiffness: 1.4e-6     # N m/rad, k_w: published
air_density: 1.2            # kg/m^3
lift_cl0: 1.8               # Eq. 21: Dickinson et al. 1999 fit, as RoboBee models use it
drag_cd0: 1.9               # Eq. 22
drag_cd1: 1.5               # Eq. 22
rotational_damping: 3.4     # Eq. 34's own coefficient C_D(pi/2) = C_D0 + C_D1 (models use 2-5)
cop_slope: 0.82             # Eq. 33 (Whitney & Wood 2010)
cop_offset: 0.05            # Eq. 33
actuator_frequency_hz: 120.0   # omega_w/2pi: default. The paper drives the wing at the
                               # actuator-wing resonance (§III.A); the bare actuator's
                               # 181 Hz (published) would lower the amplitude per input
actuator_damping: 0.22      # zeta_w: published (lumped actuator)
flapping_frequency_hz: 120.0   # omega_f/2pi: published (common RoboBee value)
deviation_offset_deg: 0.0   # theta_0, Eq. 15: default (no deviation)
deviation_amplitude_deg: 0.0   # theta_m: default
deviation_harmonic: 2       # N: default (figure eight when theta_m > 0)
deviation_phase_deg: 0.0    # delta_theta: default
stroke_limit_deg: 55.0      # §VI: the wing joint's limit, the envelope's boundary
gravity: 9.81
strips: 20                  # blade elements per wing (convergence: docs/robobee.md)
# Chord c(r) at stations measured from the stroke axis. The published table's values
# were not available; this table is a smooth chord fitted to what is published: area
# 55 mm^2, maximum chord 5.67 mm, root 3.74 mm from the axis, and the integrals
# int c r^2 dr = 5.14e-9 m^4, int c r^3 dr = 5.71e-11 m^5. The table reproduces them within
# 0.5 % (area 54.7 mm^2); int c r dr comes out 0.9 % above the quoted 4.96e-7 m^3: no smooth
# chord on this span meets all four (docs/robobee.md).
wing_chord:
  stations_mm: [3.74, 5.17, 6.599, 8.029, 9.458, 10.888, 12.317, 13.747, 15.176, 16.606]
  chords_mm: [4.26, 4.913, 5.397, 5.648, 5.607, 5.219, 4.441, 3.254, 1.686, 0.0]
