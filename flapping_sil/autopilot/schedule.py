"""A K_D schedule over forward speed, designed on the linearised closed loop.

The example of a second controller design (Kajak et al. 2019 §4.5-4.6 show K_D matters
most at speed): at each forward speed of a grid, the K_D of a candidate set that gives
the largest least-damping ratio of the continuous closed loop (analysis.stability) with
the nominal K_P; between grid speeds the gain is interpolated linearly, and held beyond.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flapping_sil.analysis.stability import stability_map
from flapping_sil.autopilot.pd import scheduled_gain
from flapping_sil.models.nimble import NimbleParams


@dataclass(frozen=True)
class GainSchedule:
    speeds: np.ndarray   # m/s, increasing
    kd: np.ndarray       # s

    def __call__(self, speed: float) -> float:
        return float(scheduled_gain(float(speed), self.speeds, self.kd, len(self.speeds)))


def design_kd_schedule(params: NimbleParams, kp: float, speeds=np.linspace(0.0, 4.0, 9),
                       candidates=np.linspace(0.02, 0.16, 29)) -> GainSchedule:
    """Best-damped K_D per speed; speeds without a level trim keep the neighbour's gain."""
    smap = stability_map(params, speeds, candidates, kp=kp)
    damping = np.where(smap.stable, smap.min_damping, -np.inf)
    best = np.full(len(speeds), np.nan)
    for i in range(len(speeds)):
        if not smap.trim_failed[i] and np.isfinite(damping[i]).any():
            best[i] = candidates[int(np.argmax(damping[i]))]
    if np.isnan(best).all():
        raise ValueError("no speed of the grid has a stable trimmed closed loop: cannot schedule K_D")
    ok = ~np.isnan(best)
    return GainSchedule(np.asarray(speeds, dtype=float)[ok], best[ok])
