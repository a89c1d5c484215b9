"""Trim (equilibrium) points of the DelFly Nimble model (Kajak et al. 2019, §3).

The model is the one derived in docs/model.md (FLU body frame, θ > 0 = forward pitch,
γ > 0 = wings back) and implemented in :mod:`flapping_sil.models.nimble`.

Steady straight flight
----------------------
Steady flight with world velocity (V, h) (forward ground speed V, climb rate h, no wind)
at constant pitch θ has q = 0, a servo at rest (γ̇_servo = 0), both wing pairs at the same
frequency f, and body velocity (docs/model.md §1, x_w = R(θ) x_b)

    u = V cos θ − h sin θ,        w = V sin θ + h cos θ.

With q = 0 and γ̇_servo = 0 the implicit du/dt term of Eq. 12 (docs/model.md §6) vanishes
at the equilibrium, and du/dt = dw/dt = dq/dt = 0 reduce to (Eq. 12-14 in FLU, Eq. 15, 17, 18)

    m g sin θ = b_x f u                                  (surge:   X = −m g sin θ)
    T(f)      = m g cos θ + b_z f w                      (heave:   Z =  m g cos θ)
    l_d       = x0 + l_z tan θ,  l_d = l_w sin γ         (pitch:   M = l_z X − (x0 − l_d) Z = 0)
    γ_servo   = γ − c_corr u                             (Eq. 17)

i.e. the flap-averaged aerodynamic force balances the weight and its line of action
passes through the CoM. For level flight (h = 0), u = V cos θ and the surge balance
gives tan θ = b_x f V / (m g): faster flight needs more forward pitch. With
T = 2 (c1 f + c2) the heave balance gives f = (m g cos θ − 2 c2) / (2 c1 − b_z V sin θ),
so (θ, f) follow from a scalar fixed point; the dihedral then follows in closed form.

Small-speed limit (derivation used by the tests)
-----------------------------------------------
Write κ = b_x f_h / (m g) with f_h the hover frequency. The heave balance gives
2 c1 (f − f_h) = m g (cos θ − 1) + b_z f V sin θ = O(V²), so f = f_h (1 + O(V²)) and

    θ = atan(κ V (1 + δ)) = κ V + O(V³),   δ = (f − f_h)/f_h,
    θ/(κ V) − 1 = V² [ b_z κ/(2 c1) − m g κ²/(4 c1 f_h) − κ²/3 ] + O(V⁴).

Numerical solution
------------------
The closed-form relations above give the initial guess; the equilibrium is then solved on
the plant kernel itself (:meth:`Plant.derivatives`, which contains every modelled term,
including the thrust clipping and the implicit du/dt) with ``scipy.optimize.fsolve`` and
verified: every derivative of the dynamic states must vanish to ``RESIDUAL_TOL`` and the
world velocity must be (V, h). Trims outside the actuator ranges raise :class:`TrimError`
naming the limit.

Only the servo *command* is limited (±dihedral_limit_deg, §3.4); the effective dihedral
γ = γ_servo + c_corr u (Eq. 17) is not, so the servo trim depends on c_corr and both are
reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from flapping_sil.models.nimble import (
    S_DIH, S_DIH_RATE, S_FL, S_FR, S_Q, S_THETA, S_U, S_W, S_X, S_Z, U_DIH, U_FL,
    U_FR, NimbleParams, NimblePlant, hover_frequency,
)

__all__ = [
    "RESIDUAL_TOL",
    "TrimError",
    "TrimPoint",
    "hover_trim",
    "level_flight_trim",
    "steady_flight_trim",
    "trim_residual",
]

#: Largest accepted |derivative| of any dynamic state at a trim point (SI units:
#: m/s², rad/s², Hz/s, rad/s).
RESIDUAL_TOL = 1e-10

#: Reasons a trim can fail (:attr:`TrimError.reason`).
REASON_DIHEDRAL = "dihedral_limit"
REASON_FREQUENCY = "frequency_limit"
REASON_NO_SOLUTION = "no_solution"

# Dynamic states whose derivative must vanish at a trim (x, z integrate the velocity and
# flap_phase advances at 2πf; they are checked separately / not at all).
_DYNAMIC_STATES = (S_U, S_W, S_THETA, S_Q, S_DIH, S_DIH_RATE, S_FL, S_FR)


class TrimError(ValueError):
    """No trim exists (or none was found) for the requested flight condition.

    Attributes:
        reason: ``"dihedral_limit"`` (the servo would have to go beyond ±dihedral_limit_deg,
            or the CoP cannot be moved far enough at all), ``"frequency_limit"`` (the
            flapping frequency would leave [freq_min_hz, freq_max_hz] or the thrust fit's
            positive range), or ``"no_solution"`` (the solver did not converge).
        speed: the requested forward speed [m/s].
    """

    def __init__(self, reason: str, speed: float, message: str) -> None:
        self.reason = reason
        self.speed = speed
        super().__init__(f"no trim at V = {speed:g} m/s ({reason}): {message}")


@dataclass(frozen=True, eq=False)
class TrimPoint:
    """A steady straight-flight equilibrium of the Nimble (Kajak et al. 2019 §3).

    Attributes:
        state: full plant state (layout ``nimble.STATE_NAMES``; x = z = flap_phase = 0).
        command: actuator command holding it (layout ``nimble.INPUT_NAMES``).
        speed: forward ground speed V, world x velocity [m/s].
        climb_rate: world z velocity h [m/s] (0 for level flight).
        pitch: θ [rad], > 0 forward.
        dihedral: servo dihedral γ_servo = the trim dihedral command [rad].
        dihedral_effective: γ = γ_servo + c_corr u (Eq. 17) [rad].
        frequency: flapping frequency of both wing pairs [Hz].
        u, w: body velocity [m/s].
        thrust: T = Σ (c1 f_i + c2) [N].
        residual: max |derivative| of the dynamic states at the trim (≤ RESIDUAL_TOL).
    """

    state: np.ndarray
    command: np.ndarray
    speed: float
    climb_rate: float
    pitch: float
    dihedral: float
    dihedral_effective: float
    frequency: float
    u: float
    w: float
    thrust: float
    residual: float


def _state(theta: float, gam_servo: float, freq: float, u: float, w: float) -> np.ndarray:
    x = np.zeros(11)
    x[S_U] = u
    x[S_W] = w
    x[S_THETA] = theta
    x[S_DIH] = gam_servo
    x[S_FL] = x[S_FR] = freq
    return x


def _command(gam_servo: float, freq: float) -> np.ndarray:
    cmd = np.zeros(3)
    cmd[U_DIH] = gam_servo
    cmd[U_FL] = cmd[U_FR] = freq
    return cmd


def trim_residual(params: NimbleParams, state: np.ndarray, command: np.ndarray) -> float:
    """max |d/dt| of the dynamic states (u, w, θ, q, servo, frequencies) of the plant."""
    xdot, _ = NimblePlant(params).derivatives(state, command)
    return float(np.max(np.abs(xdot[list(_DYNAMIC_STATES)])))


def _check_limits(params: NimbleParams, speed: float, gam_servo: float, freq: float) -> None:
    lim = math.radians(params.dihedral_limit_deg)
    if abs(gam_servo) > lim:
        raise TrimError(
            REASON_DIHEDRAL, speed,
            f"the servo dihedral would be {math.degrees(gam_servo):.2f}° beyond the "
            f"±{params.dihedral_limit_deg:g}° limit (c_corr = {params.dihedral_correction:g} s/m)")
    if not params.freq_min_hz <= freq <= params.freq_max_hz:
        raise TrimError(
            REASON_FREQUENCY, speed,
            f"the flapping frequency would be {freq:.3f} Hz, outside "
            f"[{params.freq_min_hz:g}, {params.freq_max_hz:g}] Hz")
    if params.thrust_c1 * freq + params.thrust_c2 <= 0.0:
        raise TrimError(
            REASON_FREQUENCY, speed,
            f"the flapping frequency would be {freq:.3f} Hz, where the thrust fit "
            f"c1 f + c2 is not positive")


def _dihedral_for_pitch(params: NimbleParams, speed: float, theta: float) -> float:
    """Effective dihedral γ with l_w sin γ = x0 + l_z tan θ (pitch-moment balance)."""
    s = (params.cop_forward_of_com + params.cop_above_com * math.tan(theta)) / params.hinge_to_cop
    if abs(s) > 1.0:
        raise TrimError(
            REASON_DIHEDRAL, speed,
            f"the pitch-moment balance needs l_d = {s * params.hinge_to_cop * 1e3:.1f} mm, "
            f"beyond l_w = {params.hinge_to_cop * 1e3:.1f} mm")
    return math.asin(s)


def _level_guess(params: NimbleParams, speed: float) -> tuple[float, float]:
    """(θ, f) of level flight from the closed-form balances (module docstring)."""
    m_g = params.mass * params.gravity
    f = hover_frequency(params)
    theta = 0.0
    for _ in range(200):
        theta = math.atan(params.drag_bx * f * speed / m_g)
        den = 2.0 * params.thrust_c1 - params.drag_bz * speed * math.sin(theta)
        if den <= 0.0:
            raise TrimError(REASON_FREQUENCY, speed,
                            "the frontal drag b_z f w grows faster with f than the thrust: "
                            "no finite flapping frequency trims")
        f_new = (m_g * math.cos(theta) - 2.0 * params.thrust_c2) / den
        if abs(f_new - f) < 1e-13 * max(1.0, abs(f)):
            f = f_new
            break
        f = f_new
    return math.atan(params.drag_bx * f * speed / m_g), f


def _finish(params: NimbleParams, speed: float, climb: float, theta: float, gam_servo: float,
            freq: float) -> TrimPoint:
    u = speed * math.cos(theta) - climb * math.sin(theta)
    w = speed * math.sin(theta) + climb * math.cos(theta)
    state = _state(theta, gam_servo, freq, u, w)
    command = _command(gam_servo, freq)
    xdot, y = NimblePlant(params).derivatives(state, command)
    residual = float(np.max(np.abs(xdot[list(_DYNAMIC_STATES)])))
    vel_err = max(abs(xdot[S_X] - speed), abs(xdot[S_Z] - climb))
    if not (residual <= RESIDUAL_TOL and vel_err <= RESIDUAL_TOL):
        raise TrimError(REASON_NO_SOLUTION, speed,
                        f"the solver stopped with derivative residual {residual:.3g} "
                        f"(world-velocity error {vel_err:.3g}), above {RESIDUAL_TOL:g}")
    return TrimPoint(
        state=state, command=command, speed=float(speed), climb_rate=float(climb),
        pitch=float(theta), dihedral=float(gam_servo),
        dihedral_effective=float(gam_servo + params.dihedral_correction * u),
        frequency=float(freq), u=float(u), w=float(w),
        thrust=float(2.0 * (params.thrust_c1 * freq + params.thrust_c2)), residual=residual)


def hover_trim(params: NimbleParams) -> TrimPoint:
    """Hover trim (Kajak et al. 2019 §3.6): at rest and level, T(f) = m g.

    f from T = 2 (c1 f + c2) = m g (closed form, ``nimble.hover_frequency``); the dihedral
    centres the CoP over the CoM, l_w sin γ = x0 (non-zero for the front-heavy
    configuration of §4.4). At u = 0 the servo and effective dihedral coincide.

    Raises:
        TrimError: the hover frequency or dihedral is outside the actuator limits.
    """
    f = hover_frequency(params)
    gam = _dihedral_for_pitch(params, 0.0, 0.0)
    _check_limits(params, 0.0, gam, f)
    return _finish(params, 0.0, 0.0, 0.0, gam, f)


def level_flight_trim(params: NimbleParams, speed: float, frequency: float | None = None) -> TrimPoint:
    """Steady straight flight at forward ground speed ``speed`` (Kajak et al. 2019 §3).

    Unknowns θ, γ_servo and f are solved from du/dt = dw/dt = dq/dt = 0 with q = 0 and
    world velocity (V, 0), i.e. body velocity (u, w) = (V cos θ, V sin θ) (docs/model.md §1).
    If ``frequency`` is given, f is fixed and the climb rate h is the third unknown
    instead (the trim is then straight but not necessarily level: see
    :func:`steady_flight_trim`; h > 0 climbs).

    Args:
        params: model parameters.
        speed: forward ground speed V [m/s] (negative: backward flight).
        frequency: optional flapping frequency [Hz] of both wing pairs.

    Raises:
        TrimError: with ``reason`` saying which limit forbids the trim (servo dihedral,
            flapping frequency) or that the solver failed.
    """
    return steady_flight_trim(params, speed, frequency)


def steady_flight_trim(params: NimbleParams, speed: float, frequency: float | None = None,
                       guess: TrimPoint | None = None) -> TrimPoint:
    """Implementation of :func:`level_flight_trim` (same arguments and errors); ``guess``, a
    trim at a nearby speed, starts the solver there instead of at the closed-form balances
    (continuation along speed, where those balances are far off, e.g. beyond the linear drag)."""
    speed = float(speed)
    if not math.isfinite(speed):
        raise ValueError(f"speed must be finite, got {speed!r}")
    plant = NimblePlant(params)
    m_g = params.mass * params.gravity

    if frequency is None:
        theta0, f0 = _level_guess(params, speed)
        _check_limits(params, speed, 0.0, f0)
        gam0 = _dihedral_for_pitch(params, speed, theta0)
        z0 = np.array([theta0, gam0 - params.dihedral_correction * speed * math.cos(theta0), f0])

        def unpack(z: np.ndarray) -> tuple[float, float, float, float]:
            return float(z[0]), float(z[1]), float(z[2]), 0.0
    else:
        f_fix = float(frequency)
        _check_limits(params, speed, 0.0, f_fix)
        theta0 = math.atan(params.drag_bx * f_fix * speed / m_g)
        thrust = 2.0 * (params.thrust_c1 * f_fix + params.thrust_c2)
        bzf = params.drag_bz * f_fix
        h0 = ((thrust - m_g * math.cos(theta0) - bzf * speed * math.sin(theta0))
              / (bzf * math.cos(theta0)) if bzf > 0.0 else 0.0)
        u0 = speed * math.cos(theta0) - h0 * math.sin(theta0)
        try:
            gam0 = _dihedral_for_pitch(params, speed, theta0)
        except TrimError:
            gam0 = 0.0
        z0 = np.array([theta0, gam0 - params.dihedral_correction * u0, h0])

        def unpack(z: np.ndarray) -> tuple[float, float, float, float]:
            return float(z[0]), float(z[1]), f_fix, float(z[2])

    if guess is not None:
        z0 = np.array([guess.pitch, guess.dihedral, guess.frequency if frequency is None else guess.climb_rate])

    def residual(z: np.ndarray) -> np.ndarray:
        theta, gam_servo, freq, climb = unpack(z)
        u = speed * math.cos(theta) - climb * math.sin(theta)
        w = speed * math.sin(theta) + climb * math.cos(theta)
        xdot, _ = plant.derivatives(_state(theta, gam_servo, freq, u, w), _command(gam_servo, freq))
        # Pitch acceleration scaled by I/(m l_w) to a force-like size comparable with du, dw.
        scale_q = params.inertia_yy / (params.mass * params.hinge_to_cop)
        return np.array([xdot[S_U], xdot[S_W], xdot[S_Q] * scale_q])

    z, _, ier, msg = optimize.fsolve(residual, z0, xtol=1e-14, full_output=True)
    theta, gam_servo, freq, climb = unpack(z)
    # γ enters only through sin and cos: a root 2πk away is the same trim, not a limit breach
    gam_servo = math.remainder(gam_servo, 2.0 * math.pi)
    if not (ier == 1 or np.max(np.abs(residual(z))) < 1e-13) or abs(theta) >= 0.5 * math.pi:
        raise TrimError(REASON_NO_SOLUTION, speed, f"fsolve did not converge ({msg.strip()})")
    _check_limits(params, speed, gam_servo, freq)
    return _finish(params, speed, climb, theta, gam_servo, freq)
