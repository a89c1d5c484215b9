"""RoboBee set points: periodic orbits for a commanded flight (Clawson et al. 2020 §V).

A set point (x*, u*) is a wingbeat-periodic orbit of the model at a constant input u*
whose output matches the command y* (Eq. 3-4). For longitudinal flight (Eq. 47), speed V*
at climb angle γ* with no turn and no sideslip, and for hover (Eq. 55, V* = 0), the
wingbeat is symmetric (u_y = u_r = 0, left wing = right wing; a symmetric input keeps it
so exactly, test_robobee_model) and the shooting problem is

    unknowns  z = (φ, ψ, φ̇, ψ̇ of the wings, body pitch θ, u, w, q at t = 0; u_a, u_p)
    residual  wings, θ, u, w, q periodic over one wingbeat T, and the displacement of G
              over T equal to V* T (cos γ*, sin γ*) in the world x-z plane (Eq. 51, 56)

ten equations in ten unknowns, solved by a damped Gauss-Newton method (scipy's
least_squares) on the wingbeat map computed with the plant's own RK4 kernel — the
paper uses Hermite-Simpson collocation (Eq. 57); any consistent discretisation of the
same orbit converges to it as the step shrinks (docs/robobee.md, convergence study).
A command whose orbit needs more than the joint's stroke limit (55°, §VI) is outside the
flight envelope; the solver reports the largest stroke angle of every orbit it finds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from flapping_sil.analysis.periodic import wingbeat_map
from flapping_sil.analysis.robobee_clamped import clamped_wingbeat
from flapping_sil.analysis.wingbeat import flow
from flapping_sil.frames import quaternion_to_euler, relative_rotation
from flapping_sil.models import robobee as rb
from flapping_sil.models.plant import Plant

__all__ = ["DIRECTIONS", "SetPoint", "TrimError", "flight_velocity", "longitudinal_set_point", "lateral_set_point",
           "hover_set_point", "set_point_of_velocity", "DEFAULT_STEPS_PER_PERIOD"]

FloatArray = NDArray[np.float64]

#: RK4 steps per wingbeat for set points and their maps (convergence study, docs/robobee.md).
DEFAULT_STEPS_PER_PERIOD = 200

_WING = (rb.S_PHI_R, rb.S_PSI_R, rb.S_DPHI_R, rb.S_DPSI_R)
_WING_LEFT = (rb.S_PHI_L, rb.S_PSI_L, rb.S_DPHI_L, rb.S_DPSI_L)


class TrimError(RuntimeError):
    """No set point: the solver did not converge (the command may be outside the envelope)."""


@dataclass(frozen=True)
class SetPoint:
    """A periodic orbit at a constant input (Eq. 4)."""

    speed: float            # V* [m/s]
    climb_deg: float        # γ* [deg]
    direction: str          # "longitudinal" (along body x, world x) or "lateral" (body y, world y)
    state: FloatArray       # x*(0), drive phase 0
    cmd: FloatArray         # u* = (u_a, u_p, u_y, u_r)
    max_stroke_deg: float   # largest |φ| over the wingbeat, either wing
    residual: float         # largest scaled periodicity residual at the solution
    steps_per_period: int

    def within_envelope(self, stroke_limit_deg: float) -> bool:
        return self.max_stroke_deg <= stroke_limit_deg

    @property
    def velocity_world(self) -> FloatArray:
        """The commanded flight velocity in the world frame (:func:`flight_velocity`)."""
        return flight_velocity(self.speed, self.climb_deg, self.direction)


#: The directions of flight a set point can have: along body (and world) x or y.
DIRECTIONS = ("longitudinal", "lateral")


def flight_velocity(speed: float, climb_deg: float, direction: str) -> FloatArray:
    """The flight velocity of a set point in the world frame (ENU, heading along world x):
    V* along x (longitudinal) or y (lateral), climbing at γ* (Eq. 47, 51-54)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction {direction!r} is not one of {', '.join(DIRECTIONS)}")
    climb = math.radians(climb_deg)
    horizontal = np.array([1.0, 0.0, 0.0]) if direction == "longitudinal" else np.array([0.0, 1.0, 0.0])
    return speed * (math.cos(climb) * horizontal + np.array([0.0, 0.0, math.sin(climb)]))


