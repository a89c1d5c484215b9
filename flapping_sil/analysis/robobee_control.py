"""Design of the RoboBee's wingbeat regulator (flapping_sil.autopilot.robobee_regulator).

1. Linearise the wingbeat map at the set point: A = ∂P/∂x (tangent coordinates) and
   B = ∂P/∂u, central differences (flapping_sil.analysis.periodic).
2. Keep what the regulator knows: the 11 regulated body coordinates and the 4 stroke
   coordinates; eliminate the passive wing pitch (ψ, ψ̇ of both wings), whose modes decay
   by 25× or more per wingbeat, by its quasi-static response w = (I − A_ww)⁻¹(A_wk k + B_w u)
   (a Schur complement). Yaw, neutral at hover and not regulated, is left out.
3. Discrete LQR on the reduced map for (u_a, u_p, u_r) — u_y has no authority at hover
   and stays at its trim.
4. Check the design on the whole map: every closed-loop eigenvalue inside the unit circle
   but the neutral yaw direction, else refuse it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from flapping_sil.analysis import periodic
from flapping_sil.analysis.periodic import TangentSpace, linearise_map, wingbeat_map
from flapping_sil.analysis.robobee_trim import SetPoint
from flapping_sil.autopilot.robobee_regulator import (
    BODY_COORDINATES, STROKE_COORDINATES, RegulatorGains, body_coordinates,
)
from flapping_sil.models import robobee as rb

__all__ = ["DesignError", "Design", "RegulatorWeights", "design_regulator", "input_jacobian", "linearise"]

FloatArray = NDArray[np.float64]
_PITCH = ("pitch_right", "pitch_left", "pitch_rate_right", "pitch_rate_left")
_REGULATED_INPUTS = (rb.U_A, rb.U_P, rb.U_R)


class DesignError(RuntimeError):
    """The regulator does not stabilise the linearised wingbeat map."""


@dataclass(frozen=True)
class RegulatorWeights:
    """Bryson's rule: the deviation of each coordinate and input that costs one unit.
    Inputs are fractions of the trim amplitude input (u_a, u_r) or of ω_w² (u_p, a
    bias of 1 rad of mean stroke)."""

    position: float = 0.01          # m
    attitude: float = 0.1           # rad
    velocity: float = 0.1           # m/s
    rate: float = 2.0               # rad/s
    stroke: float = 1.0             # rad (the stroke's own state: weighted lightly)
    stroke_rate: float = 1e3        # rad/s
    amplitude_input: float = 0.1    # × u_a*
    pitch_input: float = 0.1        # × ω_w²
    roll_input: float = 0.1         # × u_a*


@dataclass(frozen=True)
class Design:
    gains: RegulatorGains
    closed_loop_eigenvalues: NDArray[np.complex128]   # whole map, yaw left out
    open_loop_eigenvalues: NDArray[np.complex128]


def input_jacobian(plant, set_point: SetPoint, period: float, rel: float = 1e-4) -> FloatArray:
    """∂P/∂u of the wingbeat map at the set point, tangent coordinates (central differences)."""
    steps = set_point.steps_per_period
    scale = np.array([set_point.cmd[rb.U_A], 1.0, 1.0, set_point.cmd[rb.U_A]])
    scale[1] = scale[2] = (2.0 * math.pi / period) ** 2     # ~ω² of the drive
    return periodic.input_jacobian(lambda x, u: wingbeat_map(plant, x, u, period, steps),
                                   TangentSpace(plant.state_names), set_point.state, set_point.cmd, rel * scale)


def _input_bounds(model: rb.RoboBeeModel, u_star: FloatArray) -> tuple[FloatArray, FloatArray]:
    p = model.params
    ww = 2.0 * math.pi * p.actuator_frequency_hz
    full_stroke = u_star[rb.U_A] * math.radians(p.stroke_limit_deg) / rb.stroke_amplitude(model, u_star[rb.U_A])
    bias = ww * ww * math.radians(p.stroke_limit_deg) * 0.5
    return (np.array([0.0, -bias, -bias, -0.5 * full_stroke]),
            np.array([full_stroke, bias, bias, 0.5 * full_stroke]))


def linearise(model: rb.RoboBeeModel, set_point: SetPoint) -> tuple[FloatArray, FloatArray]:
    """(A, B) of the wingbeat map at ``set_point``, tangent coordinates (step 1)."""
    plant = rb.RoboBeePlant(model)
    a = linearise_map(plant, set_point.state, set_point.cmd, model.period, set_point.steps_per_period)
    return a, input_jacobian(plant, set_point, model.period)


def design_regulator(model: rb.RoboBeeModel, set_point: SetPoint,
                     weights: RegulatorWeights = RegulatorWeights(),
                     linearisation: tuple[FloatArray, FloatArray] | None = None) -> Design:
    """The regulator's gains at ``set_point`` (module docstring); ``linearisation``: the
    (A, B) of :func:`linearise` at this set point, when already known (a weight search)."""
    plant = rb.RoboBeePlant(model)
    period = model.period
    names = TangentSpace(plant.state_names).names
    a, b = linearisation if linearisation is not None else linearise(model, set_point)
    kept = [names.index(n) for n in BODY_COORDINATES + STROKE_COORDINATES]
    gone = [names.index(n) for n in _PITCH]
    a_kk = a[np.ix_(kept, kept)]
    a_kg = a[np.ix_(kept, gone)]
    quasi = np.linalg.solve(np.eye(len(gone)) - a[np.ix_(gone, gone)],
                            np.hstack([a[np.ix_(gone, kept)], b[gone]]))
    a_r = a_kk + a_kg @ quasi[:, :len(kept)]
    b_r = (b[kept] + a_kg @ quasi[:, len(kept):])[:, list(_REGULATED_INPUTS)]

    w = weights
    ww = 2.0 * math.pi * model.params.actuator_frequency_hz
    u_a = set_point.cmd[rb.U_A]
    q_scale = np.array([w.position] * 3 + [w.attitude] * 2 + [w.velocity] * 3 + [w.rate] * 3
                       + [w.stroke, w.stroke_rate] * 2)
    r_scale = np.array([w.amplitude_input * u_a, w.pitch_input * ww * ww, w.roll_input * u_a])
    q = np.diag(1.0 / q_scale ** 2)
    r = np.diag(1.0 / r_scale ** 2)
    try:
        p_are = scipy.linalg.solve_discrete_are(a_r, b_r, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"no LQR solution for these weights ({exc})") from None
    k3 = np.linalg.solve(r + b_r.T @ p_are @ b_r, b_r.T @ p_are @ a_r)
    gain = np.zeros((4, len(kept)))
    gain[list(_REGULATED_INPUTS)] = k3

    # the whole map (every wing state, yaw left out) under this feedback
    no_yaw = [i for i, n in enumerate(names) if n != "rot_z"]
    k_full = np.zeros((4, len(names)))
    k_full[:, kept] = gain
    closed = (a - b @ k_full)[np.ix_(no_yaw, no_yaw)]
    eig_closed = np.linalg.eigvals(closed)
    eig_open = np.linalg.eigvals(a[np.ix_(no_yaw, no_yaw)])
    # the neutral position directions stay neutral only if not regulated; here they are
    if np.max(np.abs(eig_closed)) >= 1.0 - 1e-6:
        raise DesignError(f"the regulator leaves |λ| = {np.max(np.abs(eig_closed)):.4f} on the whole wingbeat map")

    stroke = [names.index(n) for n in STROKE_COORDINATES]
    body_star = body_coordinates(set_point.state, set_point.state[rb.S_QW:rb.S_QZ + 1])
    u_min, u_max = _input_bounds(model, set_point.cmd)
    gains = RegulatorGains(
        u_star=set_point.cmd.copy(), body_star=body_star,
        attitude_star=set_point.state[rb.S_QW:rb.S_QZ + 1].copy(),
        velocity_world=set_point.velocity_world,
        gain=gain, stroke_a=a[np.ix_(stroke, stroke)], stroke_b=b[stroke], period=period,
        u_min=u_min, u_max=u_max)
    return Design(gains, eig_closed, eig_open)
