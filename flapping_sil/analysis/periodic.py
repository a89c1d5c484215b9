"""Periodic orbits of wingbeat-resolved plants: the wingbeat (Poincaré) map, its
linearisation and the modes it defines (Clawson et al. 2020 §VII, Eq. 59-63).

Robot-neutral: a plant whose state holds a unit quaternion (``qw qx qy qz``) and a drive
phase (``drive_phase``) is linearised in tangent coordinates: the quaternion becomes a
rotation vector in the body frame, the phase is dropped (every map starts at phase 0),
every other state stays as it is. So the map of a RoboBee has the paper's 20 states.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.wingbeat import flow
from flapping_sil.frames import quaternion_multiply, relative_rotation, rotation_exp
from flapping_sil.models.plant import Plant

__all__ = ["Modes", "TangentSpace", "input_jacobian", "linearise_map", "modes", "state_jacobian", "wingbeat_map"]

FloatArray = NDArray[np.float64]
QUATERNION = ("qw", "qx", "qy", "qz")
PHASE = "drive_phase"


@dataclass(frozen=True)
class TangentSpace:
    """Local coordinates of a plant's state around a reference state."""

    state_names: tuple[str, ...]

    @property
    def _quat(self) -> int:
        return self.state_names.index("qw") if "qw" in self.state_names else -1

    @property
    def names(self) -> tuple[str, ...]:
        out: list[str] = []
        for name in self.state_names:
            if name == PHASE:
                continue
            if name == "qw":
                out += ["rot_x", "rot_y", "rot_z"]
            elif name in QUATERNION:
                continue
            else:
                out.append(name)
        return tuple(out)

    def retract(self, ref: FloatArray, xi: FloatArray) -> FloatArray:
        """The state at local coordinates ``xi`` around ``ref`` (attitude: ref ⊗ exp(xi))."""
        x = np.array(ref, dtype=float)
        k = 0
        for i, name in enumerate(self.state_names):
            if name == PHASE or (name in QUATERNION and name != "qw"):
                continue
            if name == "qw":
                x[i:i + 4] = quaternion_multiply(ref[i:i + 4], rotation_exp(xi[k:k + 3]))
                k += 3
            else:
                x[i] = ref[i] + xi[k]
                k += 1
        return x

    def local(self, x: FloatArray, ref: FloatArray) -> FloatArray:
        """Local coordinates of ``x`` around ``ref`` (attitude: log(ref⁻¹ ⊗ x), body frame)."""
        out: list[float] = []
        for i, name in enumerate(self.state_names):
            if name == PHASE or (name in QUATERNION and name != "qw"):
                continue
            if name == "qw":
                out += list(relative_rotation(x[i:i + 4], ref[i:i + 4]))
            else:
                out.append(x[i] - ref[i])
        return np.array(out)


def wingbeat_map(plant: Plant, x0: FloatArray, cmd: FloatArray, period: float,
                 steps_per_period: int, periods: int = 1) -> FloatArray:
    """x(kT) from x(0) at constant ``cmd`` (Eq. 59-60), the drive phase reset to 0 first."""
    x = np.array(x0, dtype=float)
    if PHASE in plant.state_names:
        x[plant.state_names.index(PHASE)] = 0.0
    xf, _ = flow(plant, x, cmd, periods * period, period / steps_per_period)
    return xf


def linearise_map(plant: Plant, x_star: FloatArray, cmd: FloatArray, period: float,
                  steps_per_period: int, eps: float = 1e-6) -> FloatArray:
    """Jacobian of the wingbeat map at ``x_star`` in tangent coordinates (central
    differences of step ``eps`` per coordinate, Eq. 62)."""
    return state_jacobian(lambda x: wingbeat_map(plant, x, cmd, period, steps_per_period),
                          TangentSpace(plant.state_names), x_star, eps)


def state_jacobian(step: Callable[[FloatArray], FloatArray], space: TangentSpace, x_star: FloatArray,
                   eps: float = 1e-6) -> FloatArray:
    """∂step/∂x at ``x_star`` in ``space``'s tangent coordinates, for any one-wingbeat map
    ``step`` (central differences of step ``eps`` per coordinate)."""
    base = step(x_star)
    n = len(space.names)
    jac = np.empty((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        plus = step(space.retract(x_star, d))
        minus = step(space.retract(x_star, -d))
        jac[:, j] = (space.local(plus, base) - space.local(minus, base)) / (2.0 * eps)
    return jac


def input_jacobian(step: Callable[[FloatArray, FloatArray], FloatArray], space: TangentSpace, x_star: FloatArray,
                   u_star: FloatArray, du: FloatArray) -> FloatArray:
    """∂step/∂u at (``x_star``, ``u_star``) in tangent coordinates, for a one-wingbeat map
    ``step(x, u)``; central differences of ``du`` (one step per input)."""
    base = step(x_star, u_star)
    jac = np.empty((len(space.names), len(u_star)))
    for j in range(len(u_star)):
        d = np.zeros(len(u_star))
        d[j] = du[j]
        plus = step(x_star, u_star + d)
        minus = step(x_star, u_star - d)
        jac[:, j] = (space.local(plus, base) - space.local(minus, base)) / (2.0 * du[j])
    return jac


@dataclass(frozen=True)
class Modes:
    """Eigen-decomposition of a discrete map with step ``period`` (Eq. 63).

    ``omega`` = |ln λ| / T and ``zeta`` = −cos ∠ln λ as Clawson et al. 2020 define them
    (§VIII): for λ = e^{sT} with s = −ζω ± iω√(1−ζ²) they are the continuous ω and ζ;
    ζ < 0 is an unstable mode."""

    eigenvalues: NDArray[np.complex128]
    eigenvectors: NDArray[np.complex128]
    omega: FloatArray
    zeta: FloatArray


def modes(jac: FloatArray, period: float) -> Modes:
    """Modes of the map ``jac`` (eigenvalues sorted by decreasing |λ|)."""
    lam, vec = np.linalg.eig(jac)
    order = np.argsort(-np.abs(lam))
    lam = lam[order]
    vec = vec[:, order]
    with np.errstate(divide="ignore", invalid="ignore"):
        log = np.log(lam.astype(complex))
        omega = np.abs(log) / period
        zeta = -np.cos(np.angle(log))
    return Modes(lam, vec, omega, zeta)