def set_point_of_velocity(model: rb.RoboBeeModel, velocity: FloatArray, guess: SetPoint | None = None) -> SetPoint:
    """The set point that flies at the world ``velocity`` (the inverse of
    :func:`flight_velocity`): along +x or +y, climbing or descending at any angle; another
    horizontal direction is no set point of this map (ValueError), nor is a trim the solver
    does not find (TrimError)."""
    vx, vy, vz = (float(v) for v in velocity)
    if not all(math.isfinite(v) for v in (vx, vy, vz)):
        raise ValueError(f"velocity {[vx, vy, vz]} is not finite")
    if vx < 0.0 or vy < 0.0 or (vx != 0.0 and vy != 0.0):
        raise ValueError(f"velocity {[vx, vy, vz]} m/s: the trim map holds flight along +x (longitudinal) or +y "
                         "(lateral), at any climb angle, without yawing")
    horizontal = vx if vx != 0.0 else vy
    speed = math.hypot(horizontal, vz)
    climb_deg = math.degrees(math.atan2(vz, horizontal)) if speed > 0.0 else 0.0
    if vy != 0.0:
        return lateral_set_point(model, speed, climb_deg, guess=guess)
    return longitudinal_set_point(model, speed, climb_deg, guess=guess)


def _pitch_quaternion(theta: float) -> tuple[float, float, float, float]:
    return math.cos(0.5 * theta), 0.0, math.sin(0.5 * theta), 0.0


def _state(z: FloatArray) -> FloatArray:
    x = np.zeros(rb.N_STATE)
    for i, (r, l) in enumerate(zip(_WING, _WING_LEFT)):
        x[r] = x[l] = z[i]
    x[rb.S_QW:rb.S_QZ + 1] = _pitch_quaternion(z[4])
    x[rb.S_U] = z[5]
    x[rb.S_W] = z[6]
    x[rb.S_Q] = z[7]
    return x


def _cmd(z: FloatArray) -> FloatArray:
    return np.array([z[8], z[9], 0.0, 0.0])


def _scales(model: rb.RoboBeeModel) -> FloatArray:
    p = model.params
    ww = 2.0 * math.pi * p.actuator_frequency_hz
    wf = 2.0 * math.pi * p.flapping_frequency_hz
    return np.array([0.5, 0.5, 0.5 * wf, 0.5 * wf, 0.1, 0.1, 0.1, 1.0, 0.5 * ww * ww, 0.05 * ww * ww])


def _residual(z: FloatArray, plant: Plant, model: rb.RoboBeeModel, speed: float, climb: float,
              steps: int) -> FloatArray:
    x0 = _state(z)
    T = model.period
    xT = wingbeat_map(plant, x0, _cmd(z), T, steps)
    scale = _scales(model)
    theta_t = 2.0 * math.atan2(xT[rb.S_QY], xT[rb.S_QW])
    res = [(xT[i] - x0[i]) / scale[k] for k, i in enumerate(_WING)]
    res.append(math.remainder(theta_t - z[4], 2.0 * math.pi) / scale[4])
    res += [(xT[rb.S_U] - z[5]) / scale[5], (xT[rb.S_W] - z[6]) / scale[6], (xT[rb.S_Q] - z[7]) / scale[7]]
    # displacement over T against V* T (cos γ*, sin γ*), as a mean velocity
    res.append((xT[rb.S_X] - x0[rb.S_X] - speed * T * math.cos(climb)) / (T * scale[5]))
    res.append((xT[rb.S_Z] - x0[rb.S_Z] - speed * T * math.sin(climb)) / (T * scale[5]))
    return np.array(res)


def _clamped_wing_orbit(model: rb.RoboBeeModel, u_a: float, u_p: float, body: FloatArray,
                        steps: int) -> FloatArray:
    """Wing states at phase 0 after the wings have settled with the body held (a guess)."""
    plant = rb.RoboBeePlant(model, clamped=True)
    x = rb.initial_state(model, u_a, u_p)
    x[rb.S_U] = body[0]
    x[rb.S_W] = body[1]
    T = model.period
    x, _ = flow(plant, x, np.array([u_a, u_p, 0.0, 0.0]), 12 * T, T / steps)
    return np.array([x[i] for i in _WING])


