"""The four-bar robot's wingbeat: four variable-time segments per wing (Vejdani et al.
§5.1, Fig. 7), and the crank motion that makes it through the linkage (§2, Eq. 2).

Each wing's angular velocity is piecewise linear and continuous over the wingbeat: from 0
at the start of the downstroke to a peak φ̇₀ after t₁, back to 0 after t₂ (the stroke
reversal), to the upstroke's peak φ̇₁ after t₃, back to 0 after t₄. The flapping angle is
then C¹. The four-bar fixes the sweep of every stroke at 2φ₀ (φ₀ half the range):

    2φ₀ = ½ (t₁ + t₂) |φ̇₀| = ½ (t₃ + t₄) |φ̇₁|

so the peaks follow from the times and the wing returns to its start after each wingbeat.
Both wings reverse together: t_R1 + t_R2 = t_L1 + t_L2 and t_R3 + t_R4 = t_L3 + t_L4, which
leaves the paper's control vector u = (t_R1, t_R2, t_R3, t_R4, t_L1, t_L3). The downstroke
runs from φ = +φ₀ (about mid-swing) to −φ₀.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from flapping_sil.models.fourbar_linkage import Linkage

__all__ = ["WingTimes", "crank_schedule", "from_control", "wing_motion"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WingTimes:
    """One wing's four segment durations [s] (t₁, t₂ downstroke; t₃, t₄ upstroke)."""

    t1: float
    t2: float
    t3: float
    t4: float

    def __post_init__(self) -> None:
        times = (self.t1, self.t2, self.t3, self.t4)
        if not all(math.isfinite(t) and t > 0.0 for t in times):
            raise ValueError(f"segment durations must be finite and positive, got {times}")

    @property
    def period(self) -> float:
        return self.t1 + self.t2 + self.t3 + self.t4

    def peaks(self, phi0: float) -> tuple[float, float]:
        """(φ̇₀, φ̇₁): the down- and upstroke's peak rates for a sweep of 2φ₀ each."""
        return -4.0 * phi0 / (self.t1 + self.t2), 4.0 * phi0 / (self.t3 + self.t4)


def from_control(u: ArrayLike) -> tuple[WingTimes, WingTimes]:
    """(right, left) segment durations of the control vector u = (t_R1, t_R2, t_R3, t_R4,
    t_L1, t_L3); ValueError if a derived duration t_L2 or t_L4 is not positive."""
    u = np.asarray(u, dtype=float)
    if u.shape != (6,) or not np.all(np.isfinite(u)):
        raise ValueError(f"the control vector is 6 finite durations (t_R1..t_R4, t_L1, t_L3), got {u!r}")
    right = WingTimes(*u[:4])
    t_l2 = u[0] + u[1] - u[4]
    t_l4 = u[2] + u[3] - u[5]
    return right, WingTimes(u[4], t_l2, u[5], t_l4)


def wing_motion(times: WingTimes, phi0: float, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(φ, φ̇, φ̈) of one wing at times ``t`` (wrapped into the wingbeat), φ about mid-swing."""
    t = np.mod(np.asarray(t, dtype=float), times.period)
    w0, w1 = times.peaks(phi0)
    edges = np.cumsum([0.0, times.t1, times.t2, times.t3, times.t4])
    # per segment: start angle, start rate, acceleration
    starts = []
    angle, rate = phi0, 0.0
    for k, (dur, target) in enumerate(zip((times.t1, times.t2, times.t3, times.t4), (w0, 0.0, w1, 0.0))):
        acc = (target - rate) / dur
        starts.append((angle, rate, acc))
        angle += rate * dur + 0.5 * acc * dur * dur
        rate = target
    seg = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, 3)
    a0 = np.array([s[0] for s in starts])[seg]
    r0 = np.array([s[1] for s in starts])[seg]
    acc = np.array([s[2] for s in starts])[seg]
    tau = t - edges[seg]
    return a0 + r0 * tau + 0.5 * acc * tau * tau, r0 + acc * tau, acc


def crank_schedule(linkage: Linkage, times: WingTimes, phi0: float, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Crank angle β(t) and speed β̇(t) that make the wing follow ``times`` through the
    linkage (§5.2's last step): on each stroke φ(β) is monotonic, so β is found by root
    search on that stroke's half of the crank turn, and β̇ = φ̇ / G(β) (Eq. 2). ``phi0``
    must be half the linkage's swing. β is unwrapped: it grows through the wingbeat."""
    lo, hi, b_min, b_max = linkage.swing()
    if abs(0.5 * (hi - lo) - phi0) > 1e-6 * max(phi0, 1e-12):
        raise ValueError(f"φ₀ = {math.degrees(phi0):.4f}° is not half the linkage's swing "
                         f"({math.degrees(0.5 * (hi - lo)):.4f}°)")
    mid = 0.5 * (hi + lo)
    down_len = (b_min - b_max) % (2.0 * math.pi)
    up_len = 2.0 * math.pi - down_len
    phi, rate, _ = wing_motion(times, phi0, t)
    t_wrapped = np.mod(np.asarray(t, dtype=float), times.period)
    turns = np.floor(np.asarray(t, dtype=float) / times.period)
    beta = np.empty_like(phi)
    for i, (target, tw) in enumerate(zip(np.ravel(phi), np.ravel(t_wrapped))):
        target = min(max(target + mid, lo), hi)
        if tw < times.t1 + times.t2:         # downstroke: β from b_max over down_len
            a, b = b_max, b_max + down_len
        else:
            a, b = b_max + down_len, b_max + 2.0 * math.pi
        f = lambda x: float(linkage.flap_angle(x)) - target      # noqa: E731
        fa, fb = f(a), f(b)
        if fa == 0.0:
            beta.flat[i] = a
        elif fb == 0.0:
            beta.flat[i] = b
        else:
            beta.flat[i] = brentq(f, a, b, xtol=1e-14)
    beta = beta + 2.0 * math.pi * turns
    g = linkage.flap_rate(beta)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta_rate = np.where(np.abs(g) > 1e-12, rate / g, np.nan)
    return beta, beta_rate
