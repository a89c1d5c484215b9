"""The RoboBee's nonzero-set-point regulator, updated once per wingbeat (pure numerics).

Forward control from the trim map, feedback around it (Clawson et al. 2020 §V: the set
point (x*, u*) "provides the trim control settings" a regulator holds; Stengel, Optimal
Control and Estimation, the nonzero-set-point regulator): at the start of wingbeat k

    δb_k = b_k − b*_k        body deviation at drive phase 0 from the set point's orbit
                             (position from the moving reference point, roll and pitch as
                             a body rotation vector, body velocity, body rates)
    u_k  = u* − K [δb_k; δs_k]        held for the wingbeat
    δs_{k+1} = A_s δs_k + B_s (u_k − u*)

δs is the wings' stroke state (φ, φ̇ of each wing at phase 0) off its periodic value,
known without a sensor: Eq. (14) makes the stroke a linear function of the past inputs
only, so the regulator propagates it with the stroke rows of the wingbeat map (exact to
the linearisation). The gain K is a discrete LQR on the wingbeat map with the passive
wing pitch eliminated (flapping_sil.analysis.robobee_control). Yaw is not regulated:
at hover the model gives the yaw input no authority (docs/robobee.md §4), so the yaw
angle is a neutral direction the regulator leaves alone and u_y stays at its trim.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from flapping_sil.frames import relative_rotation
from flapping_sil.models import robobee as rb

__all__ = ["BODY_COORDINATES", "STROKE_COORDINATES", "RegulatorGains", "WingbeatRegulator", "body_coordinates"]

FloatArray = NDArray[np.float64]

#: The regulated body coordinates, in this order.
BODY_COORDINATES = ("x", "y", "z", "rot_x", "rot_y", "u", "v", "w", "p", "q", "r")
#: The stroke coordinates the regulator propagates itself.
STROKE_COORDINATES = ("stroke_right", "stroke_rate_right", "stroke_left", "stroke_rate_left")


@dataclass(frozen=True)
class RegulatorGains:
    """Everything the regulator needs at run time (no model, no solver).

    ``u_star`` (4), ``body_star`` (the set point's body coordinates at phase 0, 11, the
    position part its start), ``attitude_star`` (its attitude quaternion, qw..qz, that
    roll and pitch are measured from), ``velocity_world`` (3, the reference point's velocity),
    ``gain`` (4 × 15, on [δb; δs]), ``stroke_a`` (4 × 4), ``stroke_b`` (4 × 4), ``period``
    [s] and the bounds ``u_min``/``u_max`` the command is clipped to (the joint limit
    expressed in inputs, so the feedback cannot ask for more stroke than the robot has).
    """

    u_star: FloatArray
    body_star: FloatArray
    attitude_star: FloatArray
    velocity_world: FloatArray
    gain: FloatArray
    stroke_a: FloatArray
    stroke_b: FloatArray
    period: float
    u_min: FloatArray
    u_max: FloatArray

    def save(self, path: str | Path) -> None:
        np.savez(path, **{k: np.asarray(getattr(self, k)) for k in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: str | Path) -> "RegulatorGains":
        with np.load(path) as data:
            values = {k: data[k] for k in cls.__dataclass_fields__}
        values["period"] = float(values["period"])
        return cls(**values)


def body_coordinates(x: FloatArray, attitude_star: FloatArray) -> FloatArray:
    """BODY_COORDINATES of a RoboBee state: world position, roll and pitch as the body
    rotation vector from ``attitude_star`` (qw..qz), body velocity and rates."""
    rot = relative_rotation(x[rb.S_QW:rb.S_QZ + 1], attitude_star)
    return np.array([x[rb.S_X], x[rb.S_Y], x[rb.S_Z], rot[0], rot[1], x[rb.S_U], x[rb.S_V], x[rb.S_W],
                     x[rb.S_P], x[rb.S_Q], x[rb.S_R]])


class WingbeatRegulator:
    """The regulator's state (the stroke deviation it propagates) and its update."""

    def __init__(self, gains: RegulatorGains) -> None:
        self.gains = gains
        self.stroke = np.zeros(len(STROKE_COORDINATES))
        self.k = 0

    def reference(self, k: int) -> FloatArray:
        """The set point's body coordinates at the start of wingbeat ``k``."""
        ref = self.gains.body_star.copy()
        ref[:3] += k * self.gains.period * self.gains.velocity_world
        return ref

    def step(self, body: FloatArray) -> FloatArray:
        """Input u_k for the wingbeat that starts now, from the measured body coordinates
        (BODY_COORDINATES order; position in the world frame, roll/pitch as the body
        rotation vector from the set point's attitude)."""
        body = np.asarray(body, dtype=float)
        if body.shape != (len(BODY_COORDINATES),) or not np.all(np.isfinite(body)):
            raise ValueError(f"body coordinates must be {len(BODY_COORDINATES)} finite numbers, got {body!r}")
        g = self.gains
        deviation = np.concatenate([body - self.reference(self.k), self.stroke])
        u = np.clip(g.u_star - g.gain @ deviation, g.u_min, g.u_max)
        self.stroke = g.stroke_a @ self.stroke + g.stroke_b @ (u - g.u_star)
        self.k += 1
        return u