def _max_stroke_deg(plant: Plant, model: rb.RoboBeeModel, sp_state: FloatArray, cmd: FloatArray,
                    steps: int) -> float:
    T = model.period
    _, states = flow(plant, sp_state, cmd, T, T / steps, record_every=1)
    return math.degrees(float(np.max(np.abs(states[:, [rb.S_PHI_R, rb.S_PHI_L]]))))


def longitudinal_set_point(model: rb.RoboBeeModel, speed: float, climb_deg: float = 0.0,
                           guess: SetPoint | None = None,
                           steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
                           tolerance: float = 1e-10) -> SetPoint:
    """The symmetric set point for V* = ``speed`` at γ* = ``climb_deg`` (Eq. 47, 51-52).

    ``guess``: a nearby set point to continue from (a sweep over speed passes the last
    one); without it the guess is built from the wings' clamped orbit at the input whose
    clamped mean lift equals the weight. Raises TrimError if the solver does not converge.
    """
    if speed < 0.0 or not math.isfinite(speed):
        raise ValueError(f"speed must be finite and >= 0, got {speed}")
    climb = math.radians(climb_deg)
    plant = rb.RoboBeePlant(model)
    steps = steps_per_period
    if guess is not None:
        z0 = np.concatenate([[guess.state[i] for i in _WING],
                             [2.0 * math.atan2(guess.state[rb.S_QY], guess.state[rb.S_QW]),
                              guess.state[rb.S_U], guess.state[rb.S_W], guess.state[rb.S_Q]],
                             guess.cmd[:2]])
        # rotate the velocity guess toward the new command direction
        if speed > 0.0:
            theta = z0[4]
            vx, vz = speed * math.cos(climb), speed * math.sin(climb)
            z0[5] = math.cos(theta) * vx - math.sin(theta) * vz
            z0[6] = math.sin(theta) * vx + math.cos(theta) * vz
    else:
        weight = model.params.mass * model.params.gravity
        ww = 2.0 * math.pi * model.params.actuator_frequency_hz
        wf = 2.0 * math.pi * model.params.flapping_frequency_hz
        ref = 2.0 * math.radians(30.0) * abs(complex(ww * ww - wf * wf, 2.0 * model.params.actuator_damping * ww * wf))
        lift = clamped_wingbeat(model, np.array([ref, 0.0, 0.0, 0.0]), settle_wingbeats=8, steps_per_period=steps).force[2]
        u_a = ref * math.sqrt(weight / lift)   # lift ∝ amplitude²
        wings = _clamped_wing_orbit(model, u_a, 0.0, np.zeros(2), steps)
        vx, vz = speed * math.cos(climb), speed * math.sin(climb)
        z0 = np.concatenate([wings, [0.0, vx, vz, 0.0, u_a, 0.0]])
    return _solve("longitudinal", _residual, _state, _cmd, z0, _scales(model), plant, model, speed, climb_deg,
                  steps, tolerance, max_nfev=400)


def _solve(direction: str, residual, state, command, z0: FloatArray, scale: FloatArray, plant: Plant,
           model: rb.RoboBeeModel, speed: float, climb_deg: float, steps: int, tolerance: float,
           max_nfev: int) -> SetPoint:
    """Damped Gauss-Newton on ``residual``; the set point, or TrimError saying how far it got."""
    sol = least_squares(residual, z0, x_scale=scale, args=(plant, model, speed, math.radians(climb_deg), steps),
                        method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=max_nfev)
    worst = float(np.max(np.abs(sol.fun)))
    if not np.all(np.isfinite(sol.x)) or worst > tolerance:
        raise TrimError(f"no {direction} set point for V*={speed} m/s, γ*={climb_deg}°: residual {worst:.2e} "
                        f"after {sol.nfev} evaluations ({sol.message})")
    x_star = state(sol.x)
    cmd = command(sol.x)
    return SetPoint(speed=speed, climb_deg=climb_deg, direction=direction, state=x_star, cmd=cmd,
                    max_stroke_deg=_max_stroke_deg(plant, model, x_star, cmd, steps),
                    residual=worst, steps_per_period=steps)


def hover_set_point(model: rb.RoboBeeModel, steps_per_period: int = DEFAULT_STEPS_PER_PERIOD) -> SetPoint:
    """Hover (Eq. 55-56): x*(T) = x*(0) at rest."""
    return longitudinal_set_point(model, 0.0, 0.0, steps_per_period=steps_per_period)


