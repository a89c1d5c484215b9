"""Design of the four-bar robot's once-per-wingbeat regulator (Vejdani et al. §5.2).

1. Linearise the wingbeat map at the hovering limit cycle: A = ∂P/∂x (the 12 section
   coordinates of flapping_sil.autopilot.fourbar_regulator) and B = ∂P/∂u (the six
   durations), central differences through the kink-aligned wingbeat integrator.
2. The discrete LQR for weights Q, R: K = (R + BᵀPB)⁻¹ BᵀPA with P the solution of the
   discrete algebraic Riccati equation — Eq. (5)'s constraint, which makes every
   candidate K stabilising.
3. Eq. (5)'s objective: the paper minimises the largest closed-loop eigenvalue magnitude,
   J = max |λ_i(A − BK)|, over the design. The weights start from Bryson's rule
   (:class:`RegulatorWeights`); the search scales the position, attitude, velocity and
   rate weights (the input weight stays), each within ``decades`` of that start
   (Nelder-Mead on the log-scales). The paper prints no bound. Without one J keeps
   falling toward high-gain designs that the linear map calls fast and the robot does
   not survive: with two decades J = 0.883 and the nonlinear model falls from a 5°
   nose-down start, with one decade J = 0.905 and it recovers from 30° (docs/fourbar.md
   §7 gives the sweep). The bound is part of the design and is reported with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.optimize import minimize

from flapping_sil.analysis import periodic
from flapping_sil.analysis.fourbar_trim import HoverOrbit
from flapping_sil.autopilot.fourbar_regulator import COORDINATES, FourBarGains, section_coordinates
from flapping_sil.config import param
from flapping_sil.models import fourbar as fb

__all__ = ["Design", "DesignError", "GROUPS", "RegulatorWeights", "design_at", "design_regulator", "linearised_map",
           "lqr"]

FloatArray = NDArray[np.float64]
GROUPS = ("position", "attitude", "velocity", "rate")


class DesignError(RuntimeError):
    """The design does not stabilise the linearised wingbeat map."""


@dataclass(frozen=True)
class RegulatorWeights:
    """Bryson's rule: the deviation of each coordinate, and of each duration as a share of
    the period, that costs one unit; ``decades``: how far Eq. (5)'s search may scale
    each state group's weight (0: plain LQR on these weights)."""

    position: float = param(0.01, unit="m", lo=0.0, lo_open=True, hi=10.0)
    attitude: float = param(0.1, unit="rad", lo=0.0, lo_open=True, hi=10.0)
    velocity: float = param(0.1, unit="m/s", lo=0.0, lo_open=True, hi=100.0)
    rate: float = param(1.0, unit="rad/s", lo=0.0, lo_open=True, hi=1000.0)
    input: float = param(0.05, unit="T", lo=0.0, lo_open=True, hi=1.0, doc="each duration, as a share of T")
    decades: float = param(1.0, lo=0.0, hi=4.0, doc="how far Eq. (5)'s search may scale each state group's weight")
    # the feasible command: each duration within these shares of its trim value
    input_low: float = param(0.25, lo=0.0, lo_open=True, hi=1.0)
    input_high: float = param(1.75, lo=1.0, hi=10.0)


@dataclass(frozen=True)
class Design:
    gains: FourBarGains
    a: FloatArray
    b: FloatArray
    open_loop_eigenvalues: NDArray[np.complex128]
    closed_loop_eigenvalues: NDArray[np.complex128]
    bryson_radius: float               # max |λ| of plain LQR on the starting weights
    log_scales: FloatArray             # the search's result per GROUPS entry (log10)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.closed_loop_eigenvalues)))


def linearised_map(model: fb.FourBarModel, orbit: HoverOrbit, eps: float = 1e-6,
                   rel: float = 1e-5) -> tuple[FloatArray, FloatArray]:
    """(A, B) of the wingbeat map at the limit cycle, in section coordinates; B per second
    of duration (central differences of ``eps`` per coordinate and ``rel`` × u* per input)."""
    plant = fb.FourBarPlant(model)
    space = periodic.TangentSpace(fb.STATE_NAMES)
    assert space.names == COORDINATES
    steps = orbit.steps_per_piece
    a = periodic.state_jacobian(lambda x: fb.fly_wingbeat(plant, x, orbit.control, steps), space, orbit.state, eps)
    b = periodic.input_jacobian(lambda x, u: fb.fly_wingbeat(plant, x, u, steps), space, orbit.state,
                                orbit.control, rel * orbit.control)
    return a, b


def lqr(a: FloatArray, b: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
    """Discrete LQR gain for x_{k+1} = A x_k + B u_k, cost Σ xᵀQx + uᵀRu."""
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def _weights(w: RegulatorWeights, period: float, log_scales: FloatArray) -> tuple[FloatArray, FloatArray]:
    q = 1.0 / np.repeat([w.position, w.attitude, w.velocity, w.rate], 3) ** 2
    q = q * np.repeat(10.0 ** log_scales, 3)
    r = np.full(6, 1.0 / (w.input * period) ** 2)
    return np.diag(q), np.diag(r)


def design_regulator(model: fb.FourBarModel, orbit: HoverOrbit,
                     weights: RegulatorWeights = RegulatorWeights()) -> Design:
    """The regulator's gains at the limit cycle (module docstring)."""
    a, b = linearised_map(model, orbit)
    period = orbit.period

    def radius(z: FloatArray) -> float:
        q, r = _weights(weights, period, np.clip(z, -weights.decades, weights.decades))
        try:
            k = lqr(a, b, q, r)
        except (np.linalg.LinAlgError, ValueError):
            return 10.0
        return float(np.max(np.abs(np.linalg.eigvals(a - b @ k))))

    start = np.zeros(len(GROUPS))
    bryson = radius(start)
    if weights.decades > 0.0:
        found = minimize(radius, start, method="Nelder-Mead",
                         options={"maxiter": 4000, "xatol": 1e-4, "fatol": 1e-7, "initial_simplex":
                                  np.vstack([start, start + 0.5 * weights.decades * np.eye(len(GROUPS))])})
        z = np.clip(found.x, -weights.decades, weights.decades)
        if radius(z) > bryson:
            z = start
    else:
        z = start
    return design_at(orbit, weights, a, b, z, bryson)


def design_at(orbit: HoverOrbit, weights: RegulatorWeights, a: FloatArray, b: FloatArray, log_scales: FloatArray,
              bryson_radius: float = float("nan")) -> Design:
    """The LQR design on the linearised map (A, B) for the state groups' weights scaled by
    10^``log_scales`` (GROUPS order); DesignError if it does not stabilise the map."""
    z = np.asarray(log_scales, dtype=float)
    q, r = _weights(weights, orbit.period, z)
    try:
        k = lqr(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"no LQR solution for these weights ({exc})") from None
    closed = np.linalg.eigvals(a - b @ k)
    if np.max(np.abs(closed)) >= 1.0:
        raise DesignError(f"the regulator leaves |λ| = {np.max(np.abs(closed)):.4f} on the wingbeat map")
    u_star = orbit.control
    attitude = orbit.state[fb.S_QW:fb.S_QZ + 1].copy()
    gains = FourBarGains(u_star=u_star.copy(), x_star=section_coordinates(orbit.state, attitude),
                         attitude_star=attitude, gain=k, u_min=weights.input_low * u_star,
                         u_max=weights.input_high * u_star, min_segment=float(weights.input_low * np.min(u_star)))
    return Design(gains, a, b, np.linalg.eigvals(a), closed, bryson_radius, z)
