"""RoboBee: wingbeat-resolved three-body model (Clawson et al. 2020, §III-IV).

Bodies: the robot body and two wings hinged at one point A, a distance d above the body's
centre of gravity G along the body axis. Each wing's stroke angle φ follows the linear
actuator dynamics Eq. (14); its stroke-plane deviation θ is the prescribed harmonic
Eq. (15); its pitch ψ about the leading-edge hinge is passive (torsional spring k_w,
Eq. 11-12). The body has six degrees of freedom. Derivation, frames and every sign:
docs/robobee.md.

Frames (flapping_sil.frames): body FLU, z up the body axis (the thrust direction in
hover); world ENU. Each wing has a local frame (x normal to the wing, y its pitch axis,
-z along the chord from the leading edge to the trailing edge); its pose relative to the
body is R = Rz(π) Rz(sφ) Rx(sθ) Ry(ψ) with s = +1 for the right wing (span along local
+y) and s = -1 for the left wing (span along local -y): the left wing is the mirror image
of the right, so equal (φ, θ, ψ) on both wings is a symmetric wingbeat. φ > 0 moves a
wing forward (+x), ψ > 0 swings its trailing edge forward.

Equations of motion: with the generalized speeds (v_b, ω_b, ψ̇_r, ψ̇_l) — body-frame
velocity of G, body rate, wing pitch rates — Kane's equations Σ_i J_iᵀ (F_i − m_i a_i) +
J_ωiᵀ (M_i − I_i α_i − ω_i × I_i ω_i) = 0 over the three bodies give exactly the paper's
momentum balances: the v_b rows are Eq. (6), the ω_b rows Eq. (7)-(10) (about G), the
ψ̇ rows Eq. (11)-(12) (about each hinge axis). They are linear in the accelerations,
M(q) q̈ + C(q, q̇) = B(t) u (Eq. 18); M is 8 × 8 and is solved at every evaluation.

Aerodynamics (§IV), per spanwise strip j of each wing, at the strip's point Q on the
hinge line: α = atan(|v_n| / |v_c|) from the local velocity of Q (body motion included,
still air), C_L = C_L0 sin 2α (Eq. 21), C_D = C_D0 − C_D1 cos 2α (Eq. 22),
dF = ½ ρ |v_Q|² c_j dr_j (C_L e_L + C_D e_D) (Eq. 24, 30), drag against the velocity and
lift normal to it toward the side the normal force pushes; applied at the chordwise
centre of pressure Z_cp = (0.82 α/π + 0.05) c (Eq. 33). Rotational damping Eq. (34),
from the wing's rotation about its pitch axis: M_rd = −½ ρ C_rd ω_s|ω_s| Σ c_j⁴/4 dr_j,
with C_rd = C_D(π/2) by default as Eq. (34) writes.

Time enters only through the drive phase ω_f t, kept as the last state so the kernel is
autonomous like every plant's.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.models import plant as out
from flapping_sil.models.integrators import fixed_step_flow, rk4_integrate
from flapping_sil.models.plant import N_RIGID_BODY_OUTPUTS, PLANT_ROBOBEE, Plant
from flapping_sil.models.rigid_body import body_kinematics, body_outputs, unit_attitude
from flapping_sil.paths import config_dir

# State vector layout: the paper's Eq. (16) with a quaternion for the body attitude and
# the drive phase appended.
STATE_NAMES = ("stroke_right", "pitch_right", "stroke_left", "pitch_left",
               "stroke_rate_right", "pitch_rate_right", "stroke_rate_left", "pitch_rate_left",
               "x", "y", "z", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r",
               "drive_phase")
(S_PHI_R, S_PSI_R, S_PHI_L, S_PSI_L, S_DPHI_R, S_DPSI_R, S_DPHI_L, S_DPSI_L,
 S_X, S_Y, S_Z, S_QW, S_QX, S_QY, S_QZ, S_U, S_V, S_W, S_P, S_Q, S_R, S_PHASE) = range(22)
N_STATE = 22

# Inputs, Eq. (13): amplitude, pitch, yaw, roll, in Eq. (14)'s units (rad/s²).
INPUT_NAMES = ("u_amplitude", "u_pitch", "u_yaw", "u_roll")
U_A, U_P, U_Y, U_R = range(4)

EXTRA_OUTPUT_NAMES = ("stroke_right", "stroke_left", "pitch_right", "pitch_left",
                      "aero_force_x", "aero_force_y", "aero_force_z",
                      "aero_torque_x", "aero_torque_y", "aero_torque_z",
                      "aero_force_right_x", "aero_force_right_y", "aero_force_right_z")
Y_STROKE_R = N_RIGID_BODY_OUTPUTS
Y_STROKE_L = N_RIGID_BODY_OUTPUTS + 1
Y_PITCH_R = N_RIGID_BODY_OUTPUTS + 2
Y_PITCH_L = N_RIGID_BODY_OUTPUTS + 3
Y_FORCE = N_RIGID_BODY_OUTPUTS + 4      # 3 components, body frame, all aerodynamic forces
Y_TORQUE = N_RIGID_BODY_OUTPUTS + 7     # 3 components, about G, body frame
Y_FORCE_RIGHT = N_RIGID_BODY_OUTPUTS + 10   # 3 components, body frame: the right wing's share

# Parameter vector: scalars, then per strip (span position from the stroke axis, chord,
# width). Wing mass properties are the right wing's, in its local frame about its CoM.
(P_BODY_MASS, P_IXX, P_IYY, P_IZZ, P_HINGE_HEIGHT, P_WING_MASS, P_WING_SPAN_CG,
 P_WING_CHORD_CG, P_WIXX, P_WIYY, P_WIZZ, P_WIYZ, P_KW, P_RHO, P_CL0, P_CD0, P_CD1,
 P_CRD, P_COP_SLOPE, P_COP_OFFSET, P_OMEGA_W, P_ZETA_W, P_OMEGA_F, P_DEV_OFFSET,
 P_DEV_AMPLITUDE, P_DEV_N, P_DEV_PHASE, P_G, P_AERO_ON, P_CLAMPED, P_N_STRIPS) = range(31)
N_SCALAR_PARAMS = 31


@dataclass(frozen=True)
class RoboBeeParams:
    """Scalar parameters, SI units (sources in config/robobee/robobee.yaml)."""

    mass: float = param(80e-6, unit="kg", lo=0.0, lo_open=True, hi=1e-2,
                        doc="robot mass, body and both wings")
    inertia_xx: float = param(1.42e-9, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-5,
                              doc="body inertia about the forward axis through G")
    inertia_yy: float = param(1.34e-9, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-5,
                              doc="body inertia about the lateral axis through G")
    inertia_zz: float = param(0.45e-9, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-5,
                              doc="body inertia about the body axis through G")
    hinge_height: float = param(8e-3, unit="m", lo=-0.05, hi=0.05,
                                doc="d: wing hinge point A above G along the body axis")
    wing_mass: float = param(0.52e-6, unit="kg", lo=0.0, hi=1e-3, doc="mass of one wing")
    wing_membrane_fraction: float = param(0.36, unit="", lo=0.0, hi=1.0,
                                          doc="share of the wing mass spread over its area; the rest lies on "
                                              "the leading-edge spar, distributed along the span like the chord")
    hinge_stiffness: float = param(1.4e-6, unit="N m/rad", lo=0.0, lo_open=True, hi=1e-2,
                                   doc="k_w: torsional stiffness of the passive pitch hinge")
    air_density: float = param(1.2, unit="kg/m^3", lo=0.0, hi=2.0, doc="ρ")
    lift_cl0: float = param(1.8, unit="", lo=0.0, hi=5.0, doc="C_L0 in C_L = C_L0 sin 2α (Eq. 21)")
    drag_cd0: float = param(1.9, unit="", lo=0.0, hi=5.0, doc="C_D0 in C_D = C_D0 − C_D1 cos 2α (Eq. 22)")
    drag_cd1: float = param(1.5, unit="", lo=0.0, hi=5.0, doc="C_D1 in C_D = C_D0 − C_D1 cos 2α (Eq. 22)")
    rotational_damping: float = param(3.4, unit="", lo=0.0, hi=10.0,
                                      doc="C_rd of the rotational damping moment (Eq. 34 uses C_D(π/2))")
    cop_slope: float = param(0.82, unit="", lo=0.0, hi=2.0,
                             doc="Z_cp = (cop_slope |α|/π + cop_offset) c (Eq. 33)")
    cop_offset: float = param(0.05, unit="", lo=0.0, hi=1.0, doc="see cop_slope")
    actuator_frequency_hz: float = param(120.0, unit="Hz", lo=0.0, lo_open=True, hi=1000.0,
                                         doc="ω_w/2π: natural frequency of the lumped wing-actuator (Eq. 14)")
    actuator_damping: float = param(0.22, unit="", lo=0.0, lo_open=True, hi=10.0,
                                    doc="ζ_w: damping ratio of the lumped wing-actuator (Eq. 14)")
    flapping_frequency_hz: float = param(120.0, unit="Hz", lo=0.0, lo_open=True, hi=1000.0,
                                         doc="ω_f/2π: drive frequency (Eq. 14)")
    deviation_offset_deg: float = param(0.0, unit="deg", lo=-45.0, hi=45.0, doc="θ_0 (Eq. 15)")
    deviation_amplitude_deg: float = param(0.0, unit="deg", lo=0.0, hi=45.0, doc="θ_m (Eq. 15)")
    deviation_harmonic: int = param(2, unit="", lo=1, hi=2, doc="N (Eq. 15): 1 oval, 2 figure eight")
    deviation_phase_deg: float = param(0.0, unit="deg", lo=-360.0, hi=360.0, doc="δ_θ (Eq. 15)")
    stroke_limit_deg: float = param(55.0, unit="deg", lo=0.0, lo_open=True, hi=90.0,
                                    doc="largest stroke angle the wing joint allows (§VI): the envelope's bound")
    gravity: float = param(9.81, unit="m/s^2", lo=0.0, hi=20.0, doc="gravitational acceleration")
    strips: int = param(20, unit="", lo=1, hi=200, doc="blade-element strips per wing")


@dataclass(frozen=True)
class WingShape:
    """Chord c(r) at stations r measured from the stroke axis (piecewise linear)."""

    stations: tuple[float, ...]
    chords: tuple[float, ...]

    def validate(self, source: str) -> None:
        r = np.asarray(self.stations)
        c = np.asarray(self.chords)
        if r.size < 2 or r.size != c.size:
            raise ConfigError(source, "wing_chord", "needs at least two stations and one chord per station")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(c))):
            raise ConfigError(source, "wing_chord", "stations and chords must be finite")
        if r[0] < 0.0 or np.any(np.diff(r) <= 0.0):
            raise ConfigError(source, "wing_chord.stations_mm", "must start at or beyond the stroke axis and increase")
        if np.any(c < 0.0) or c.max() <= 0.0:
            raise ConfigError(source, "wing_chord.chords_mm", "must be non-negative and not all zero")

    def chord(self, r: np.ndarray) -> np.ndarray:
        return np.interp(r, self.stations, self.chords)

    def area(self) -> float:
        return float(np.trapezoid(self.chords, self.stations))

    def moment(self, k: int) -> float:
        """∫ c r^k dr over the table (the paper's C_1, C_2, C_3 for k = 0, 1, 2, Eq. 29)."""
        r = np.linspace(self.stations[0], self.stations[-1], 4001)
        return float(np.trapezoid(self.chord(r) * r ** k, r))


@dataclass(frozen=True)
class WingMass:
    """Mass properties of the right wing in its local frame."""

    span_cg: float      # CoM distance from the stroke axis along the span
    chord_cg: float     # CoM distance behind the leading-edge hinge line
    ixx: float
    iyy: float          # about the pitch axis direction, through the CoM
    izz: float
    iyz: float
    stroke_inertia: float   # about the stroke axis (reported: the sources quote it)
    pitch_inertia: float    # about the hinge line (reported)


def wing_mass_properties(shape: WingShape, mass: float, membrane: float, n: int = 2000) -> WingMass:
    """Integrate the wing over its chord table (midpoint rule along the span): a uniform
    membrane of the share ``membrane`` of the mass plus a leading-edge spar whose mass per
    span is proportional to the chord, so the spanwise distribution (stroke inertia) does
    not depend on the share and the chordwise one (pitch inertia) does."""
    r0, r1 = shape.stations[0], shape.stations[-1]
    dr = (r1 - r0) / n
    r = r0 + (np.arange(n) + 0.5) * dr
    c = shape.chord(r)
    area = float(np.sum(c) * dr)
    if mass == 0.0 or area == 0.0:
        return WingMass(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    sigma = mass / area
    # Per strip: ∫ dz = c, ∫ z dz = c²/2, ∫ z² dz = c³/3 (z behind the leading edge).
    m0 = sigma * np.sum(c) * dr
    my = sigma * np.sum(r * c) * dr
    myy = sigma * np.sum(r * r * c) * dr
    # Per strip: ∫ z dz = c²/2, ∫ z² dz = c³/3 behind the leading edge (the spar sits at z = 0).
    mz = membrane * sigma * np.sum(c * c / 2.0) * dr
    mzz = membrane * sigma * np.sum(c ** 3 / 3.0) * dr
    myz = membrane * sigma * np.sum(r * c * c / 2.0) * dr
    y_cg = my / m0
    z_cg = mz / m0
    # Local coordinates of a point: (0, r, -z); the inertia tensor about the CoM.
    iyy = mzz - m0 * z_cg ** 2            # about the pitch-axis direction
    izz = myy - m0 * y_cg ** 2
    ixx = iyy + izz                       # a lamina in the local y-z plane
    iyz = myz - m0 * y_cg * z_cg          # -∫ y_local z_local dm, z_local = -z
    return WingMass(span_cg=y_cg, chord_cg=z_cg, ixx=ixx, iyy=iyy, izz=izz, iyz=iyz,
                    stroke_inertia=myy, pitch_inertia=mzz)


@dataclass(frozen=True)
class RoboBeeModel:
    """Parameters, wing shape and the derived wing mass properties."""

    params: RoboBeeParams
    wing: WingShape

    @functools.cached_property
    def wing_mass(self) -> WingMass:
        return wing_mass_properties(self.wing, self.params.wing_mass, self.params.wing_membrane_fraction)

    @property
    def body_mass(self) -> float:
        return self.params.mass - 2.0 * self.params.wing_mass

    @property
    def period(self) -> float:
        """Wingbeat period T = 2π/ω_f [s]."""
        return 1.0 / self.params.flapping_frequency_hz

    def as_array(self, aerodynamics: bool = True, clamped: bool = False) -> np.ndarray:
        """The kernel's parameter vector. ``aerodynamics=False``: no aerodynamic forces or
        moments (the conservation checks); ``clamped``: the body is held at its velocity and
        rate while the wings flap (the clamped-robot experiments of §VIII)."""
        p = self.params
        wm = self.wing_mass
        n = p.strips
        r0, r1 = self.wing.stations[0], self.wing.stations[-1]
        dr = (r1 - r0) / n
        r = r0 + (np.arange(n) + 0.5) * dr
        scalars = [
            self.body_mass, p.inertia_xx, p.inertia_yy, p.inertia_zz, p.hinge_height,
            p.wing_mass, wm.span_cg, wm.chord_cg, wm.ixx, wm.iyy, wm.izz, wm.iyz,
            p.hinge_stiffness, p.air_density, p.lift_cl0, p.drag_cd0, p.drag_cd1,
            p.rotational_damping, p.cop_slope, p.cop_offset,
            2.0 * math.pi * p.actuator_frequency_hz, p.actuator_damping,
            2.0 * math.pi * p.flapping_frequency_hz, math.radians(p.deviation_offset_deg),
            math.radians(p.deviation_amplitude_deg), float(p.deviation_harmonic),
            math.radians(p.deviation_phase_deg), p.gravity, 1.0 if aerodynamics else 0.0, 1.0 if clamped else 0.0, float(n),
        ]
        assert len(scalars) == N_SCALAR_PARAMS
        return np.concatenate([np.array(scalars), r, self.wing.chord(r), np.full(n, dr)])


def load_model(path: str | Path) -> RoboBeeModel:
    """Load a parameter set (config/robobee/*.yaml): scalars plus ``wing_chord``."""
    source = str(path)
    data = dict(load_yaml(path))
    chord = data.pop("wing_chord", None)
    if not isinstance(chord, dict) or set(chord) != {"stations_mm", "chords_mm"}:
        raise ConfigError(source, "wing_chord", "expected a mapping with stations_mm and chords_mm lists")
    try:
        shape = WingShape(tuple(float(v) * 1e-3 for v in chord["stations_mm"]),
                          tuple(float(v) * 1e-3 for v in chord["chords_mm"]))
    except (TypeError, ValueError):
        raise ConfigError(source, "wing_chord", "stations_mm and chords_mm must be lists of numbers") from None
    shape.validate(source)
    params = build(RoboBeeParams, data, source)
    if params.wing_mass * 2.0 >= params.mass:
        raise ConfigError(source, "wing_mass", f"two wings of {params.wing_mass} kg outweigh the robot ({params.mass} kg)")
    return RoboBeeModel(params, shape)


def default_model() -> RoboBeeModel:
    """The shipped parameter set (config/robobee/robobee.yaml)."""
    return load_model(config_dir() / "robobee" / "robobee.yaml")


# --- kernels ---------------------------------------------------------------------------

@njit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit
def _wing_pose(side, phi, theta, psi, R, axis_dev, axis_pitch):
    """R = Rz(π) Rz(sφ) Rx(sθ) Ry(ψ) into ``R``; the deviation axis Rz(π)Rz(sφ) e_x and the
    pitch axis R e_y (both body frame) into ``axis_dev`` and ``axis_pitch``."""
    cf = math.cos(side * phi)
    sf = math.sin(side * phi)
    ct = math.cos(side * theta)
    st = math.sin(side * theta)
    cp = math.cos(psi)
    sp = math.sin(psi)
    # Rz(π) Rz(a) = Rz(a + π): cos → -cos, sin → -sin
    c = -cf
    s = -sf
    # A = Rz(a+π) Rx(sθ)
    a00 = c
    a01 = -s * ct
    a02 = s * st
    a10 = s
    a11 = c * ct
    a12 = -c * st
    a20 = 0.0
    a21 = st
    a22 = ct
    # R = A Ry(ψ), Ry = [[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]
    R[0, 0] = a00 * cp - a02 * sp
    R[0, 1] = a01
    R[0, 2] = a00 * sp + a02 * cp
    R[1, 0] = a10 * cp - a12 * sp
    R[1, 1] = a11
    R[1, 2] = a10 * sp + a12 * cp
    R[2, 0] = a20 * cp - a22 * sp
    R[2, 1] = a21
    R[2, 2] = a20 * sp + a22 * cp
    axis_dev[0] = c
    axis_dev[1] = s
    axis_dev[2] = 0.0
    axis_pitch[0] = R[0, 1]
    axis_pitch[1] = R[1, 1]
    axis_pitch[2] = R[2, 1]


@njit
def _solve_spd(M, b):
    """x with M x = b for the symmetric positive definite mass matrix (Cholesky, in place
    of M): LAPACK through numba costs ~0.5 µs of checks and copies per call here, and
    compile time in every loop the model is part of."""
    n = b.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        d = math.sqrt(s)
        M[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / d
    x = b.copy()
    for i in range(n):
        s = x[i]
        for k in range(i):
            s -= M[i, k] * x[k]
        x[i] = s / M[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= M[k, i] * x[k]
        x[i] = s / M[i, i]
    return x


@njit
def robobee_evaluate(x, cmd, p, xdot, y):
    """State derivative and outputs of the RoboBee (equations in the module docstring)."""
    n_strips = int(p[P_N_STRIPS])
    base = N_SCALAR_PARAMS
    g = p[P_G]
    d = p[P_HINGE_HEIGHT]
    mw = p[P_WING_MASS]
    aero_on = p[P_AERO_ON] != 0.0
    rho = p[P_RHO]
    wf = p[P_OMEGA_F]
    ww = p[P_OMEGA_W]
    zw = p[P_ZETA_W]
    phase = x[S_PHASE]

    # Actuator dynamics, Eq. (14): right wing takes the upper signs.
    drive = math.sin(phase)
    u_a = cmd[U_A]
    u_p = cmd[U_P]
    u_y = cmd[U_Y]
    u_r = cmd[U_R]
    phi_acc_r = 0.5 * (u_a + u_r) * drive - u_p + u_y - 2.0 * zw * ww * x[S_DPHI_R] - ww * ww * x[S_PHI_R]
    phi_acc_l = 0.5 * (u_a - u_r) * drive - u_p - u_y - 2.0 * zw * ww * x[S_DPHI_L] - ww * ww * x[S_PHI_L]

    # Stroke-plane deviation, Eq. (15), and its derivatives.
    nh = p[P_DEV_N]
    arg = nh * phase + p[P_DEV_PHASE]
    th_m = p[P_DEV_AMPLITUDE]
    theta_w = p[P_DEV_OFFSET] + th_m * math.cos(arg)
    theta_w_rate = -th_m * nh * wf * math.sin(arg)
    theta_w_acc = -th_m * nh * nh * wf * wf * math.cos(arg)

    # Body attitude: world-from-body rotation of the unit quaternion.
    qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22 = unit_attitude(x, S_X)
    # gravity in body coordinates: Rᵀ (0, 0, -g)
    gb0 = -g * r20
    gb1 = -g * r21
    gb2 = -g * r22

    vb0 = x[S_U]
    vb1 = x[S_V]
    vb2 = x[S_W]
    wb0 = x[S_P]
    wb1 = x[S_Q]
    wb2 = x[S_R]

    M = np.zeros((8, 8))
    rhs = np.zeros(8)
    R = np.empty((3, 3))
    axis_dev = np.empty(3)
    ep = np.empty(3)
    Iw = np.empty((3, 3))
    ij = np.empty((3, 8))       # I_w J_ω of the current wing
    fa0 = 0.0
    fa1 = 0.0
    fa2 = 0.0
    ta0 = 0.0
    ta1 = 0.0
    ta2 = 0.0
    fr0 = 0.0
    fr1 = 0.0
    fr2 = 0.0

    # Body: J_v = [I 0 0], J_ω = [0 I 0]; a_b = v̇_b + ω_b × v_b, α_b = ω̇_b.
    mb = p[P_BODY_MASS]
    ixx = p[P_IXX]
    iyy = p[P_IYY]
    izz = p[P_IZZ]
    for i in range(3):
        M[i, i] += mb
    M[3, 3] += ixx
    M[4, 4] += iyy
    M[5, 5] += izz
    c0, c1, c2 = _cross(wb0, wb1, wb2, vb0, vb1, vb2)
    rhs[0] += mb * (gb0 - c0)
    rhs[1] += mb * (gb1 - c1)
    rhs[2] += mb * (gb2 - c2)
    h0, h1, h2 = _cross(wb0, wb1, wb2, ixx * wb0, iyy * wb1, izz * wb2)
    rhs[3] -= h0
    rhs[4] -= h1
    rhs[5] -= h2

    for wing in range(2):
        side = 1.0 if wing == 0 else -1.0
        if wing == 0:
            phi = x[S_PHI_R]
            dphi = x[S_DPHI_R]
            ddphi = phi_acc_r
            psi = x[S_PSI_R]
            dpsi = x[S_DPSI_R]
        else:
            phi = x[S_PHI_L]
            dphi = x[S_DPHI_L]
            ddphi = phi_acc_l
            psi = x[S_PSI_L]
            dpsi = x[S_DPSI_L]
        col = 6 + wing
        _wing_pose(side, phi, theta_w, psi, R, axis_dev, ep)
        # Relative angular velocity (body frame): prescribed part sφ̇ e_z + sθ̇ e_x', plus ψ̇ e_p.
        wp0 = side * theta_w_rate * axis_dev[0]
        wp1 = side * theta_w_rate * axis_dev[1]
        wp2 = side * dphi
        wr0 = wp0 + dpsi * ep[0]
        wr1 = wp1 + dpsi * ep[1]
        wr2 = wp2 + dpsi * ep[2]
        # Its body-frame derivative without the ψ̈ e_p term:
        # sφ̈ e_z + sθ̈ e_x' + θ̇ φ̇ (e_z × e_x') + ψ̇ (ω_pres × e_p)
        zx0, zx1, zx2 = _cross(0.0, 0.0, 1.0, axis_dev[0], axis_dev[1], axis_dev[2])
        pe0, pe1, pe2 = _cross(wp0, wp1, wp2, ep[0], ep[1], ep[2])
        dw0 = side * theta_w_acc * axis_dev[0] + theta_w_rate * dphi * zx0 + dpsi * pe0
        dw1 = side * theta_w_acc * axis_dev[1] + theta_w_rate * dphi * zx1 + dpsi * pe1
        dw2 = side * ddphi + theta_w_rate * dphi * zx2 + dpsi * pe2
        # Total wing angular velocity and the bias of its angular acceleration:
        # α_i = ω̇_b + ψ̈ e_p + [ẇ_pres + ω_b × w_rel]
        om0 = wb0 + wr0
        om1 = wb1 + wr1
        om2 = wb2 + wr2
        bw0, bw1, bw2 = _cross(wb0, wb1, wb2, wr0, wr1, wr2)
        ba0 = dw0 + bw0
        ba1 = dw1 + bw1
        ba2 = dw2 + bw2

        # Wing CoM relative to A and G (local CoM (0, s l1, -h1)).
        l1 = side * p[P_WING_SPAN_CG]
        h1 = -p[P_WING_CHORD_CG]
        ra0 = R[0, 1] * l1 + R[0, 2] * h1
        ra1 = R[1, 1] * l1 + R[1, 2] * h1
        ra2 = R[2, 1] * l1 + R[2, 2] * h1
        rg0 = ra0
        rg1 = ra1
        rg2 = ra2 + d
        # Inertial velocity of the wing CoM: v_b + ω_b × r_G + w_rel × r_A.
        e0, e1, e2 = _cross(wb0, wb1, wb2, rg0, rg1, rg2)
        f0, f1, f2 = _cross(wr0, wr1, wr2, ra0, ra1, ra2)
        vi0 = vb0 + e0 + f0
        vi1 = vb1 + e1 + f1
        vi2 = vb2 + e2 + f2
        # Bias of its acceleration (all but v̇_b + ω̇_b × r_G + ψ̈ e_p × r_A):
        # ω_b × (w_rel × r_A) + ẇ_pres × r_A + w_rel × (w_rel × r_A) + ω_b × v_i
        k0, k1, k2 = _cross(wb0, wb1, wb2, f0, f1, f2)
        l0_, l1_, l2_ = _cross(dw0, dw1, dw2, ra0, ra1, ra2)
        m0_, m1_, m2_ = _cross(wr0, wr1, wr2, f0, f1, f2)
        n0, n1, n2 = _cross(wb0, wb1, wb2, vi0, vi1, vi2)
        bias0 = k0 + l0_ + m0_ + n0
        bias1 = k1 + l1_ + m1_ + n1
        bias2 = k2 + l2_ + m2_ + n2
        # Partial velocity of the CoM for ψ̇: e_p × r_A.
        pv0, pv1, pv2 = _cross(ep[0], ep[1], ep[2], ra0, ra1, ra2)
        # Inertia about the CoM in body coordinates: R I_local Rᵀ.
        for a in range(3):
            for b in range(3):
                Iw[a, b] = (R[a, 0] * p[P_WIXX] * R[b, 0]
                            + R[a, 1] * p[P_WIYY] * R[b, 1]
                            + R[a, 2] * p[P_WIZZ] * R[b, 2]
                            + side * p[P_WIYZ] * (R[a, 1] * R[b, 2] + R[a, 2] * R[b, 1]))

        # Mass matrix: m J_vᵀ J_v + J_ωᵀ I J_ω with J_v = [I, -[r_G]×, e_p × r_A],
        # J_ω = [0, I, e_p].
        jv = np.zeros((3, 8))
        jw = np.zeros((3, 8))
        jv[0, 0] = 1.0
        jv[1, 1] = 1.0
        jv[2, 2] = 1.0
        jv[0, 4] = rg2
        jv[0, 5] = -rg1
        jv[1, 3] = -rg2
        jv[1, 5] = rg0
        jv[2, 3] = rg1
        jv[2, 4] = -rg0
        jv[0, col] = pv0
        jv[1, col] = pv1
        jv[2, col] = pv2
        jw[0, 3] = 1.0
        jw[1, 4] = 1.0
        jw[2, 5] = 1.0
        jw[0, col] = ep[0]
        jw[1, col] = ep[1]
        jw[2, col] = ep[2]
        for k in range(3):
            for b in range(8):
                ij[k, b] = Iw[k, 0] * jw[0, b] + Iw[k, 1] * jw[1, b] + Iw[k, 2] * jw[2, b]
        for a in range(8):
            for b in range(8):
                acc = 0.0
                for k in range(3):
                    acc += mw * jv[k, a] * jv[k, b]
                    acc += jw[k, a] * ij[k, b]
                M[a, b] += acc

        # Generalized forces of gravity and the inertial bias.
        fc0 = mw * (gb0 - bias0)
        fc1 = mw * (gb1 - bias1)
        fc2 = mw * (gb2 - bias2)
        iwb0 = Iw[0, 0] * om0 + Iw[0, 1] * om1 + Iw[0, 2] * om2
        iwb1 = Iw[1, 0] * om0 + Iw[1, 1] * om1 + Iw[1, 2] * om2
        iwb2 = Iw[2, 0] * om0 + Iw[2, 1] * om1 + Iw[2, 2] * om2
        gy0, gy1, gy2 = _cross(om0, om1, om2, iwb0, iwb1, iwb2)
        mo0 = -(Iw[0, 0] * ba0 + Iw[0, 1] * ba1 + Iw[0, 2] * ba2) - gy0
        mo1 = -(Iw[1, 0] * ba0 + Iw[1, 1] * ba1 + Iw[1, 2] * ba2) - gy1
        mo2 = -(Iw[2, 0] * ba0 + Iw[2, 1] * ba1 + Iw[2, 2] * ba2) - gy2
        for a in range(8):
            rhs[a] += jv[0, a] * fc0 + jv[1, a] * fc1 + jv[2, a] * fc2
            rhs[a] += jw[0, a] * mo0 + jw[1, a] * mo1 + jw[2, a] * mo2
        # Hinge spring, internal between body and wing: only the ψ row (Eq. 11-12).
        rhs[col] -= p[P_KW] * psi

        if not aero_on:
            continue
        # Blade elements (§IV). Strip point Q on the hinge line at span r from the axis.
        cl0 = p[P_CL0]
        cd0 = p[P_CD0]
        cd1 = p[P_CD1]
        damp_sum = 0.0
        for j in range(n_strips):
            rs = p[base + j]
            chord = p[base + n_strips + j]
            dr = p[base + 2 * n_strips + j]
            damp_sum += chord * chord * chord * chord * 0.25 * dr
            qa0 = R[0, 1] * side * rs
            qa1 = R[1, 1] * side * rs
            qa2 = R[2, 1] * side * rs
            e0, e1, e2 = _cross(wb0, wb1, wb2, qa0, qa1, qa2 + d)
            f0, f1, f2 = _cross(wr0, wr1, wr2, qa0, qa1, qa2)
            vq0 = vb0 + e0 + f0
            vq1 = vb1 + e1 + f1
            vq2 = vb2 + e2 + f2
            # local components: normal (local x) and chordwise toward the trailing edge (-z)
            vn = R[0, 0] * vq0 + R[1, 0] * vq1 + R[2, 0] * vq2
            vc = -(R[0, 2] * vq0 + R[1, 2] * vq1 + R[2, 2] * vq2)
            speed2 = vq0 * vq0 + vq1 * vq1 + vq2 * vq2
            inplane2 = vn * vn + vc * vc
            if inplane2 == 0.0:
                continue
            inplane = math.sqrt(inplane2)
            alpha = math.atan2(abs(vn), abs(vc))
            qdyn = 0.5 * rho * speed2 * chord * dr
            # sin 2α and cos 2α from the velocity components (no further transcendentals)
            cl = cl0 * 2.0 * abs(vn) * abs(vc) / inplane2
            cd = cd0 - cd1 * (vc * vc - vn * vn) / inplane2
            # In the (normal, chord) plane: drag against (vn, vc); lift normal to it, on the
            # side of the normal force -sign(vn) e_n.
            dn = -vn / inplane
            dc = -vc / inplane
            sgn = -1.0 if vn > 0.0 else 1.0
            # unit vector perpendicular to (dn, dc) with positive normal component sgn
            ln_ = dc
            lc = -dn
            if ln_ * sgn < 0.0:
                ln_ = -ln_
                lc = -lc
            fn = qdyn * (cl * ln_ + cd * dn)
            fc = qdyn * (cl * lc + cd * dc)
            # body-frame force: fn along local x, fc along local -z
            fb0 = R[0, 0] * fn - R[0, 2] * fc
            fb1 = R[1, 0] * fn - R[1, 2] * fc
            fb2 = R[2, 0] * fn - R[2, 2] * fc
            # centre of pressure behind the leading edge, Eq. (33)
            zcp = (p[P_COP_SLOPE] * alpha / math.pi + p[P_COP_OFFSET]) * chord
            pa0 = qa0 - R[0, 2] * zcp
            pa1 = qa1 - R[1, 2] * zcp
            pa2 = qa2 - R[2, 2] * zcp
            t0, t1, t2 = _cross(pa0, pa1, pa2 + d, fb0, fb1, fb2)
            s0, s1, s2 = _cross(pa0, pa1, pa2, fb0, fb1, fb2)
            rhs[0] += fb0
            rhs[1] += fb1
            rhs[2] += fb2
            rhs[3] += t0
            rhs[4] += t1
            rhs[5] += t2
            rhs[col] += ep[0] * s0 + ep[1] * s1 + ep[2] * s2
            fa0 += fb0
            fa1 += fb1
            fa2 += fb2
            if wing == 0:
                fr0 += fb0
                fr1 += fb1
                fr2 += fb2
            ta0 += t0
            ta1 += t1
            ta2 += t2
        # Rotational damping about the pitch axis, Eq. (34).
        ws = om0 * ep[0] + om1 * ep[1] + om2 * ep[2]
        mrd = -0.5 * rho * p[P_CRD] * ws * abs(ws) * damp_sum
        rhs[3] += mrd * ep[0]
        rhs[4] += mrd * ep[1]
        rhs[5] += mrd * ep[2]
        rhs[col] += mrd
        ta0 += mrd * ep[0]
        ta1 += mrd * ep[1]
        ta2 += mrd * ep[2]

    if p[P_CLAMPED] != 0.0:
        # Body accelerations held at zero: only the two hinge rows remain.
        acc = np.zeros(8)
        det = M[6, 6] * M[7, 7] - M[6, 7] * M[7, 6]
        acc[6] = (rhs[6] * M[7, 7] - M[6, 7] * rhs[7]) / det
        acc[7] = (M[6, 6] * rhs[7] - M[7, 6] * rhs[6]) / det
    else:
        acc = _solve_spd(M, rhs)

    xdot[S_PHI_R] = x[S_DPHI_R]
    xdot[S_PHI_L] = x[S_DPHI_L]
    xdot[S_DPHI_R] = phi_acc_r
    xdot[S_DPHI_L] = phi_acc_l
    xdot[S_PSI_R] = x[S_DPSI_R]
    xdot[S_PSI_L] = x[S_DPSI_L]
    xdot[S_DPSI_R] = acc[6]
    xdot[S_DPSI_L] = acc[7]
    # Position: world velocity R v_b; attitude: q̇ = ½ q ⊗ (0, ω_b).
    body_kinematics(x, xdot, S_X, qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    for i in range(3):
        xdot[S_U + i] = acc[i]
        xdot[S_P + i] = acc[3 + i]
    xdot[S_PHASE] = wf

    body_outputs(x, y, S_X, r00, r10, r20, r21, r22)
    # Specific force at G: its inertial acceleration minus gravity, body frame.
    c0, c1, c2 = _cross(wb0, wb1, wb2, vb0, vb1, vb2)
    y[out.OUT_FORCE_X] = acc[0] + c0 - gb0
    y[out.OUT_FORCE_Y] = acc[1] + c1 - gb1
    y[out.OUT_FORCE_Z] = acc[2] + c2 - gb2
    y[out.OUT_FLAP_FREQ] = wf / (2.0 * math.pi)
    y[out.OUT_FLAP_PHASE] = phase
    y[Y_STROKE_R] = x[S_PHI_R]
    y[Y_STROKE_L] = x[S_PHI_L]
    y[Y_PITCH_R] = x[S_PSI_R]
    y[Y_PITCH_L] = x[S_PSI_L]
    y[Y_FORCE] = fa0
    y[Y_FORCE + 1] = fa1
    y[Y_FORCE + 2] = fa2
    y[Y_TORQUE] = ta0
    y[Y_TORQUE + 1] = ta1
    y[Y_TORQUE + 2] = ta2
    y[Y_FORCE_RIGHT] = fr0
    y[Y_FORCE_RIGHT + 1] = fr1
    y[Y_FORCE_RIGHT + 2] = fr2


@njit
def robobee_step(x, cmd, p, period, n_sub, work, y_scratch):
    """One control period of RK4 (``Plant.step``)."""
    rk4_integrate(robobee_evaluate, x, cmd, p, period, n_sub, work, y_scratch)


@njit
def robobee_flow(x, cmd, p, step, n_steps, work, y_scratch, record_every, states):
    """Fixed-step flight at a constant input (``Plant.flow``)."""
    fixed_step_flow(robobee_evaluate, x, cmd, p, step, n_steps, work, y_scratch, record_every, states)


@njit
def robobee_mix(pitch_cmd, thrust_cmd, cmd):
    """The generic pitch/thrust interface: amplitude = thrust, pitch bias = pitch."""
    cmd[U_A] = thrust_cmd
    cmd[U_P] = pitch_cmd
    cmd[U_Y] = 0.0
    cmd[U_R] = 0.0


def RoboBeePlant(model: RoboBeeModel | None = None, aerodynamics: bool = True,
                 clamped: bool = False) -> Plant:
    """The RoboBee as a :class:`Plant` (the shipped parameters by default; the flags as in
    :meth:`RoboBeeModel.as_array`)."""
    model = default_model() if model is None else model
    return Plant(
        name="robobee",
        kind=PLANT_ROBOBEE,
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        extra_output_names=EXTRA_OUTPUT_NAMES,
        params=model.as_array(aerodynamics, clamped),
        evaluate=robobee_evaluate,
        mix=robobee_mix,
        step=robobee_step,
        flow=robobee_flow,
        record=model,
    )


def initial_state(model: RoboBeeModel, u_amplitude: float = 0.0, u_pitch: float = 0.0) -> np.ndarray:
    """Upright at the origin, at rest, the wings on the actuator's steady periodic stroke
    for a symmetric input (Eq. 14's particular solution at drive phase 0), pitch 0."""
    p = model.params
    ww = 2.0 * math.pi * p.actuator_frequency_hz
    wf = 2.0 * math.pi * p.flapping_frequency_hz
    z = complex(ww * ww - wf * wf, 2.0 * p.actuator_damping * ww * wf)
    # φ = Im(A e^{iωt}) with A = (u_a/2)/z, plus the static bias -u_p/ω_w².
    amp = 0.5 * u_amplitude / z
    x = np.zeros(N_STATE)
    phi0 = amp.imag - u_pitch / (ww * ww)
    dphi0 = (amp * 1j * wf).imag
    x[S_PHI_R] = x[S_PHI_L] = phi0
    x[S_DPHI_R] = x[S_DPHI_L] = dphi0
    x[S_QW] = 1.0
    return x


def stroke_amplitude(model: RoboBeeModel, u_amplitude: float) -> float:
    """Steady stroke amplitude of Eq. (14) for an amplitude input [rad]."""
    p = model.params
    ww = 2.0 * math.pi * p.actuator_frequency_hz
    wf = 2.0 * math.pi * p.flapping_frequency_hz
    return 0.5 * abs(u_amplitude) / abs(complex(ww * ww - wf * wf, 2.0 * p.actuator_damping * ww * wf))


def _quat_matrix(x: np.ndarray) -> np.ndarray:
    w, i, j, k = x[S_QW:S_QZ + 1] / np.linalg.norm(x[S_QW:S_QZ + 1])
    return np.array([
        [1 - 2 * (j * j + k * k), 2 * (i * j - w * k), 2 * (i * k + w * j)],
        [2 * (i * j + w * k), 1 - 2 * (i * i + k * k), 2 * (j * k - w * i)],
        [2 * (i * k - w * j), 2 * (j * k + w * i), 1 - 2 * (i * i + j * j)],
    ])


def mechanical_state(model: RoboBeeModel, x: np.ndarray) -> dict[str, np.ndarray | float]:
    """World-frame linear momentum, angular momentum about the world origin, kinetic and
    potential energy (gravity and hinge springs) of the three bodies at state ``x``: the
    quantities the conservation checks hold the kernel to (docs/robobee.md). Uses the
    kernel's own wing pose, nothing of its equations of motion."""
    p = model.params
    wm = model.wing_mass
    Rwb = _quat_matrix(x)
    pos = x[S_X:S_Z + 1]
    vb = x[S_U:S_W + 1]
    wb = x[S_P:S_R + 1]
    ib = np.diag([p.inertia_xx, p.inertia_yy, p.inertia_zz])
    mb = model.body_mass
    lin = Rwb @ (mb * vb)
    ang = np.cross(pos, lin) + Rwb @ (ib @ wb)
    kinetic = 0.5 * mb * vb @ vb + 0.5 * wb @ ib @ wb
    potential = mb * p.gravity * pos[2]
    theta_w = math.radians(p.deviation_offset_deg) + math.radians(p.deviation_amplitude_deg) * math.cos(
        p.deviation_harmonic * x[S_PHASE] + math.radians(p.deviation_phase_deg))
    theta_rate = -math.radians(p.deviation_amplitude_deg) * p.deviation_harmonic * 2 * math.pi * \
        p.flapping_frequency_hz * math.sin(p.deviation_harmonic * x[S_PHASE] + math.radians(p.deviation_phase_deg))
    for side, (phi, dphi, psi, dpsi) in ((1.0, x[[S_PHI_R, S_DPHI_R, S_PSI_R, S_DPSI_R]]),
                                         (-1.0, x[[S_PHI_L, S_DPHI_L, S_PSI_L, S_DPSI_L]])):
        R = np.empty((3, 3))
        axis_dev = np.empty(3)
        ep = np.empty(3)
        _wing_pose(side, phi, theta_w, psi, R, axis_dev, ep)
        w_rel = side * dphi * np.array([0.0, 0.0, 1.0]) + side * theta_rate * axis_dev + dpsi * ep
        r_a = R @ np.array([0.0, side * wm.span_cg, -wm.chord_cg])
        r_g = r_a + np.array([0.0, 0.0, p.hinge_height])
        v = vb + np.cross(wb, r_g) + np.cross(w_rel, r_a)
        omega = wb + w_rel
        local = np.array([[wm.ixx, 0.0, 0.0], [0.0, wm.iyy, side * wm.iyz], [0.0, side * wm.iyz, wm.izz]])
        iw = R @ local @ R.T
        m = p.wing_mass
        lin_w = Rwb @ (m * v)
        lin = lin + lin_w
        ang = ang + np.cross(pos + Rwb @ r_g, lin_w) + Rwb @ (iw @ omega)
        kinetic += 0.5 * m * v @ v + 0.5 * omega @ iw @ omega
        potential += m * p.gravity * (pos + Rwb @ r_g)[2] + 0.5 * p.hinge_stiffness * psi ** 2
    return {"linear_momentum": lin, "angular_momentum": ang, "kinetic": float(kinetic),
            "potential": float(potential)}
