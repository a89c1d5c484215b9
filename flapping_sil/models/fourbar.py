"""The four-bar hovering robot: wingbeat-resolved 6-DOF body with blade-element wings
(Vejdani et al. §3-4, Table 1).

Bodies: the robot body (six degrees of freedom) and two wings whose flapping follows the
commanded wingbeat exactly: the motors drive each wing through its four-bar linkage (§2)
and are speed-controlled to the profile of §5.1 (models/fourbar_wingbeat.py), so the
flapping angle is prescribed, not integrated. The paper's Table 1 gives the body's mass
and inertia and no wing mass: the wings are taken massless here (their inertial reaction
on the body is left out; docs/fourbar.md §5 discusses it). Each wing's rotation about its
span is passive and constant at ±45° within a stroke (§3: ‖θ_L‖ = ‖θ_R‖ = 45°), the
leading edge ahead, flipping at stroke reversal.

Frames (flapping_sil.frames): body FLU with z normal to the stroke plane (the lift
direction in hover), world ENU. Each wing turns about the body's z axis through its
shoulder; σ > 0 sweeps a wing forward. The wingbeat module's flapping angle φ is the
rocker's (the downstroke runs from +φ₀ to −φ₀ there); the wing gear is mounted so that
the downstroke sweeps the wing forward, σ = −φ, as in hovering insects and birds.
Right wing (s = +1) and left wing (s = −1), at sweep σ:

    span direction     e_s = (sin σ, −s cos σ, 0)
    stroke direction   e_t = (cos σ, s sin σ, 0)      (∂e_s/∂σ: the wing's motion for σ̇ > 0)
    flapping rate      ω_f = s σ̇ ẑ
    chord, leading edge to trailing edge, on a stroke moving along ±e_t:
                       ĉ = ∓cos θ_w e_t − sin θ_w ẑ    (trailing edge behind and below)

Aerodynamics (§4): N equal-width strips per wing; strip j's force acts at its
quarter-chord point P = shoulder + r_j e_s + (c/4 − x_h) ĉ (x_h: the pitch axis behind the
leading edge), with the point's velocity v_P = v_b + ω_b × P + ω_f × (P − shoulder) in
still air. With v_c = v_P·ĉ and v_n = v_P·n̂ (n̂ = e_s × ĉ), the effective angle of attack
is α = atan(|v_n| / |v_c|) and

    ΔL = ½ ρ C_l U² c Δr,   C_l = C_l0 sin 2α      (normal to the in-plane velocity, on
    ΔD = ½ ρ C_d U² c Δr,   C_d = C_d0 (1 − cos 2α)  the side the flow pushes the plate)

with U = |v_P| the strip's airspeed (§4's U_G) and C_l0 = C_d0 = 1.75 (the paper's [13]).

Equations of motion (Eq. 3 with prescribed, massless wings): Newton-Euler about the
centre of mass, m (v̇ + ω × v) = F_aero + m Rᵀ g, I ω̇ + ω × I ω = M_aero, ṗ = R v,
q̇ = ½ q ⊗ (0, ω). Time enters through the drive phase 2π τ/T (τ: time into the
wingbeat), kept as the last state so the kernel is autonomous like every plant's; the
command is the paper's control vector u = (t_R1, t_R2, t_R3, t_R4, t_L1, t_L3).

:func:`fourbar_wingbeat` integrates exactly one wingbeat with RK4 steps aligned to the
kinks of both wings' velocity profiles, so the wingbeat map is smooth in u and x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flapping_sil._jit import njit
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.models import plant as out
from flapping_sil.models.integrators import fixed_step_flow, new_work, rk4_integrate
from flapping_sil.models.plant import N_RIGID_BODY_OUTPUTS, PLANT_FOURBAR, Plant
from flapping_sil.models.rigid_body import body_kinematics, body_outputs, unit_attitude
from flapping_sil.paths import config_dir

__all__ = ["FourBarModel", "FourBarParams", "FourBarPlant", "INPUT_NAMES", "STATE_NAMES", "default_model",
           "check_control", "fourbar_evaluate", "fly_wingbeat", "hover_state", "load_model", "piece_edges",
           "outputs_at", "step_times", "symmetric_control", "wingbeat_history"]

FloatArray = NDArray[np.float64]

STATE_NAMES = ("x", "y", "z", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r", "drive_phase")
(S_X, S_Y, S_Z, S_QW, S_QX, S_QY, S_QZ, S_U, S_V, S_W, S_P, S_Q, S_R, S_PHASE) = range(14)
N_STATE = 14

#: The paper's control vector (§5.1), segment durations in seconds.
INPUT_NAMES = ("t_R1", "t_R2", "t_R3", "t_R4", "t_L1", "t_L3")

EXTRA_OUTPUT_NAMES = ("sweep_right", "sweep_left", "sweep_rate_right", "sweep_rate_left",
                      "aero_force_x", "aero_force_y", "aero_force_z",
                      "aero_torque_x", "aero_torque_y", "aero_torque_z")
Y_SWEEP_R = N_RIGID_BODY_OUTPUTS
Y_SWEEP_L = N_RIGID_BODY_OUTPUTS + 1
Y_SWEEP_RATE_R = N_RIGID_BODY_OUTPUTS + 2
Y_SWEEP_RATE_L = N_RIGID_BODY_OUTPUTS + 3
Y_FORCE = N_RIGID_BODY_OUTPUTS + 4     # 3 components, body frame
Y_TORQUE = N_RIGID_BODY_OUTPUTS + 7    # 3 components, about the centre of mass, body frame

(P_MASS, P_IXX, P_IYY, P_IZZ, P_SPAN, P_CHORD, P_PHI0, P_WING_PITCH, P_SHOULDER_Y, P_SHOULDER_Z,
 P_CP_OFFSET, P_RHO, P_CL0, P_CD0, P_G, P_AERO_ON, P_N_STRIPS) = range(17)
N_PARAMS = 17


@dataclass(frozen=True)
class FourBarParams:
    """Scalar parameters, SI units (sources in config/fourbar/fourbar.yaml)."""

    mass: float = param(8.7e-3, unit="kg", lo=0.0, lo_open=True, hi=1.0, doc="m_b: robot mass (Table 1)")
    inertia_xx: float = param(20e-6, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-2, doc="roll inertia (Table 1)")
    inertia_yy: float = param(5e-6, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-2, doc="pitch inertia (Table 1)")
    inertia_zz: float = param(20e-6, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-2, doc="yaw inertia (Table 1)")
    wing_length: float = param(0.075, unit="m", lo=0.0, lo_open=True, hi=1.0, doc="S: wing length (Table 1)")
    wing_chord: float = param(0.03, unit="m", lo=0.0, lo_open=True, hi=1.0, doc="c: wing chord (Table 1)")
    flap_half_range_deg: float = param(70.0, unit="deg", lo=0.0, lo_open=True, hi=89.0,
                                       doc="φ₀: half the flapping range the linkage imposes (Table 1, §5.1)")
    wing_pitch_deg: float = param(45.0, unit="deg", lo=0.0, hi=90.0,
                                  doc="θ_w: the passive wing rotation, constant within a stroke (§3)")
    shoulder_offset: float = param(0.0, unit="m", lo=0.0, hi=0.1,
                                   doc="each shoulder's distance from the body's x-z plane")
    shoulder_height: float = param(0.0, unit="m", lo=-0.1, hi=0.1,
                                   doc="the stroke plane's height above the centre of mass")
    pitch_axis_chord: float = param(0.0, unit="", lo=0.0, hi=1.0,
                                    doc="the wing's rotation axis behind the leading edge, as a share of the chord")
    pressure_centre_chord: float = param(0.25, unit="", lo=0.0, hi=1.0,
                                         doc="where each strip's force acts, behind the leading edge (§4: 1/4)")
    air_density: float = param(1.2, unit="kg/m^3", lo=0.0, hi=2.0, doc="ρ (Table 1)")
    lift_cl0: float = param(1.75, unit="", lo=0.0, hi=5.0, doc="C_l = C_l0 sin 2α (§4)")
    drag_cd0: float = param(1.75, unit="", lo=0.0, hi=5.0, doc="C_d = C_d0 (1 − cos 2α) (§4)")
    gravity: float = param(9.81, unit="m/s^2", lo=0.0, hi=20.0, doc="gravitational acceleration")
    strips: int = param(10, unit="", lo=1, hi=200, doc="N: blade-element strips per wing (§4)")


@dataclass(frozen=True)
class FourBarModel:
    """A parameter set and the kernel vector it makes."""

    params: FourBarParams

    @property
    def phi0(self) -> float:
        return math.radians(self.params.flap_half_range_deg)

    @property
    def weight(self) -> float:
        return self.params.mass * self.params.gravity

    def as_array(self, aerodynamics: bool = True) -> FloatArray:
        """The kernel's parameter vector; ``aerodynamics=False`` removes every aerodynamic
        force and moment (the free-fall and conservation checks)."""
        p = self.params
        cp = (p.pressure_centre_chord - p.pitch_axis_chord) * p.wing_chord
        vec = [p.mass, p.inertia_xx, p.inertia_yy, p.inertia_zz, p.wing_length, p.wing_chord, self.phi0,
               math.radians(p.wing_pitch_deg), p.shoulder_offset, p.shoulder_height, cp, p.air_density,
               p.lift_cl0, p.drag_cd0, p.gravity, 1.0 if aerodynamics else 0.0, float(p.strips)]
        assert len(vec) == N_PARAMS
        return np.array(vec)


def load_model(path: str | Path) -> FourBarModel:
    """Load a parameter set (config/fourbar/*.yaml)."""
    source = str(path)
    params = build(FourBarParams, load_yaml(path), source)
    if params.pressure_centre_chord < params.pitch_axis_chord:
        raise ConfigError(source, "pressure_centre_chord", "the forces act behind the wing's rotation axis "
                          f"(got {params.pressure_centre_chord} < pitch_axis_chord {params.pitch_axis_chord})")
    return FourBarModel(params)


def default_model() -> FourBarModel:
    """The shipped parameter set (config/fourbar/fourbar.yaml)."""
    return load_model(config_dir() / "fourbar" / "fourbar.yaml")


def symmetric_control(period: float, downstroke_share: float = 0.5) -> FloatArray:
    """The control vector of a symmetric wingbeat: both wings alike, each stroke's peak
    rate at its middle, the downstroke taking ``downstroke_share`` of ``period``."""
    down = downstroke_share * period
    up = period - down
    return np.array([0.5 * down, 0.5 * down, 0.5 * up, 0.5 * up, 0.5 * down, 0.5 * up])


def hover_state() -> FloatArray:
    """Level at the origin, at rest, at the start of a downstroke."""
    x = np.zeros(N_STATE)
    x[S_QW] = 1.0
    return x


# --- kernels ---------------------------------------------------------------------------

@njit
def _sweep(t1, t2, t3, t4, phi0, tau):
    """(σ, σ̇, +1 on the downstroke / −1 on the upstroke) of one wing ``tau`` into its
    wingbeat (fourbar_wingbeat.wing_motion with σ = −φ: the downstroke sweeps forward
    from −φ₀ to +φ₀, its peak rate 4φ₀/(t₁+t₂) after t₁)."""
    w0 = 4.0 * phi0 / (t1 + t2)
    w1 = -4.0 * phi0 / (t3 + t4)
    if tau < t1:
        a = w0 / t1
        return -phi0 + 0.5 * a * tau * tau, a * tau, 1.0
    tau -= t1
    if tau < t2:
        a = w0 / t2
        return -phi0 + 0.5 * w0 * t1 + w0 * tau - 0.5 * a * tau * tau, w0 - a * tau, 1.0
    tau -= t2
    if tau < t3:
        a = w1 / t3
        return phi0 + 0.5 * a * tau * tau, a * tau, -1.0
    tau = min(tau - t3, t4)
    a = w1 / t4
    return phi0 + 0.5 * w1 * t3 + w1 * tau - 0.5 * a * tau * tau, w1 - a * tau, -1.0


@njit
def fourbar_evaluate(x, cmd, p, xdot, y):
    """State derivative and outputs of the four-bar robot (module docstring)."""
    mass = p[P_MASS]
    ixx = p[P_IXX]
    iyy = p[P_IYY]
    izz = p[P_IZZ]
    g = p[P_G]
    phi0 = p[P_PHI0]
    n_strips = int(p[P_N_STRIPS])
    dr = p[P_SPAN] / n_strips
    chord = p[P_CHORD]
    cpo = p[P_CP_OFFSET]
    ct = math.cos(p[P_WING_PITCH])
    st = math.sin(p[P_WING_PITCH])
    half_rho = 0.5 * p[P_RHO]
    cl0 = p[P_CL0]
    cd0 = p[P_CD0]

    # The commanded wingbeat (§5.1): right (u0..u3), left (u4, derived, u5, derived).
    period = cmd[0] + cmd[1] + cmd[2] + cmd[3]
    two_pi = 2.0 * math.pi
    phase = x[S_PHASE] % two_pi
    tau = phase / two_pi * period

    qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22 = unit_attitude(x, S_X)
    vb0 = x[S_U]
    vb1 = x[S_V]
    vb2 = x[S_W]
    wb0 = x[S_P]
    wb1 = x[S_Q]
    wb2 = x[S_R]

    fa0 = 0.0
    fa1 = 0.0
    fa2 = 0.0
    ta0 = 0.0
    ta1 = 0.0
    ta2 = 0.0
    for wing in range(2):
        s = 1.0 if wing == 0 else -1.0
        if wing == 0:
            sig, sig_rate, stroke = _sweep(cmd[0], cmd[1], cmd[2], cmd[3], phi0, tau)
            y[Y_SWEEP_R] = sig
            y[Y_SWEEP_RATE_R] = sig_rate
        else:
            sig, sig_rate, stroke = _sweep(cmd[4], cmd[0] + cmd[1] - cmd[4], cmd[5], cmd[2] + cmd[3] - cmd[5],
                                           phi0, tau)
            y[Y_SWEEP_L] = sig
            y[Y_SWEEP_RATE_L] = sig_rate
        if p[P_AERO_ON] == 0.0:
            continue
        # The passive rotation flips at a stroke reversal, the wing at rest. A seventh
        # command element (the kink-aligned integrator's) names the stroke of the piece
        # being integrated, so each side of the reversal sees its own orientation. Without
        # it, the force at a reversal is the mean of the two orientations, so a step that
        # ends there does not depend on which side rounding puts the drive phase.
        n_conf = 1
        if cmd.shape[0] > 6:
            stroke = cmd[6]
        else:
            t_rev = cmd[0] + cmd[1]
            if abs(tau - t_rev) <= 1e-9 * period or tau <= 1e-9 * period or tau >= (1.0 - 1e-9) * period:
                n_conf = 2
        cs = math.cos(sig)
        ss = math.sin(sig)
        es0 = ss
        es1 = -s * cs
        et0 = cs
        et1 = s * ss
        sh1 = -s * p[P_SHOULDER_Y]
        sh2 = p[P_SHOULDER_Z]
        wf = s * sig_rate
        for conf in range(n_conf):
            weight = 1.0 / n_conf
            direction = stroke if n_conf == 1 else (1.0 if conf == 0 else -1.0)
            # chord from the leading edge to the trailing edge (z component -sin θ_w)
            cc0 = -direction * ct * et0
            cc1 = -direction * ct * et1
            cc2 = -st
            # n = e_s × ĉ (e_s has no z component)
            n0 = es1 * cc2
            n1 = -es0 * cc2
            n2 = es0 * cc1 - es1 * cc0
            for j in range(n_strips):
                r = (j + 0.5) * dr
                # quarter-chord point relative to the shoulder, then to the centre of mass
                d0 = r * es0 + cpo * cc0
                d1 = r * es1 + cpo * cc1
                d2 = cpo * cc2
                p0 = d0
                p1 = d1 + sh1
                p2 = d2 + sh2
                # v_b + ω_b × P + ω_f ẑ × d
                v0 = vb0 + wb1 * p2 - wb2 * p1 - wf * d1
                v1 = vb1 + wb2 * p0 - wb0 * p2 + wf * d0
                v2 = vb2 + wb0 * p1 - wb1 * p0
                vc = v0 * cc0 + v1 * cc1 + v2 * cc2
                vn = v0 * n0 + v1 * n1 + v2 * n2
                inplane2 = vc * vc + vn * vn
                if inplane2 == 0.0:
                    continue
                inplane = math.sqrt(inplane2)
                speed2 = v0 * v0 + v1 * v1 + v2 * v2
                q = weight * half_rho * speed2 * chord * dr
                # sin 2α = 2|v_n||v_c|/|v|², 1 − cos 2α = 2 v_n²/|v|² (in-plane components)
                cl = cl0 * 2.0 * abs(vn) * abs(vc) / inplane2
                cd = cd0 * 2.0 * vn * vn / inplane2
                # In the (ĉ, n̂) plane: drag against (v_c, v_n); lift normal to it, on the
                # side of the plate's normal force, −sign(v_n) n̂.
                dc = -vc / inplane
                dn = -vn / inplane
                lc = -dn
                ln_ = dc
                if (ln_ > 0.0) == (vn > 0.0):
                    lc = -lc
                    ln_ = -ln_
                fc = q * (cl * lc + cd * dc)
                fn = q * (cl * ln_ + cd * dn)
                f0 = fc * cc0 + fn * n0
                f1 = fc * cc1 + fn * n1
                f2 = fc * cc2 + fn * n2
                fa0 += f0
                fa1 += f1
                fa2 += f2
                ta0 += p1 * f2 - p2 * f1
                ta1 += p2 * f0 - p0 * f2
                ta2 += p0 * f1 - p1 * f0

    # Newton-Euler about the centre of mass, body frame.
    gb0 = -g * r20
    gb1 = -g * r21
    gb2 = -g * r22
    ax = fa0 / mass
    ay = fa1 / mass
    az = fa2 / mass
    body_kinematics(x, xdot, S_X, qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    xdot[S_U] = ax + gb0 - (wb1 * vb2 - wb2 * vb1)
    xdot[S_V] = ay + gb1 - (wb2 * vb0 - wb0 * vb2)
    xdot[S_W] = az + gb2 - (wb0 * vb1 - wb1 * vb0)
    xdot[S_P] = (ta0 - (iyy - izz) * wb1 * wb2) / ixx
    xdot[S_Q] = (ta1 - (izz - ixx) * wb2 * wb0) / iyy
    xdot[S_R] = (ta2 - (ixx - iyy) * wb0 * wb1) / izz
    xdot[S_PHASE] = two_pi / period

    body_outputs(x, y, S_X, r00, r10, r20, r21, r22)
    # massless wings: the specific force is the aerodynamic force per unit mass
    y[out.OUT_FORCE_X] = ax
    y[out.OUT_FORCE_Y] = ay
    y[out.OUT_FORCE_Z] = az
    y[out.OUT_FLAP_FREQ] = 1.0 / period
    y[out.OUT_FLAP_PHASE] = phase
    y[Y_FORCE] = fa0
    y[Y_FORCE + 1] = fa1
    y[Y_FORCE + 2] = fa2
    y[Y_TORQUE] = ta0
    y[Y_TORQUE + 1] = ta1
    y[Y_TORQUE + 2] = ta2


@njit
def fourbar_wingbeat(x, cmd, p, steps_per_piece, work, y_scratch, record, states):
    """One whole wingbeat of RK4 from drive phase 0, in place: the wingbeat is cut at every
    kink of both wings' velocity profiles (t_R1, t_L1, the reversal, t_R3, t_L3 after it)
    and each of the six pieces takes ``steps_per_piece`` equal steps, so the flow is smooth
    within every step and each piece sees its own stroke's wing orientation. Ends at drive phase 0 of the next wingbeat. With ``record`` the
    state after every step goes into ``states`` (6 × steps_per_piece rows; a piece of
    zero length repeats its start)."""
    down = cmd[0] + cmd[1]
    period = down + cmd[2] + cmd[3]
    a = min(cmd[0], cmd[4])
    b = max(cmd[0], cmd[4])
    c = down + min(cmd[2], cmd[5])
    d = down + max(cmd[2], cmd[5])
    edges = (0.0, a, b, down, c, d, period)
    # the command with the stroke of the piece appended (fourbar_evaluate)
    piece_cmd = np.empty(7)
    piece_cmd[:6] = cmd[:6]
    x[S_PHASE] = 0.0
    row = 0
    for k in range(6):
        h = (edges[k + 1] - edges[k]) / steps_per_piece
        piece_cmd[6] = 1.0 if k < 3 else -1.0
        for _ in range(steps_per_piece):
            if h > 0.0:
                rk4_integrate(fourbar_evaluate, x, piece_cmd, p, h, 1, work, y_scratch)
            if record:
                states[row, :] = x
            row += 1
    x[S_PHASE] = 0.0
    if record:
        states[row - 1, S_PHASE] = 0.0


@njit
def fourbar_step(x, cmd, p, period, n_sub, work, y_scratch):
    """One control period of RK4 (``Plant.step``)."""
    rk4_integrate(fourbar_evaluate, x, cmd, p, period, n_sub, work, y_scratch)


@njit
def fourbar_flow(x, cmd, p, step, n_steps, work, y_scratch, record_every, states):
    """Fixed-step flight at a constant command (``Plant.flow``)."""
    fixed_step_flow(fourbar_evaluate, x, cmd, p, step, n_steps, work, y_scratch, record_every, states)


@njit
def fourbar_mix(pitch_cmd, thrust_cmd, cmd):
    """The generic pitch/thrust interface has no meaning for a wingbeat-timed robot: the
    command vector is the six segment durations, set by its own controller. The mixer
    leaves the vector as it is."""


def FourBarPlant(model: FourBarModel | None = None, aerodynamics: bool = True) -> Plant:
    """The four-bar robot as a :class:`Plant` (the shipped parameters by default)."""
    model = default_model() if model is None else model
    return Plant(
        name="fourbar",
        kind=PLANT_FOURBAR,
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        extra_output_names=EXTRA_OUTPUT_NAMES,
        params=model.as_array(aerodynamics),
        evaluate=fourbar_evaluate,
        mix=fourbar_mix,
        step=fourbar_step,
        flow=fourbar_flow,
        record=model,
    )


def fly_wingbeat(plant: Plant, x0: ArrayLike, u: ArrayLike, steps_per_piece: int) -> FloatArray:
    """The state one wingbeat after ``x0`` (its drive phase taken as 0) under the control
    vector ``u`` (:func:`fourbar_wingbeat`)."""
    u = check_control(u)
    x = np.array(x0, dtype=float)
    fourbar_wingbeat(x, u, plant.params, int(steps_per_piece), new_work(N_STATE), np.empty(plant.n_output),
                     False, np.empty((0, N_STATE)))
    return x


def wingbeat_history(plant: Plant, x0: ArrayLike, u: ArrayLike, steps_per_piece: int
                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(times, states, outputs) through one wingbeat from ``x0``: the start and the state
    after every step of :func:`fourbar_wingbeat` (the outputs at each, for the figures)."""
    u = check_control(u)
    x = np.array(x0, dtype=float)
    x[S_PHASE] = 0.0
    n = 6 * int(steps_per_piece)
    states = np.empty((n + 1, N_STATE))
    states[0] = x
    fourbar_wingbeat(x, u, plant.params, int(steps_per_piece), new_work(N_STATE), np.empty(plant.n_output),
                     True, states[1:])
    times = np.concatenate([[0.0], step_times(u, int(steps_per_piece))])
    return times, states, outputs_at(plant, states, times, u)


def step_times(u: FloatArray, steps_per_piece: int) -> FloatArray:
    """The time into the wingbeat [s] at the end of each of :func:`fourbar_wingbeat`'s
    6 × ``steps_per_piece`` steps (a piece of zero length repeats its start)."""
    edges = piece_edges(u)
    j = np.arange(6 * steps_per_piece)
    piece = j // steps_per_piece
    within = (j % steps_per_piece + 1) / steps_per_piece
    return edges[piece] + within * (edges[piece + 1] - edges[piece])


def outputs_at(plant: Plant, states: FloatArray, times: FloatArray, u: FloatArray) -> FloatArray:
    """The plant's outputs at recorded ``states``, each at its time into the wingbeat under
    ``u`` (the drive phase they carry is reset at the wingbeat's end, so it is set from the
    time)."""
    period = float(np.sum(u[:4]))
    outputs = np.empty((len(states), plant.n_output))
    xdot = np.empty(N_STATE)
    for i, (row, t) in enumerate(zip(states, times)):
        probe = np.array(row, dtype=float)
        probe[S_PHASE] = 2.0 * math.pi * t / period
        fourbar_evaluate(probe, u, plant.params, xdot, outputs[i])
    return outputs


def piece_edges(u: FloatArray) -> FloatArray:
    """The seven times [s] that cut a wingbeat of durations ``u`` into the six pieces
    :func:`fourbar_wingbeat` integrates (its ``edges``)."""
    down = u[0] + u[1]
    return np.array([0.0, min(u[0], u[4]), max(u[0], u[4]), down, down + min(u[2], u[5]), down + max(u[2], u[5]),
                     down + u[2] + u[3]])


def check_control(u: ArrayLike) -> FloatArray:
    """``u`` as a float array if it is a wingbeat the model can fly (six positive
    durations whose derived t_L2, t_L4 are positive), else ValueError saying what is asked."""
    u = np.ascontiguousarray(u, dtype=float)
    ok = u.shape == (6,) and bool(np.all(np.isfinite(u))) and bool(np.all(u > 0.0))
    if not ok or u[0] + u[1] - u[4] <= 0.0 or u[2] + u[3] - u[5] <= 0.0:
        raise ValueError("the control vector is 6 positive durations (t_R1, t_R2, t_R3, t_R4, t_L1, t_L3) "
                         f"with t_L1 < t_R1 + t_R2 and t_L3 < t_R3 + t_R4, got {u!r}")
    return u
