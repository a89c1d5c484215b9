"""Exact dynamic mode decomposition (Clawson et al. 2020 §VIII, Eq. 64-66; Kutz et al.
2016 ch. 1), written plainly with numpy's SVD.

Snapshots x_k of a system sampled every Δt (here: once per wingbeat) are stacked as
X₁ = [x_1 … x_{N−1}], X₂ = [x_2 … x_N]; several trajectories are stacked side by side.
The best-fit A with X₂ ≈ A X₁ is found in the rank-r subspace of X₁'s SVD
(X₁ ≈ U Σ Vᴴ): Ã = Uᴴ X₂ V Σ⁻¹, eigenvalues of Ã are A's, and its exact DMD modes are
Φ = X₂ V Σ⁻¹ W. Truncating r suppresses measurement noise, as the paper does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["DMD", "dmd", "eigenplane_normal", "snapshot_pairs"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DMD:
    """Result of :func:`dmd`: eigenvalues λ (per Δt), exact modes Φ (columns), the reduced
    operator Ã, the rank used and X₁'s singular values."""

    eigenvalues: NDArray[np.complex128]
    modes: NDArray[np.complex128]
    reduced: NDArray[np.complex128]
    rank: int
    singular_values: FloatArray

    def operator(self) -> NDArray[np.complex128]:
        """The full-state A = Φ Λ Φ⁺ (real up to rounding for real data)."""
        return self.modes @ np.diag(self.eigenvalues) @ np.linalg.pinv(self.modes)


def snapshot_pairs(trajectories: Sequence[FloatArray]) -> tuple[FloatArray, FloatArray]:
    """X₁, X₂ (states as columns) from trajectories given as (N_i, n) arrays, one pair per
    consecutive samples of each trajectory (Eq. 65)."""
    firsts = []
    seconds = []
    for traj in trajectories:
        traj = np.asarray(traj, dtype=float)
        if traj.ndim != 2 or len(traj) < 2:
            raise ValueError("each trajectory needs at least two samples of a state vector")
        firsts.append(traj[:-1].T)
        seconds.append(traj[1:].T)
    return np.hstack(firsts), np.hstack(seconds)


def dmd(x1: FloatArray, x2: FloatArray, rank: int | None = None) -> DMD:
    """Exact DMD of X₂ ≈ A X₁ with the SVD truncated to ``rank`` (default: numerical rank)."""
    x1 = np.asarray(x1, dtype=float)
    x2 = np.asarray(x2, dtype=float)
    if x1.shape != x2.shape:
        raise ValueError(f"X1 {x1.shape} and X2 {x2.shape} differ in shape")
    u, s, vh = np.linalg.svd(x1, full_matrices=False)
    if rank is None:
        rank = int(np.sum(s > s[0] * max(x1.shape) * np.finfo(float).eps))
    if not 1 <= rank <= len(s):
        raise ValueError(f"rank {rank} outside 1..{len(s)}")
    u = u[:, :rank]
    v = vh[:rank].conj().T
    s_inv = 1.0 / s[:rank]
    reduced = u.conj().T @ x2 @ v * s_inv
    lam, w = np.linalg.eig(reduced)
    phi = (x2 @ v * s_inv) @ w
    return DMD(lam, phi, reduced, rank, s)


def eigenplane_normal(mode: NDArray[np.complex128], components: Sequence[int]) -> FloatArray:
    """Unit normal Re(v) × Im(v) of the plane a complex mode spans in three chosen state
    components (Eq. 67-68), its sign fixed so its largest component is positive."""
    v = np.asarray(mode)[list(components)]
    if v.shape != (3,):
        raise ValueError("an eigenplane needs exactly three state components")
    n = np.cross(v.real, v.imag)
    norm = np.linalg.norm(n)
    if norm == 0.0:
        raise ValueError("the mode is real in these components: it spans no plane")
    n = n / norm
    return n if n[np.argmax(np.abs(n))] > 0 else -n
