"""Named perturbations of a 6-DOF body's state at a wingbeat's start (Vejdani et al. §6's
nose-down start and others), for any robot whose state holds the 13 body states
(flapping_sil.models.rigid_body) from some index on."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flapping_sil.config import ConfigError, param
from flapping_sil.frames import quaternion_multiply, rotation_exp

__all__ = ["PERTURBATIONS", "PerturbationSpec", "perturb"]

#: name -> (what, body axis); sizes in degrees (attitude), deg/s (rates) or m/s
#: (velocities). Nose down is positive pitch (FLU: about +y); a negative axis flips the sign.
PERTURBATIONS = {
    "nose_down": ("attitude", 1),
    "nose_up": ("attitude", -1),
    "roll": ("attitude", 0),
    "yaw": ("attitude", 2),
    "pitch_rate": ("rate", 1),
    "roll_rate": ("rate", 0),
    "lateral_gust": ("velocity", 1),
    "vertical_gust": ("velocity", 2),
    "forward_gust": ("velocity", 0),
}


def perturb(x: NDArray[np.float64], body_index: int, kind: str, size: float) -> NDArray[np.float64]:
    """A copy of the state ``x`` with one perturbation of its body (states from ``body_index``:
    position, qw..qz, body velocity, body rate): the attitude turned about a body axis, or a
    body rate or velocity component changed."""
    if kind not in PERTURBATIONS:
        raise ValueError(f"unknown perturbation {kind!r}; known: {', '.join(PERTURBATIONS)}")
    if not math.isfinite(size):
        raise ValueError(f"perturbation size must be finite, got {size}")
    what, axis = PERTURBATIONS[kind]
    sign = -1.0 if axis < 0 else 1.0
    axis = abs(axis)
    out = np.array(x, dtype=float)
    q = body_index + 3
    if what == "attitude":
        rot = np.zeros(3)
        rot[axis] = sign * math.radians(size)
        out[q:q + 4] = quaternion_multiply(out[q:q + 4], rotation_exp(rot))
    elif what == "rate":
        out[body_index + 10 + axis] += sign * math.radians(size)
    else:
        out[body_index + 7 + axis] += sign * size
    return out


@dataclass(frozen=True)
class PerturbationSpec:
    """A scenario's ``perturbation:``: one of :data:`PERTURBATIONS` and its size, or none."""

    kind: str = param("none", doc="none, or one of PERTURBATIONS")
    size: float = param(0.0, lo=-1e3, hi=1e3, doc="deg (attitude), deg/s (rates) or m/s (velocities)")

    def validate(self, source: str, prefix: str) -> None:
        if self.kind != "none" and self.kind not in PERTURBATIONS:
            raise ConfigError(source, f"{prefix}kind", f"{self.kind!r} is not none or one of {', '.join(PERTURBATIONS)}")

    def apply(self, x: NDArray[np.float64], body_index: int) -> NDArray[np.float64]:
        """``x`` perturbed (a copy; ``x`` itself when there is no perturbation)."""
        return np.array(x, dtype=float) if self.kind == "none" else perturb(x, body_index, self.kind, self.size)
