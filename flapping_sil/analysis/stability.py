"""Closed-loop stability maps over forward speed and PD gains (Kajak et al. 2019 §3-4).

For every forward speed V the level-flight trim (:func:`~flapping_sil.analysis.trim.
level_flight_trim`) is found and the reduced Nimble linearised once about it
(:func:`~flapping_sil.analysis.linearise.linearise_trim`); the continuous closed loop of
§4.1 (parallel PD on θ and q, optional 2nd-order Butterworth command filter, frequency held
at trim; :func:`~flapping_sil.analysis.linearise.closed_loop_matrices`) is then built for
the whole K_D (× K_P) grid at once and its eigenvalues computed in one batched call.

Speeds without a level trim (servo dihedral or flapping frequency beyond its limit,
solver failure) or whose trim is at the servo limit (not linearisable) are masked, and
the reasons are counted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flapping_sil.analysis.linearise import (
    SaturatedTrimError, closed_loop_matrices, damping_ratio, linearise_trim,
)
from flapping_sil.analysis.trim import TrimError, level_flight_trim
from flapping_sil.models.nimble import U_DIH, NimbleParams

__all__ = ["NOMINAL_KD", "NOMINAL_KP", "REASON_SATURATED", "StabilityMap", "stability_map"]

#: Paper gains (Kajak et al. 2019 §4.1): rad of dihedral per rad, per rad/s.
NOMINAL_KP = 0.511
NOMINAL_KD = 0.0654
#: Mask reason of a trim whose servo dihedral sits at the clip limit.
REASON_SATURATED = "servo_saturated"

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class StabilityMap:
    """Result of :func:`stability_map`.

    Grid arrays have shape (n_speed, n_kd) when the map was computed for one K_P
    (``kp_values`` has length 1, ``has_kp_axis`` False) and (n_speed, n_kd, n_kp) otherwise.

    Attributes:
        speeds: forward speeds V [m/s].
        kd_values: K_D values [s].
        kp_values: K_P values [rad/rad].
        max_real: largest real part of the closed-loop eigenvalues [1/s]; NaN where masked.
        stable: max_real < 0 (False where masked).
        min_damping: damping ratio −Re λ/|λ| of the least damped closed-loop mode (NaN
            where masked).
        least_damped_omega: |λ| of that mode [rad/s] (NaN where masked).
        trim_failed: per speed, True if no usable trim (shape (n_speed,)).
        fail_reasons: per speed, the TrimError reason or "" (tuple of str).
        reason_counts: number of masked speeds per reason.
        trim_pitch, trim_dihedral, trim_dihedral_effective, trim_frequency: per speed
        wing_speed_ratio_u, wing_speed_ratio_w: |u|/U and |w|/U of each trim, U = Φ f R
            (the linear drag holds to ≈ 1, acceptably to 2: §3.1)
            [rad, rad, rad, Hz] (NaN where masked).
        filter: whether the command filter was in the loop.
        filter_cutoff_hz: its cutoff [Hz].
        dihedral_correction: the c_corr the map was computed with [s/m].
    """

    speeds: FloatArray
    kd_values: FloatArray
    kp_values: FloatArray
    max_real: FloatArray
    stable: NDArray[np.bool_]
    min_damping: FloatArray
    least_damped_omega: FloatArray
    trim_failed: NDArray[np.bool_]
    fail_reasons: tuple[str, ...]
    reason_counts: Mapping[str, int]
    trim_pitch: FloatArray
    trim_dihedral: FloatArray
    trim_dihedral_effective: FloatArray
    trim_frequency: FloatArray
    wing_speed_ratio_u: FloatArray
    wing_speed_ratio_w: FloatArray
    filter: bool
    filter_cutoff_hz: float
    dihedral_correction: float
    has_kp_axis: bool

    def boundary_kd(self, kp_index: int = 0) -> tuple[FloatArray, FloatArray]:
        """Per speed, the smallest and largest K_D of the grid that are stable.

        NaN where no grid K_D is stable (or the speed is masked). Only the grid's
        resolution is claimed; the stable set need not be an interval (check ``stable``).
        """
        st = self.stable if not self.has_kp_axis else self.stable[:, :, kp_index]
        lo = np.full(self.speeds.size, np.nan)
        hi = np.full(self.speeds.size, np.nan)
        for i in range(self.speeds.size):
            ok = np.flatnonzero(st[i])
            if ok.size:
                lo[i], hi[i] = self.kd_values[ok[0]], self.kd_values[ok[-1]]
        return lo, hi


def _as_grid(values: ArrayLike, name: str) -> FloatArray:
    arr = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a non-empty 1-D sequence of finite numbers")
    return arr


def stability_map(
    params: NimbleParams,
    speeds: ArrayLike,
    kd_values: ArrayLike,
    kp: float = NOMINAL_KP,
    kp_values: ArrayLike | None = None,
    filter: bool = True,
    filter_cutoff_hz: float = 15.0,
) -> StabilityMap:
    """Closed-loop stability of level flight over V × K_D (× K_P) (Kajak et al. 2019 §4.1).

    Args:
        params: Nimble parameters (c_corr, limits, ... as given).
        speeds: forward speeds V [m/s].
        kd_values: derivative gains K_D [s].
        kp: the proportional gain when ``kp_values`` is None.
        kp_values: optional K_P grid; adds a third axis to every grid array.
        filter: include the 2nd-order Butterworth command filter.
        filter_cutoff_hz: its cutoff (15 Hz on the Nimble).
    """
    v = _as_grid(speeds, "speeds")
    kd = _as_grid(kd_values, "kd_values")
    has_kp_axis = kp_values is not None
    kps = _as_grid(kp_values if has_kp_axis else kp, "kp_values")
    n_v, n_kd, n_kp = v.size, kd.size, kps.size
    kd_g, kp_g = np.meshgrid(kd, kps, indexing="ij")  # (n_kd, n_kp)

    max_real = np.full((n_v, n_kd, n_kp), np.nan)
    min_zeta = np.full((n_v, n_kd, n_kp), np.nan)
    omega = np.full((n_v, n_kd, n_kp), np.nan)
    failed = np.zeros(n_v, dtype=bool)
    reasons = [""] * n_v
    pitch, dih, dih_eff, freq, ratio_u, ratio_w = (np.full(n_v, np.nan) for _ in range(6))

    for i, speed in enumerate(v):
        try:
            trim = level_flight_trim(params, float(speed))
            a_r, b_r = linearise_trim(params, trim)
        except TrimError as exc:
            failed[i], reasons[i] = True, exc.reason
            continue
        except SaturatedTrimError:
            failed[i], reasons[i] = True, REASON_SATURATED
            continue
        pitch[i], dih[i] = trim.pitch, trim.dihedral
        dih_eff[i], freq[i] = trim.dihedral_effective, trim.frequency
        # where the linear drag holds (§3.1): body speeds against the wing speed U = Φ f R
        ratio_u[i], ratio_w[i] = (abs(c) / params.wing_speed(trim.frequency) for c in (trim.u, trim.w))
        a_cl = closed_loop_matrices(a_r, b_r, kp_g, kd_g, filter_cutoff_hz, filter,
                                    input_index=U_DIH)
        lam = np.linalg.eigvals(a_cl)                    # (n_kd, n_kp, n)
        zeta = damping_ratio(lam)
        max_real[i] = lam.real.max(axis=-1)
        k = np.argmin(zeta, axis=-1)
        min_zeta[i] = np.take_along_axis(zeta, k[..., None], axis=-1)[..., 0]
        omega[i] = np.abs(np.take_along_axis(lam, k[..., None], axis=-1)[..., 0])

    stable = np.where(np.isnan(max_real), False, max_real < 0.0)
    if not has_kp_axis:
        max_real, min_zeta, omega, stable = (arr[:, :, 0] for arr in (max_real, min_zeta, omega, stable))
    return StabilityMap(
        speeds=v, kd_values=kd, kp_values=kps, max_real=max_real, stable=stable,
        min_damping=min_zeta, least_damped_omega=omega, trim_failed=failed,
        fail_reasons=tuple(reasons), reason_counts=dict(Counter(r for r in reasons if r)),
        trim_pitch=pitch, trim_dihedral=dih, trim_dihedral_effective=dih_eff,
        trim_frequency=freq, wing_speed_ratio_u=ratio_u, wing_speed_ratio_w=ratio_w,
        filter=bool(filter), filter_cutoff_hz=float(filter_cutoff_hz),
        dihedral_correction=float(params.dihedral_correction), has_kp_axis=has_kp_axis)
