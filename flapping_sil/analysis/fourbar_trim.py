"""The four-bar robot's hovering limit cycle (Vejdani et al. §4): a fixed point of the
wingbeat (Poincaré) map x_{k+1} = P(x_k, u_k), Eq. (4), with the section at the start of
the downstroke (where the paper's contact plates sense the wing).

The paper finds its limit cycle by multiple shooting with an objective (minimum power,
minimum frequency...) it does not print. Here the cycle is the one of the symmetric
wingbeat, t₁ = t₂ on the downstroke and t₃ = t₄ on the upstroke, both wings alike: what
is left free is the period T (the wingbeat frequency the paper leaves unstated, found from
the weight) and the downstroke's share of it. With the robot's left-right symmetry the
lateral states stay at zero, so the fixed point is longitudinal: unknowns
(T, share, u₀, w₀, q₀, θ₀) — body velocity, pitch rate and pitch at the section — and
residuals the changes of (u, w, q, θ) and of the position (x, z) over one wingbeat
(a hover returns to where it started). The map is evaluated by single shooting over the
whole wingbeat with :func:`flapping_sil.models.fourbar.fly_wingbeat`; one wingbeat is
short against the body's modes, so single shooting converges (multiple shooting is the
paper's choice for its general problem, not needed here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from flapping_sil.models import fourbar as fb
from flapping_sil.models.plant import Plant

__all__ = ["HoverOrbit", "TrimError", "hover_orbit", "quasi_steady_period"]

FloatArray = NDArray[np.float64]
DEFAULT_STEPS_PER_PIECE = 40


class TrimError(RuntimeError):
    """No hovering limit cycle was found."""


@dataclass(frozen=True)
class HoverOrbit:
    """The limit cycle at the start of the downstroke: state x* (drive phase 0, at the
    origin), control u*, and the residual of x* = P(x*, u*) (scaled, see _residual)."""

    state: FloatArray
    control: FloatArray
    residual: float
    steps_per_piece: int

    @property
    def period(self) -> float:
        return float(self.control[0] + self.control[1] + self.control[2] + self.control[3])

    @property
    def frequency(self) -> float:
        return 1.0 / self.period


def quasi_steady_period(model: fb.FourBarModel) -> float:
    """The period at which the symmetric wingbeat's mean lift equals the weight, from the
    blade elements alone (body at rest, α = θ_w on every strip): the starting guess of the
    trim and a check of it. Two wings lift ρ C_l c S³ mean(σ̇²) / 3; each stroke sweeps 2φ₀
    in T/2 with a triangular rate profile, whose mean square is (4/3)(4φ₀/T)²."""
    p = model.params
    cl = p.lift_cl0 * math.sin(2.0 * math.radians(p.wing_pitch_deg))
    # two wings, ∫ ½ ρ C_l c (σ̇ r)² dr over the span = ρ C_l c S³ σ̇² / 6 per wing
    lift_per_rate2 = 2.0 * p.air_density * cl * p.wing_chord * p.wing_length ** 3 / 6.0
    mean_rate2 = model.weight / lift_per_rate2
    # triangular profile, peak 2 × mean rate 4φ₀/T: mean square = (4/3)(4φ₀/T)²
    return 4.0 * model.phi0 * math.sqrt(4.0 / 3.0 / mean_rate2)


def _state(z: FloatArray) -> FloatArray:
    x = fb.hover_state()
    x[fb.S_U] = z[2]
    x[fb.S_W] = z[3]
    x[fb.S_Q] = z[4]
    x[fb.S_QW] = math.cos(0.5 * z[5])
    x[fb.S_QY] = math.sin(0.5 * z[5])
    return x


def _control(z: FloatArray) -> FloatArray:
    return fb.symmetric_control(z[0], z[1])


def _pitch(x: FloatArray) -> float:
    return 2.0 * math.atan2(x[fb.S_QY], x[fb.S_QW])


def _residual(z: FloatArray, plant: Plant, steps: int, scale: FloatArray) -> FloatArray:
    x0 = _state(z)
    try:
        x1 = fb.fly_wingbeat(plant, x0, _control(z), steps)
    except ValueError:
        return np.full(6, 1e3)
    r = np.array([x1[fb.S_U] - x0[fb.S_U], x1[fb.S_W] - x0[fb.S_W], x1[fb.S_Q] - x0[fb.S_Q],
                  _pitch(x1) - _pitch(x0), x1[fb.S_X] - x0[fb.S_X], x1[fb.S_Z] - x0[fb.S_Z]])
    return r / scale


def hover_orbit(model: fb.FourBarModel, steps_per_piece: int = DEFAULT_STEPS_PER_PIECE,
                tolerance: float = 1e-10) -> HoverOrbit:
    """The symmetric hovering limit cycle (module docstring); TrimError if none is found."""
    plant = fb.FourBarPlant(model)
    t_guess = quasi_steady_period(model)
    # residuals in the units one wingbeat of free fall would give them
    g = model.params.gravity
    scale = np.array([g * t_guess, g * t_guess, 1.0, 0.1, 0.5 * g * t_guess ** 2, 0.5 * g * t_guess ** 2])
    z0 = np.array([t_guess, 0.5, 0.0, 0.0, 0.0, 0.0])
    lo = np.array([0.2 * t_guess, 0.2, -5.0, -5.0, -50.0, -1.0])
    hi = np.array([5.0 * t_guess, 0.8, 5.0, 5.0, 50.0, 1.0])
    sol = least_squares(_residual, z0, args=(plant, steps_per_piece, scale), bounds=(lo, hi),
                        x_scale=np.array([t_guess, 0.1, 0.1, 0.1, 1.0, 0.1]), jac="3-point", diff_step=1e-7,
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
    res = float(np.max(np.abs(sol.fun)))
    if not np.isfinite(res) or res > tolerance:
        raise TrimError(f"no hovering limit cycle: residual {res:.3g} after {sol.nfev} evaluations "
                        f"(started from T = {t_guess * 1e3:.2f} ms)")
    return HoverOrbit(_state(sol.x), _control(sol.x), res, steps_per_piece)
