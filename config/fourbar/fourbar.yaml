# Four-bar hovering robot, wingbeat-resolved model of Vejdani et al. (§3-4, Table 1).
# "published": the paper's Table 1 or §3-4; "default": the paper is silent, the value
# is ours (docs/fourbar.md discusses each). SI units unless a key says otherwise.
mass: 8.7e-3                 # kg, published (Table 1: body mass; no wing mass is given)
inertia_xx: 20.0e-6          # kg m^2, published (roll)
inertia_yy: 5.0e-6           # kg m^2, published (pitch)
inertia_zz: 20.0e-6          # kg m^2, published (yaw)
wing_length: 0.075           # m, published (S)
wing_chord: 0.03             # m, published (c, a rectangular wing)
flap_half_range_deg: 70.0    # published: Table 1's "flapping amp." 70 deg, read as phi_0,
                             # "half of the wing flapping angle range" (§5.1, Fig. 7);
                             # the 70 deg peak-to-peak reading: docs/fourbar.md §3
wing_pitch_deg: 45.0         # published: passive rotation, |theta| = 45 deg per stroke (§3)
shoulder_offset: 0.0         # m, default: both wings hinge on the body's plane of symmetry
shoulder_height: 0.0         # m, default: the stroke plane through the centre of mass
pitch_axis_chord: 0.0        # default: the wing rotates about its leading edge
pressure_centre_chord: 0.25  # published: forces at the quarter chord (§4)
air_density: 1.2             # kg/m^3, published
lift_cl0: 1.75               # published: C_l = 1.75 sin 2 alpha (§4, after Nabawy & Crowther)
drag_cd0: 1.75               # published: C_d = 1.75 (1 - cos 2 alpha)
gravity: 9.81
strips: 10                   # published: N = 10
