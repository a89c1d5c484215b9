"""The four-bar robot's once-per-wingbeat regulator (Vejdani et al. §5.2; pure numerics).

At the start of every downstroke — the Poincaré section, sensed by the contact plates —
the regulator maps the state deviation from the hovering limit cycle to the wingbeat's six
segment durations and holds them for the wingbeat:

    δx_k = x_k ⊖ x*        position from the hover point (world), attitude as the body
                           rotation vector log(q*⁻¹ ⊗ q), body velocity, body rates
    u_k  = u* − K δx_k

K is the discrete LQR gain on the linearised wingbeat map (flapping_sil.analysis.
fourbar_control). The durations are then kept feasible: each within its bounds, and the
left wing's derived t_L2 = t_R1 + t_R2 − t_L1 and t_L4 = t_R3 + t_R4 − t_L3 no shorter
than the shortest segment allowed (t_L1, t_L3 give way), so every command is a wingbeat
the linkage can make (§5.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flapping_sil._jit import njit
from flapping_sil.autopilot.gains_file import NpzRecord
from flapping_sil.frames import relative_rotation_kernel
from flapping_sil.models import fourbar as fb

__all__ = ["COORDINATES", "FourBarGains", "OncePerWingbeatRegulator", "regulator_kernel", "section_coordinates",
           "section_coordinates_kernel"]

FloatArray = NDArray[np.float64]

#: The state at the section, in the regulator's (tangent) coordinates, in this order.
COORDINATES = ("x", "y", "z", "rot_x", "rot_y", "rot_z", "u", "v", "w", "p", "q", "r")


@dataclass(frozen=True)
class FourBarGains(NpzRecord):
    """Everything the regulator needs at run time (no model, no solver): ``u_star`` (6),
    the limit cycle's section coordinates ``x_star`` (12; position: the hover point),
    ``attitude_star`` (its quaternion, qw..qz, the attitude is measured from), ``gain``
    (6 × 12), the bounds ``u_min``/``u_max`` (6) and ``min_segment`` [s] for the derived
    durations."""

    u_star: FloatArray
    x_star: FloatArray
    attitude_star: FloatArray
    gain: FloatArray
    u_min: FloatArray
    u_max: FloatArray
    min_segment: float

    @property
    def period(self) -> float:
        return float(np.sum(self.u_star[:4]))


@njit
def section_coordinates_kernel(x, attitude_star, out):
    """COORDINATES of the four-bar state ``x`` into ``out`` (module docstring)."""
    rot = relative_rotation_kernel(attitude_star, x[fb.S_QW], x[fb.S_QX], x[fb.S_QY], x[fb.S_QZ])
    out[0] = x[fb.S_X]
    out[1] = x[fb.S_Y]
    out[2] = x[fb.S_Z]
    out[3] = rot[0]
    out[4] = rot[1]
    out[5] = rot[2]
    for i in range(6):
        out[6 + i] = x[fb.S_U + i]


def section_coordinates(x: FloatArray, attitude_star: FloatArray) -> FloatArray:
    """COORDINATES of a four-bar state (:func:`section_coordinates_kernel`)."""
    out = np.empty(len(COORDINATES))
    section_coordinates_kernel(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(attitude_star, dtype=float),
                               out)
    return out


@njit
def regulator_kernel(u_star, x_star, gain, u_min, u_max, min_segment, coords, u_out):
    """u_out = the feasible u* − K (coords − x*) (module docstring). Plain loops, so a
    batch of runs in a compiled loop and one run from Python give the same bits."""
    for i in range(u_star.shape[0]):
        acc = 0.0
        for j in range(coords.shape[0]):
            acc += gain[i, j] * (coords[j] - x_star[j])
        u_out[i] = min(max(u_star[i] - acc, u_min[i]), u_max[i])
    # the left wing's derived segments (§5.1): t_L2, t_L4 >= min_segment
    u_out[4] = min(u_out[4], u_out[0] + u_out[1] - min_segment)
    u_out[5] = min(u_out[5], u_out[2] + u_out[3] - min_segment)


class OncePerWingbeatRegulator:
    """The regulator's update, checked input in, durations out."""

    def __init__(self, gains: FourBarGains) -> None:
        self.gains = gains

    def step(self, coords: FloatArray) -> FloatArray:
        """Durations u_k for the wingbeat that starts now, from the section coordinates
        (COORDINATES order)."""
        coords = np.asarray(coords, dtype=float)
        if coords.shape != (len(COORDINATES),) or not np.all(np.isfinite(coords)):
            raise ValueError(f"section coordinates must be {len(COORDINATES)} finite numbers, got {coords!r}")
        g = self.gains
        u = np.empty(len(g.u_star))
        regulator_kernel(g.u_star, g.x_star, g.gain, g.u_min, g.u_max, g.min_segment, np.ascontiguousarray(coords), u)
        return u
