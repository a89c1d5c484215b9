"""The four-bar linkage that flaps the four-bar robot's wings (Vejdani et al. §2, Eq. 1-2).

A motor turns the crank L1 continuously about O; the coupler L2 drives the rocker L3, the
wing gear, about its pivot R, a distance L4 from O (the ground link). With O at the
origin, R at (0, L4) and the crank pin at P = L1 (cos β, sin β):

    W = |RP| = √(L1² + L4² − 2 L4 L1 sin β)
    γ = atan(L1 cos β / (L4 − L1 sin β))            the angle of RP from −y toward +x
    φ = −asin((−L2² + W² + L3²) / (2 W L3)) + γ       Eq. (1)

which puts the rocker tip at Q = R + L3 (cos φ, sin φ) with |PQ| = L2 (the closure the
tests check). Its rate at crank speed β̇ is Eq. (2), φ̇ = G(β) β̇, written here through
dγ/dβ and dW/dβ as the paper does. The wing's stroke is φ about its mid-swing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Linkage", "LinkageError"]

FloatArray = NDArray[np.float64]


class LinkageError(ValueError):
    """Link lengths that do not make a crank-rocker (the crank cannot turn all the way)."""


@dataclass(frozen=True)
class Linkage:
    """Link lengths [m]: crank L1, coupler L2, rocker (wing gear) L3, ground L4."""

    crank: float
    coupler: float
    rocker: float
    ground: float

    def __post_init__(self) -> None:
        links = (self.crank, self.coupler, self.rocker, self.ground)
        if not all(math.isfinite(v) and v > 0.0 for v in links):
            raise LinkageError(f"link lengths must be finite and positive, got {links}")
        shortest, longest = min(links), max(links)
        others = sum(links) - shortest - longest
        if self.crank != shortest or shortest + longest > others:
            raise LinkageError(f"links {links} are not a crank-rocker: the crank must be the shortest link and "
                               "shortest + longest ≤ the other two (Grashof)")

    def _w_gamma(self, beta: FloatArray) -> tuple[FloatArray, FloatArray]:
        l1, l4 = self.crank, self.ground
        w = np.sqrt(l1 * l1 + l4 * l4 - 2.0 * l4 * l1 * np.sin(beta))
        gamma = np.arctan2(l1 * np.cos(beta), l4 - l1 * np.sin(beta))
        return w, gamma

    def flap_angle(self, beta: ArrayLike) -> FloatArray:
        """φ(β), Eq. (1) [rad]."""
        beta = np.asarray(beta, dtype=float)
        w, gamma = self._w_gamma(beta)
        l2, l3 = self.coupler, self.rocker
        return -np.arcsin((-l2 * l2 + w * w + l3 * l3) / (2.0 * w * l3)) + gamma

    def flap_rate(self, beta: ArrayLike, beta_rate: ArrayLike = 1.0) -> FloatArray:
        """φ̇ = G(β) β̇, Eq. (2) [rad/s] (with β̇ = 1: the transmission ratio G)."""
        beta = np.asarray(beta, dtype=float)
        l1, l2, l3, l4 = self.crank, self.coupler, self.rocker, self.ground
        w, gamma = self._w_gamma(beta)
        phi = self.flap_angle(beta)
        g1 = np.cos(gamma) ** 2 * (l1 * l1 - l1 * l4 * np.sin(beta)) / (l4 - l1 * np.sin(beta)) ** 2
        g2 = -l4 * l1 * np.cos(beta) / w
        g = ((-4.0 * w * w * l3 * g2 + 2.0 * l3 * g2 * (-l2 * l2 + l3 * l3 + w * w))
             / (4.0 * w * w * l3 * l3 * np.cos(gamma - phi)) + g1)
        return g * np.asarray(beta_rate, dtype=float)

    def pins(self, beta: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Crank pin P, rocker tip Q (both (n, 2)) and the rocker pivot R."""
        beta = np.asarray(beta, dtype=float)
        p = self.crank * np.stack([np.cos(beta), np.sin(beta)], axis=-1)
        phi = self.flap_angle(beta)
        r = np.array([0.0, self.ground])
        q = r + self.rocker * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        return p, q, r

    def transmission_angles(self, samples: int = 2001) -> tuple[float, float]:
        """Smallest and largest angle between coupler and rocker over a crank turn [rad]
        (a linkage transmits force well while it stays far from 0 and π)."""
        beta = np.linspace(0.0, 2.0 * math.pi, samples)
        p, q, r = self.pins(beta)
        a = p - q
        b = r - q
        cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
        mu = np.arccos(np.clip(cos, -1.0, 1.0))
        return float(mu.min()), float(mu.max())

    def swing(self, samples: int = 20001) -> tuple[float, float, float, float]:
        """(φ_min, φ_max, β at φ_min, β at φ_max) over a crank turn."""
        beta = np.linspace(0.0, 2.0 * math.pi, samples)
        phi = self.flap_angle(beta)
        i, j = int(np.argmin(phi)), int(np.argmax(phi))
        return float(phi[i]), float(phi[j]), float(beta[i]), float(beta[j])

    def amplitude(self) -> float:
        """Peak-to-peak swing φ_max − φ_min [rad]."""
        lo, hi, _, _ = self.swing()
        return hi - lo

    def stroke_split(self) -> float:
        """Share of a crank turn spent on the stroke from φ_max to φ_min (the downstroke);
        0.5 is a quick-return-free linkage."""
        _, _, b_min, b_max = self.swing()
        return ((b_min - b_max) % (2.0 * math.pi)) / (2.0 * math.pi)

    def strokes(self, samples: int = 2001) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The two strokes at constant β̇ = 1 as (φ, φ̇) samples each: the downstroke from
        φ_max to φ_min, the upstroke back (Fig. 3's φ̇–φ curves)."""
        _, _, b_min, b_max = self.swing()
        down = b_max + np.linspace(0.0, (b_min - b_max) % (2.0 * math.pi), samples)
        up = b_min + np.linspace(0.0, (b_max - b_min) % (2.0 * math.pi), samples)
        return self.flap_angle(down), self.flap_rate(down), self.flap_angle(up), self.flap_rate(up)

    def asymmetry(self, samples: int = 401) -> float:
        """J_design = ∫ (φ̇_US(φ) + φ̇_DS(φ))² dφ at β̇ = 1 (§2): zero when the upstroke's
        angular-velocity profile mirrors the downstroke's."""
        phi_d, rate_d, phi_u, rate_u = self.strokes()
        lo, hi, _, _ = self.swing()
        grid = np.linspace(lo, hi, samples)
        # φ falls along the downstroke and rises along the upstroke: interpolate each on φ
        down = np.interp(grid, phi_d[::-1], rate_d[::-1])
        up = np.interp(grid, phi_u, rate_u)
        return float(np.trapezoid((up + down) ** 2, grid))
