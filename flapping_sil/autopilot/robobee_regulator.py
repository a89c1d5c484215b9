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

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from flapping_sil._jit import njit
from flapping_sil.autopilot.gains_file import NpzRecord
from flapping_sil.frames import relative_rotation_kernel
from flapping_sil.models import robobee as rb

__all__ = ["BODY_COORDINATES", "STROKE_COORDINATES", "RegulatorGains", "ScheduledRegulator", "WingbeatRegulator",
           "body_coordinates", "body_coordinates_kernel", "regulator_kernel"]

FloatArray = NDArray[np.float64]

#: The regulated body coordinates, in this order.
BODY_COORDINATES = ("x", "y", "z", "rot_x", "rot_y", "u", "v", "w", "p", "q", "r")
#: The stroke coordinates the regulator propagates itself.
STROKE_COORDINATES = ("stroke_right", "stroke_rate_right", "stroke_left", "stroke_rate_left")


@dataclass(frozen=True)
class RegulatorGains(NpzRecord):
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


@njit
def body_coordinates_kernel(x, attitude_star, out):
    """BODY_COORDINATES of the RoboBee state ``x`` into ``out``: world position, roll and
    pitch as the body rotation vector log(q*⁻¹ ⊗ q) from ``attitude_star``, body velocity
    and rates."""
    rot_x, rot_y, _ = relative_rotation_kernel(attitude_star, x[rb.S_QW], x[rb.S_QX], x[rb.S_QY], x[rb.S_QZ])
    out[0] = x[rb.S_X]
    out[1] = x[rb.S_Y]
    out[2] = x[rb.S_Z]
    out[3] = rot_x
    out[4] = rot_y
    out[5] = x[rb.S_U]
    out[6] = x[rb.S_V]
    out[7] = x[rb.S_W]
    out[8] = x[rb.S_P]
    out[9] = x[rb.S_Q]
    out[10] = x[rb.S_R]


def body_coordinates(x: FloatArray, attitude_star: FloatArray) -> FloatArray:
    """BODY_COORDINATES of a RoboBee state (:func:`body_coordinates_kernel`)."""
    out = np.empty(len(BODY_COORDINATES))
    body_coordinates_kernel(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(attitude_star, dtype=float),
                            out)
    return out


@njit
def regulator_kernel(u_star, body_star, velocity_world, period, gain, stroke_a, stroke_b, u_min, u_max,
                     k, body, stroke, u_out):
    """One regulator update (module docstring): u_out = clip(u* − K [δb; δs]) for wingbeat
    ``k``, and ``stroke`` advanced in place. Plain loops, so a batch of runs in a compiled
    loop and one run from Python give the same bits."""
    n_body = body.shape[0]
    n_stroke = stroke.shape[0]
    for i in range(u_star.shape[0]):
        acc = 0.0
        for j in range(n_body):
            ref = body_star[j]
            if j < 3:
                ref += k * period * velocity_world[j]
            acc += gain[i, j] * (body[j] - ref)
        for j in range(n_stroke):
            acc += gain[i, n_body + j] * stroke[j]
        u_out[i] = min(max(u_star[i] - acc, u_min[i]), u_max[i])
    new = np.empty(n_stroke)
    for i in range(n_stroke):
        acc = 0.0
        for j in range(n_stroke):
            acc += stroke_a[i, j] * stroke[j]
        for j in range(u_star.shape[0]):
            acc += stroke_b[i, j] * (u_out[j] - u_star[j])
        new[i] = acc
    for i in range(n_stroke):
        stroke[i] = new[i]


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

    def switch_to(self, gains: RegulatorGains) -> None:
        """Regulate around another set point from the wingbeat that starts now: its moving
        reference point continues from where the current one is (no jump in the position
        error), the stroke deviation carries over (the wings' actuator state is the same;
        the offset between the two orbits' periodic strokes decays with the stroke's own
        modes, 4x per wingbeat, docs/robobee.md §9)."""
        if gains.period != self.gains.period:
            raise ValueError(f"a set point of period {gains.period} s cannot follow one of {self.gains.period} s")
        anchor = self.reference(self.k)[:3] - self.k * gains.period * gains.velocity_world
        body_star = gains.body_star.copy()
        body_star[:3] = anchor
        self.gains = replace(gains, body_star=body_star)

    def step(self, body: FloatArray) -> FloatArray:
        """Input u_k for the wingbeat that starts now, from the measured body coordinates
        (BODY_COORDINATES order; position in the world frame, roll/pitch as the body
        rotation vector from the set point's attitude)."""
        body = np.asarray(body, dtype=float)
        if body.shape != (len(BODY_COORDINATES),) or not np.all(np.isfinite(body)):
            raise ValueError(f"body coordinates must be {len(BODY_COORDINATES)} finite numbers, got {body!r}")
        g = self.gains
        u = np.empty(len(g.u_star))
        regulator_kernel(g.u_star, g.body_star, g.velocity_world, g.period, g.gain, g.stroke_a, g.stroke_b,
                         g.u_min, g.u_max, self.k, body, self.stroke, u)
        self.k += 1
        return u


class ScheduledRegulator:
    """The regulator around whichever set point is commanded: each wingbeat takes the
    commanded set point's gains (from the trim map: one design per set point) and, when
    they change, switches to them (:meth:`WingbeatRegulator.switch_to`)."""

    def __init__(self, first: RegulatorGains) -> None:
        self.regulator = WingbeatRegulator(first)
        self.commanded = first

    def step(self, x: FloatArray, gains: RegulatorGains) -> FloatArray:
        """Input for the wingbeat that starts at the RoboBee state ``x`` (only its body
        states are read) with ``gains`` commanded."""
        if gains is not self.commanded:
            self.regulator.switch_to(gains)
            self.commanded = gains
        return self.regulator.step(body_coordinates(x, self.regulator.gains.attitude_star))
