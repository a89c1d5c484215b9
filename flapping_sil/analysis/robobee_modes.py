"""Dominant modes of the RoboBee at a set point (Clawson et al. 2020 §VII-VIII, Table 1).

Two ways, as the paper does: the eigen-decomposition of the linearised wingbeat map at
the set point (the model's modes, Eq. 62-63), and DMD on trajectories sampled once per
wingbeat (Eq. 64-66) — here simulated open-loop flights from perturbed set-point states,
the stand-in for the paper's 15 Vicon flights. The longitudinal mode lives in
(pitch, u, q), the lateral one in (roll, v, p); their eigenplane normals (Eq. 67-69)
compare the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.dmd import DMD, dmd, eigenplane_normal, snapshot_pairs
from flapping_sil.analysis.periodic import Modes, TangentSpace, linearise_map, modes
from flapping_sil.analysis.robobee_trim import SetPoint
from flapping_sil.analysis.wingbeat import flow
from flapping_sil.autopilot.robobee_regulator import body_coordinates
from flapping_sil.models import robobee as rb

__all__ = ["BODY_STATES", "DominantMode", "LATERAL_PLANE", "LONGITUDINAL_PLANE", "dominant_modes",
           "map_modes", "simulated_dmd", "stroboscopic_body_states"]

FloatArray = NDArray[np.float64]

#: The body states DMD observes, in this order (attitude as a body rotation vector).
BODY_STATES = ("roll", "pitch", "u", "v", "w", "p", "q", "r")
#: Eigenplane components (Eq. 67-68): (pitch, u, q) and (roll, v, p) within BODY_STATES.
LONGITUDINAL_PLANE = (1, 2, 6)
LATERAL_PLANE = (0, 3, 5)
_LONGITUDINAL = (1, 2, 4, 6)
_LATERAL = (0, 3, 5, 7)


@dataclass(frozen=True)
class DominantMode:
    """One mode: λ per wingbeat, ω = |ln λ|/T [rad/s], ζ = −cos∠ln λ, its eigenvector
    over BODY_STATES and, for an oscillatory (complex) mode, its eigenplane normal. A real
    mode (λ > 1: ζ = −1, exponential divergence) has no plane: ``normal`` is None."""

    eigenvalue: complex
    omega: float
    zeta: float
    vector: NDArray[np.complex128]
    normal: FloatArray | None

    @property
    def oscillatory(self) -> bool:
        return self.normal is not None


def _family(v: NDArray[np.complex128]) -> str:
    lon = float(np.linalg.norm(v[list(_LONGITUDINAL)]))
    lat = float(np.linalg.norm(v[list(_LATERAL)]))
    return "longitudinal" if lon > lat else "lateral"


def _dominant(eigenvalues: NDArray[np.complex128], vectors: NDArray[np.complex128], period: float
              ) -> dict[str, DominantMode]:
    """The least stable mode of each family, told apart by where the eigenvector lives
    (the symmetric robot's longitudinal and lateral modes do not mix): its least stable
    slow complex pair (|λ| ≥ 0.5: the wing-coupled pairs decay 4× per wingbeat), or, where
    the family has none, its largest real eigenvalue (the paper's steep-climb regime of two
    real eigenvalues). Neutral directions (λ = 1) are skipped."""
    found: dict[str, DominantMode] = {}
    order = np.argsort(-np.abs(eigenvalues))
    for oscillatory in (True, False):
        for k in order:
            lam = complex(eigenvalues[k])
            if oscillatory != (abs(lam.imag) > 1e-9) or lam.imag < -1e-9 or abs(lam - 1.0) < 1e-6:
                continue
            if oscillatory and abs(lam) < 0.5:
                continue
            v = vectors[:, k]
            family = _family(v)
            if family in found:
                continue
            plane = LONGITUDINAL_PLANE if family == "longitudinal" else LATERAL_PLANE
            log = complex(np.log(lam))
            found[family] = DominantMode(lam, abs(log) / period, -math.cos(math.atan2(log.imag, log.real)),
                                         v, eigenplane_normal(v, plane) if oscillatory else None)
    return found


def _body_rows(space: TangentSpace) -> list[int]:
    names = space.names
    return [names.index(n) for n in ("rot_x", "rot_y", "u", "v", "w", "p", "q", "r")]


def map_modes(set_point: SetPoint, model: rb.RoboBeeModel) -> tuple[Modes, FloatArray]:
    """Modes and Jacobian of the wingbeat map at ``set_point`` (tangent coordinates)."""
    plant = rb.RoboBeePlant(model)
    jac = linearise_map(plant, set_point.state, set_point.cmd, model.period, set_point.steps_per_period)
    return modes(jac, model.period), jac


def dominant_modes(set_point: SetPoint, model: rb.RoboBeeModel) -> dict[str, DominantMode]:
    """The model's longitudinal and lateral modes at ``set_point`` (Table 1, simulation)."""
    found, _ = map_modes(set_point, model)
    rows = _body_rows(TangentSpace(rb.STATE_NAMES))
    return _dominant(found.eigenvalues, found.eigenvectors[rows], model.period)


def stroboscopic_body_states(states: FloatArray, reference: FloatArray) -> FloatArray:
    """BODY_STATES of states sampled once per wingbeat, the attitude as the body rotation
    vector from the set point's attitude ``reference`` (qw..qz): the regulator's body
    coordinates without the position."""
    return np.array([body_coordinates(x, reference)[3:] for x in states]).reshape(len(states), len(BODY_STATES))


def simulated_dmd(set_point: SetPoint, model: rb.RoboBeeModel, trials: int = 15, wingbeats: int = 12,
                  perturbation: float = 1e-3, noise: float = 0.0, rank: int | None = None,
                  seed: int = 0, skip: int = 2) -> tuple[DMD, dict[str, DominantMode]]:
    """DMD of open-loop flights from perturbed set-point states (Eq. 64-66).

    Each trial starts at the set point with every body state perturbed by a normal draw of
    relative size ``perturbation`` (angles in rad, speeds in m/s, rates in rad/s scaled by
    the wingbeat frequency), flies ``wingbeats`` wingbeats at u*, and is sampled once per
    wingbeat; the first ``skip`` samples are dropped while the wings settle (their modes
    decay by ≥ 4× per wingbeat). ``noise``: standard deviation of measurement noise added
    to every sample (same units). Returns the DMD of the body-state deviations from the
    set point's and the dominant modes it identifies.
    """
    plant = rb.RoboBeePlant(model)
    T = model.period
    steps = set_point.steps_per_period
    rng = np.random.default_rng(seed)
    ref_body = stroboscopic_body_states(set_point.state[None, :], set_point.state[rb.S_QW:rb.S_QZ + 1])[0]
    rate_scale = 2.0 * math.pi * model.params.flapping_frequency_hz * 0.01
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, rate_scale, rate_scale, rate_scale])
    trajectories = []
    space = TangentSpace(rb.STATE_NAMES)
    rows = _body_rows(space)
    for _ in range(trials):
        xi = np.zeros(len(space.names))
        xi[rows] = perturbation * scale * rng.standard_normal(len(BODY_STATES))
        x0 = space.retract(set_point.state, xi)
        _, states = flow(plant, x0, set_point.cmd, wingbeats * T, T / steps, record_every=steps)
        body = stroboscopic_body_states(states, set_point.state[rb.S_QW:rb.S_QZ + 1]) - ref_body
        if noise > 0.0:
            body = body + noise * scale * rng.standard_normal(body.shape)
        trajectories.append(body[skip:])
    x1, x2 = snapshot_pairs(trajectories)
    result = dmd(x1, x2, rank)
    # exact DMD modes live in the observed body states directly
    return result, _dominant(result.eigenvalues, result.modes, T)