# Lateral flight (Eq. 53-54, β* = 90°): sideways along the body's +y axis (to the left;
# flight to the right is its mirror image), world +y. It keeps the robot's fore-aft
# mirror symmetry (x → −x with a half-wingbeat shift), so u_p = u_y = 0; every other
# state of the orbit is free, because that symmetry only relates a state to its value
# half a wingbeat later (the pitch at phase 0 is not zero, as in hover). Unknowns:
#     z = (φ, ψ, φ̇, ψ̇ of each wing, roll, pitch, yaw, u, v, w, p, q, r; u_a, u_r)   (19)
# residuals: all 17 states periodic and the displacement over T equal to
# V* T (0, cos γ*, sin γ*) (20; the symmetry makes the system consistent).
_WINGS = _WING + _WING_LEFT
_BODY = (rb.S_U, rb.S_V, rb.S_W, rb.S_P, rb.S_Q, rb.S_R)


def _euler_quaternion(roll: float, pitch: float, yaw: float) -> FloatArray:
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def _lateral_state(z: FloatArray) -> FloatArray:
    x = np.zeros(rb.N_STATE)
    for k, i in enumerate(_WINGS):
        x[i] = z[k]
    x[rb.S_QW:rb.S_QZ + 1] = _euler_quaternion(z[8], z[9], z[10])
    for k, i in enumerate(_BODY):
        x[i] = z[11 + k]
    return x


def _lateral_cmd(z: FloatArray) -> FloatArray:
    return np.array([z[17], 0.0, 0.0, z[18]])


def _lateral_scales(model: rb.RoboBeeModel) -> FloatArray:
    s = _scales(model)
    return np.concatenate([s[:4], s[:4], [0.1] * 3, [0.1] * 3, [1.0] * 3, [s[8], s[9]]])


def _lateral_residual(z: FloatArray, plant: Plant, model: rb.RoboBeeModel, speed: float, climb: float,
                      steps: int) -> FloatArray:
    x0 = _lateral_state(z)
    T = model.period
    xT = wingbeat_map(plant, x0, _lateral_cmd(z), T, steps)
    scale = _lateral_scales(model)
    res = [(xT[i] - x0[i]) / scale[k] for k, i in enumerate(_WINGS)]
    res += list(relative_rotation(xT[rb.S_QW:rb.S_QZ + 1], x0[rb.S_QW:rb.S_QZ + 1]) / scale[8])
    res += [(xT[i] - x0[i]) / scale[11 + k] for k, i in enumerate(_BODY)]
    target = speed * T * np.array([0.0, math.cos(climb), math.sin(climb)])
    res += list((xT[rb.S_X:rb.S_Z + 1] - x0[rb.S_X:rb.S_Z + 1] - target) / (T * scale[11]))
    return np.array(res)


def lateral_set_point(model: rb.RoboBeeModel, speed: float, climb_deg: float = 0.0,
                      guess: SetPoint | None = None,
                      steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
                      tolerance: float = 1e-10) -> SetPoint:
    """The set point for sideways flight at V* = ``speed``, γ* = ``climb_deg`` (Eq. 53-54).

    ``guess``: a nearby set point (hover, or the last lateral one of a sweep); default
    hover. Raises TrimError if the solver does not converge.
    """
    if speed < 0.0 or not math.isfinite(speed):
        raise ValueError(f"speed must be finite and >= 0, got {speed}")
    climb = math.radians(climb_deg)
    plant = rb.RoboBeePlant(model)
    steps = steps_per_period
    start = guess if guess is not None else hover_set_point(model, steps)
    x = start.state
    roll, pitch, yaw = quaternion_to_euler(x[rb.S_QW:rb.S_QZ + 1])
    z0 = np.concatenate([[x[i] for i in _WINGS], [roll, pitch, yaw], [x[i] for i in _BODY],
                         [start.cmd[rb.U_A], start.cmd[rb.U_R]]])
    if start.direction != "lateral" or start.speed == 0.0:
        # body velocity toward the commanded world direction
        z0[11:14] = speed * np.array([0.0, math.cos(climb), math.sin(climb)])
    return _solve("lateral", _lateral_residual, _lateral_state, _lateral_cmd, z0, _lateral_scales(model), plant,
                  model, speed, climb_deg, steps, tolerance, max_nfev=1000)
