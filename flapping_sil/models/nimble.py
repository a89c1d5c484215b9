"""DelFly Nimble longitudinal model (Kajak et al. 2019, §3), derived in the FLU frame.

Equations (derivation and sign discussion in docs/model.md; frames in
flapping_sil/frames.py). Body FLU axes, θ about +y, θ > 0 = forward pitch:

    r_CoP   = (x0 − l_d, 0, l_z)                 CoP relative to CoM; l_d = l_w sin γ (Eq. 18)
    γ       = γ_servo + c_corr·u                 in-flight dihedral (Eq. 17)
    u_CoP   = u + l_z q − dl_d/dt                (Eq. 7, rederived: ω × r + dr/dt)
    w_CoP   = w − (x0 − l_d) q                   (Eq. 8, rederived)
    X       = D(b_x, u_CoP)                      (Eq. 5, 9)
    Z       = D(b_z, w_CoP) + T,  T = Σ_pairs (c1 f_i + c2)  (Eq. 6, 10, 15)
    M       = r_z X − r_x Z                      (r × F, Eq. 11 rederived)
    m du/dt = −m q w + m g sin θ + X             (Eq. 2/12 in FLU)
    m dw/dt =  m q u − m g cos θ + Z             (Eq. 3/13 in FLU)
    I dq/dt = M,  dθ/dt = q                      (Eq. 4/14)

Drag D(b, v) (``drag_model``): ``linear`` is the paper's D = −b f v (Eq. 5-6, §3.1, valid
for |v| ≲ 2 U with U = Φ f R the wing speed); ``quasi_steady`` keeps it for |v| ≤ U and
continues it beyond with §3.1's cycle average −b̂ (U² + v²) sgn v, b̂ = b / (2 Φ R),
equal in value and slope at |v| = U (derivation and the stroke-normal assumption:
docs/model.md §11).

Because γ contains c_corr·u, dl_d/dt contains c_corr·du/dt; Eq. 12 is therefore solved
for du/dt exactly (one linear equation with linear drag; Newton's method on the
continuously differentiable quasi-steady drag) instead of lagging that term.

Actuators (§3.4): dihedral servo H(s) = ω_n²/(s² + 2ζω_n s + ω_n²) with the command
clipped to ±γ_max; each wing pair's flapping frequency 1/(τ s + 1) with the command
clipped to [f_min, f_max]. The linear thrust fit is kept non-negative per wing pair
(below ≈3.9 Hz it would pull).

Faults (flapping_sil.engine.faults, :func:`nimble_fault_params`) enter through the tail
of the parameter vector: a wind (world x, z) replaces u, w by the air-relative u_air,
w_air in the aerodynamics (drag and Eq. 17), a thrust factor per wing pair scales Eq. 15,
a stuck servo holds the dihedral; a slow servo (ω_n scaled) and a CoM shift (l_z, x0 and
I_yy as for a battery configuration) change the ordinary parameters.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.models import plant as out
from flapping_sil.models.plant import N_RIGID_BODY_OUTPUTS, PLANT_NIMBLE, Plant, PlantFaultEffects

# State vector layout.
STATE_NAMES = ("x", "z", "u", "w", "theta", "q", "dihedral", "dihedral_rate",
               "freq_left", "freq_right", "flap_phase")
S_X, S_Z, S_U, S_W, S_THETA, S_Q, S_DIH, S_DIH_RATE, S_FL, S_FR, S_PHASE = range(11)

# Actuator command vector layout.
INPUT_NAMES = ("dihedral_cmd", "freq_cmd_left", "freq_cmd_right")
U_DIH, U_FL, U_FR = range(3)

# Extra outputs after the rigid-body block.
EXTRA_OUTPUT_NAMES = ("dihedral_effective", "cop_offset_ld", "thrust", "pitch_moment",
                      "aero_force_x", "aero_force_z")
Y_GAMMA_EFF = N_RIGID_BODY_OUTPUTS
Y_LD = N_RIGID_BODY_OUTPUTS + 1
Y_THRUST = N_RIGID_BODY_OUTPUTS + 2
Y_MOMENT = N_RIGID_BODY_OUTPUTS + 3
Y_FX = N_RIGID_BODY_OUTPUTS + 4
Y_FZ = N_RIGID_BODY_OUTPUTS + 5

# Parameter vector layout (see NimbleParams.as_array); the last five are the fault state
# (flapping_sil.engine.faults) the engine writes while a run flies: wind (world x, z),
# each wing pair's thrust factor, the servo stuck (1) or not (0).
(P_MASS, P_INERTIA, P_BX, P_BZ, P_LW, P_LZ, P_X0, P_WN, P_ZETA, P_DIH_LIMIT, P_CCORR,
 P_TAU, P_C1, P_C2, P_FMIN, P_FMAX, P_G, P_DRAG_QS, P_PHI_R,
 P_WIND_X, P_WIND_Z, P_THRUST_GAIN_L, P_THRUST_GAIN_R, P_SERVO_STUCK) = range(24)
N_PARAMS = 24

#: ``drag_model`` values: the paper's linear drag, and the quasi-steady continuation.
DRAG_MODELS = ("linear", "quasi_steady")


@dataclass(frozen=True)
class NimbleParams:
    """Model parameters, SI units (Kajak et al. 2019 Table 2; defaults = the shipped
    closed-loop set, config/nimble/closed_loop.yaml: Table 2's CL column with c_corr
    calibrated against the paper's claims, docs/reproduction.md)."""

    mass: float = param(0.0294, unit="kg", lo=0.0, lo_open=True, hi=1.0, doc="total mass m")
    inertia_yy: float = param(1.26e-4, unit="kg m^2", lo=0.0, lo_open=True, hi=1e-2,
                              doc="pitch moment of inertia I_yy about the CoM")
    drag_bx: float = param(4.21e-3, unit="N s^2/m", lo=0.0, hi=1.0,
                           doc="longitudinal drag coefficient b_x (drag = -b_x f u_CoP)")
    drag_bz: float = param(9.16e-4, unit="N s^2/m", lo=0.0, hi=1.0,
                           doc="vertical drag coefficient b_z (drag = -b_z f w_CoP)")
    hinge_to_cop: float = param(0.081, unit="m", lo=0.0, lo_open=True, hi=0.5,
                                doc="l_w: dihedral hinge to centre of pressure")
    cop_above_com: float = param(0.0271, unit="m", lo=-0.2, hi=0.2,
                                 doc="l_z: CoP height above the CoM along body z")
    cop_forward_of_com: float = param(0.0, unit="m", lo=-0.1, hi=0.1,
                                      doc="x0: CoP ahead of the CoM at zero dihedral (0 when balanced)")
    dihedral_omega_n: float = param(40.0, unit="rad/s", lo=0.0, lo_open=True, hi=1000.0,
                                    doc="dihedral servo natural frequency (flight value)")
    dihedral_zeta: float = param(0.634, unit="", lo=0.0, lo_open=True, hi=10.0,
                                 doc="dihedral servo damping ratio")
    dihedral_limit_deg: float = param(18.0, unit="deg", lo=0.0, lo_open=True, hi=60.0,
                                      doc="dihedral command limit (±9600 pprz ↔ ±18°, inferred)")
    dihedral_correction: float = param(0.094, unit="s/m", lo=-1.0, hi=1.0,
                                       doc="c_corr in γ = γ_servo + c_corr·u (u forward > 0; γ > 0 wings back)")
    flapping_tau: float = param(0.0796, unit="s", lo=0.0, lo_open=True, hi=10.0,
                                doc="flapping-mechanism time constant τ per wing pair")
    thrust_c1: float = param(0.0114, unit="N/Hz", lo=0.0, lo_open=True, hi=1.0,
                             doc="thrust slope per wing pair, T_pair = c1 f + c2")
    thrust_c2: float = param(-0.0449, unit="N", lo=-1.0, hi=1.0, doc="thrust offset per wing pair")
    freq_min_hz: float = param(0.0, unit="Hz", lo=0.0, hi=100.0, doc="lowest flapping frequency")
    freq_max_hz: float = param(22.0, unit="Hz", lo=0.0, lo_open=True, hi=100.0,
                               doc="highest flapping frequency")
    gravity: float = param(9.81, unit="m/s^2", lo=0.0, hi=20.0, doc="gravitational acceleration")
    drag_model: str = param("linear", choices=DRAG_MODELS,
                            doc="linear: the paper's -b f v; quasi_steady: §3.1's -b̂(U²+v²) beyond |v| = U")
    flap_amplitude_deg: float = param(40.0, unit="deg", lo=0.0, lo_open=True, hi=180.0,
                                      doc="stroke amplitude Φ in the wing speed U = Φ f R (Fig. 5: 40°)")
    wing_length: float = param(0.14, unit="m", lo=0.0, lo_open=True, hi=1.0,
                               doc="wing length R in U = Φ f R (Table 1, Fig. 5)")

    def validate(self, source: str, prefix: str = "") -> None:
        if self.freq_min_hz >= self.freq_max_hz:
            raise ConfigError(source, f"{prefix}freq_min_hz",
                              f"{self.freq_min_hz} must be below freq_max_hz={self.freq_max_hz}")
        # du/dt is solved from m du/dt = ... + b_x f l_w cos γ c_corr du/dt: keep it well posed.
        coupling = self.drag_bx * self.freq_max_hz * self.hinge_to_cop * abs(self.dihedral_correction)
        if coupling >= 0.5 * self.mass:
            raise ConfigError(source, f"{prefix}dihedral_correction",
                              f"|c_corr|={abs(self.dihedral_correction)} s/m makes b_x f_max l_w |c_corr| "
                              f"= {coupling:.3g} kg, not small against the mass {self.mass} kg")
        if hover_frequency(self) > self.freq_max_hz:
            raise ConfigError(source, f"{prefix}freq_max_hz",
                              f"cannot hover: T(f)=m g needs {hover_frequency(self):.2f} Hz")

    def as_array(self) -> np.ndarray:
        return np.array([
            self.mass, self.inertia_yy, self.drag_bx, self.drag_bz, self.hinge_to_cop,
            self.cop_above_com, self.cop_forward_of_com, self.dihedral_omega_n, self.dihedral_zeta,
            math.radians(self.dihedral_limit_deg), self.dihedral_correction, self.flapping_tau,
            self.thrust_c1, self.thrust_c2, self.freq_min_hz, self.freq_max_hz, self.gravity,
            float(DRAG_MODELS.index(self.drag_model)),
            math.radians(self.flap_amplitude_deg) * self.wing_length,
            0.0, 0.0, 1.0, 1.0, 0.0,          # no wind, full thrust, servo free
        ], dtype=np.float64)

    def wing_speed(self, frequency: float) -> float:
        """U = Φ f R (§3.1): the flapping speed at the centre of pressure [m/s]."""
        return math.radians(self.flap_amplitude_deg) * frequency * self.wing_length


@dataclass(frozen=True)
class MassConfiguration:
    """Battery placement (Kajak et al. 2019 §4.4): shifts the CoM and changes I_yy.

    Assumption (not in the paper): the battery, of mass ``battery_mass``, is a point mass
    that sits at the balanced CoM and is moved by d; the CoM then moves by
    Δ = m_b d / m and, by the parallel-axis theorem, the inertia about the new CoM is
    I + m_b d² − m Δ² = I + m_b d² (1 − m_b / m).
    """

    com_forward: float = param(0.0, unit="m", lo=-0.05, hi=0.05, doc="CoM shift towards the nose")
    com_down: float = param(0.0, unit="m", lo=-0.05, hi=0.05, doc="CoM shift downwards")
    battery_mass: float = param(0.0075, unit="kg", lo=0.0, lo_open=True, hi=0.1,
                                doc="mass of the moved battery (assumed: 1S ~300 mAh LiPo)")

    def apply(self, params: NimbleParams) -> NimbleParams:
        shift = math.hypot(self.com_forward, self.com_down)
        if self.battery_mass >= params.mass:
            raise ConfigError("configuration", "battery_mass", "must be below the total mass")
        move = params.mass * shift / self.battery_mass
        extra_inertia = self.battery_mass * move ** 2 * (1.0 - self.battery_mass / params.mass)
        return dataclasses.replace(
            params,
            inertia_yy=params.inertia_yy + extra_inertia,
            cop_above_com=params.cop_above_com + self.com_down,
            cop_forward_of_com=params.cop_forward_of_com - self.com_forward,
        )


@njit
def flap_drag(b, v, freq, phi_r, quasi_steady):
    """Flap-averaged drag on the CoP velocity component ``v`` (Kajak et al. 2019 §3.1):
    −b f v, and with ``quasi_steady`` beyond the wing speed U = Φ R f the cycle average
    −b̂ (U² + v²) sgn v with b̂ = b / (2 Φ R), which meets −b f v in value and slope at
    |v| = U. Returns (force, d force / d v)."""
    speed = phi_r * freq
    if not quasi_steady or abs(v) <= speed:
        return -b * freq * v, -b * freq
    k = 0.5 * b / phi_r
    return -k * (speed * speed + v * v) * math.copysign(1.0, v), -2.0 * k * abs(v)


def nimble_fault_params(params: NimbleParams, effects: PlantFaultEffects) -> np.ndarray:
    """The parameter vector with plant faults in effect (module docstring): the CoM shift
    as a :class:`MassConfiguration` (its battery-as-point-mass assumption), the servo's
    ω_n times ``actuator_bandwidth``, each wing pair's thrust factor, the servo stuck."""
    if effects.com_forward or effects.com_down:
        params = MassConfiguration(com_forward=effects.com_forward, com_down=effects.com_down).apply(params)
    p = params.as_array()
    p[P_WN] *= effects.actuator_bandwidth
    gains = effects.thrust_gains or (1.0, 1.0)
    if len(gains) != 2:
        raise ValueError("the Nimble has two wing pairs: thrust faults name left, right or both")
    p[P_THRUST_GAIN_L], p[P_THRUST_GAIN_R] = gains
    p[P_SERVO_STUCK] = 1.0 if effects.actuator_stuck else 0.0
    return p


def hover_frequency(params: NimbleParams) -> float:
    """Frequency with T(f) = 2 (c1 f + c2) = m g (Kajak et al. 2019 §3.6, Eq. 15)."""
    return (0.5 * params.mass * params.gravity - params.thrust_c2) / params.thrust_c1


@njit
def nimble_evaluate(x, cmd, p, xdot, y):
    """State derivative and outputs of the Nimble (equations in the module docstring)."""
    u = x[S_U]
    w = x[S_W]
    theta = x[S_THETA]
    q = x[S_Q]
    gam_servo = x[S_DIH]
    gam_rate = x[S_DIH_RATE]
    f_left = x[S_FL]
    f_right = x[S_FR]
    m = p[P_MASS]
    g = p[P_G]

    # Actuators, §3.4: clipped commands into the servo and flapping dynamics; a stuck
    # servo (fault) holds its angle whatever the command.
    lim = p[P_DIH_LIMIT]
    gam_cmd = min(max(cmd[U_DIH], -lim), lim)
    wn = p[P_WN]
    if p[P_SERVO_STUCK] != 0.0:
        # jammed: the angle holds, and the rate the servo had bleeds off through its
        # damping term alone (no spring), so it is near zero when freed
        gam_acc = -2.0 * p[P_ZETA] * wn * gam_rate
        gam_rate = 0.0
    else:
        gam_acc = wn * wn * (gam_cmd - gam_servo) - 2.0 * p[P_ZETA] * wn * gam_rate
    fmin = p[P_FMIN]
    fmax = p[P_FMAX]
    f_left_rate = (min(max(cmd[U_FL], fmin), fmax) - f_left) / p[P_TAU]
    f_right_rate = (min(max(cmd[U_FR], fmin), fmax) - f_right) / p[P_TAU]

    # Thrust along body +z, Eq. 15 per wing pair (times its fault factor); drag scales with
    # the mean frequency.
    thrust = (p[P_THRUST_GAIN_L] * max(p[P_C1] * f_left + p[P_C2], 0.0)
              + p[P_THRUST_GAIN_R] * max(p[P_C1] * f_right + p[P_C2], 0.0))
    freq = 0.5 * (f_left + f_right)
    quasi_steady = p[P_DRAG_QS] != 0.0
    phi_r = p[P_PHI_R]

    sin_t = math.sin(theta)
    cos_t = math.cos(theta)
    # The air's velocity in the body axes: aerodynamics (drag, Eq. 17's speed) see the
    # velocity relative to the wind (world x, z; zero without a wind fault), the
    # kinematics the velocity over the ground. The wind is held over a tick, and the
    # rotation of its body components is left out of dl_d/dt.
    u_air = u - (cos_t * p[P_WIND_X] - sin_t * p[P_WIND_Z])
    w_air = w - (sin_t * p[P_WIND_X] + cos_t * p[P_WIND_Z])

    # CoP geometry, Eq. 17-18.
    ccorr = p[P_CCORR]
    gam = gam_servo + ccorr * u_air
    lw_cos = p[P_LW] * math.cos(gam)
    l_d = p[P_LW] * math.sin(gam)
    r_x = p[P_X0] - l_d
    r_z = p[P_LZ]

    # Eq. 12 solved for du/dt, with dl_d/dt = l_w cos γ (dγ_servo/dt + c_corr du/dt):
    # u_CoP = a − c du/dt and m du/dt = m (−q w + g sin θ) + D(u_CoP).
    a = u_air + r_z * q - lw_cos * gam_rate
    c = lw_cos * ccorr
    body = m * (-q * w + g * sin_t)
    bxf = p[P_BX] * freq
    u_dot = (body - bxf * a) / (m - bxf * lw_cos * ccorr)     # exact for linear drag
    if quasi_steady:
        for _ in range(30):    # Newton on a C¹ residual; 2-4 steps in practice
            d, slope = flap_drag(p[P_BX], a - c * u_dot, freq, phi_r, True)
            den = m + c * slope
            if den <= 0.5 * m:     # only at speeds far beyond the robot's: keep the iterate
                break
            step = (m * u_dot - body - d) / den
            u_dot -= step
            if abs(step) <= 1e-15 * (1.0 + abs(u_dot)):
                break
    l_d_rate = lw_cos * (gam_rate + ccorr * u_dot)

    force_x, _ = flap_drag(p[P_BX], u_air + r_z * q - l_d_rate, freq, phi_r, quasi_steady)
    force_z, _ = flap_drag(p[P_BZ], w_air - r_x * q, freq, phi_r, quasi_steady)
    force_z += thrust
    moment = r_z * force_x - r_x * force_z

    xdot[S_X] = cos_t * u + sin_t * w
    xdot[S_Z] = -sin_t * u + cos_t * w
    xdot[S_U] = u_dot
    xdot[S_W] = q * u - g * cos_t + force_z / m
    xdot[S_THETA] = q
    xdot[S_Q] = moment / p[P_INERTIA]
    xdot[S_DIH] = gam_rate
    xdot[S_DIH_RATE] = gam_acc
    xdot[S_FL] = f_left_rate
    xdot[S_FR] = f_right_rate
    xdot[S_PHASE] = 2.0 * math.pi * freq

    y[out.OUT_POS_X] = x[S_X]
    y[out.OUT_POS_Y] = 0.0
    y[out.OUT_POS_Z] = x[S_Z]
    y[out.OUT_ROLL] = 0.0
    y[out.OUT_PITCH] = theta
    y[out.OUT_YAW] = 0.0
    y[out.OUT_VEL_U] = u
    y[out.OUT_VEL_V] = 0.0
    y[out.OUT_VEL_W] = w
    y[out.OUT_RATE_P] = 0.0
    y[out.OUT_RATE_Q] = q
    y[out.OUT_RATE_R] = 0.0
    y[out.OUT_FORCE_X] = force_x / m
    y[out.OUT_FORCE_Y] = 0.0
    y[out.OUT_FORCE_Z] = force_z / m
    y[out.OUT_FLAP_FREQ] = freq
    y[out.OUT_FLAP_PHASE] = x[S_PHASE]
    y[Y_GAMMA_EFF] = gam
    y[Y_LD] = l_d
    y[Y_THRUST] = thrust
    y[Y_MOMENT] = moment
    y[Y_FX] = force_x
    y[Y_FZ] = force_z


@njit
def nimble_mix(pitch_cmd, freq_cmd, cmd):
    """Nimble mixing: dihedral = pitch command; both wing pairs at the frequency command
    (the roll differential is zero in the longitudinal model, §4.1)."""
    cmd[U_DIH] = pitch_cmd
    cmd[U_FL] = freq_cmd
    cmd[U_FR] = freq_cmd


def load_params(path: str | Path) -> NimbleParams:
    """Load a parameter set (config/nimble/*.yaml), every key validated."""
    return build(NimbleParams, load_yaml(path), str(path))


def load_configurations(path: str | Path) -> dict[str, MassConfiguration]:
    """Load the named battery configurations (config/nimble/configurations.yaml)."""
    data = load_yaml(path)
    return {name: build(MassConfiguration, entry, str(path), f"{name}.") for name, entry in data.items()}


def NimblePlant(params: NimbleParams | None = None) -> Plant:
    """The Nimble as a :class:`Plant` (the shipped closed-loop parameters by default)."""
    params = NimbleParams() if params is None else params
    return Plant(
        name="delfly_nimble",
        kind=PLANT_NIMBLE,
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        extra_output_names=EXTRA_OUTPUT_NAMES,
        params=params.as_array(),
        evaluate=nimble_evaluate,
        mix=nimble_mix,
        record=params,
        input_bounds=((-math.radians(params.dihedral_limit_deg), math.radians(params.dihedral_limit_deg)),
                      (params.freq_min_hz, params.freq_max_hz), (params.freq_min_hz, params.freq_max_hz)),
        fault_params=functools.partial(nimble_fault_params, params),
        wind_columns=(P_WIND_X, -1, P_WIND_Z),
        propulsors=("left", "right"),
    )


def hover_state(params: NimbleParams) -> np.ndarray:
    """Hover trim state: at rest, level, neutral dihedral, both pairs at the hover frequency."""
    x = np.zeros(len(STATE_NAMES))
    x[S_FL] = x[S_FR] = hover_frequency(params)
    # With a CoM offset (front heavy) level hover needs dihedral that centres the thrust.
    if params.cop_forward_of_com != 0.0:
        x[S_DIH] = math.asin(max(-1.0, min(1.0, params.cop_forward_of_com / params.hinge_to_cop)))
    return x
