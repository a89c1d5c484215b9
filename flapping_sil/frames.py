"""Frames and sign conventions, converted in this one place.

Model frame (used by every numerical module): REP-103 FLU body axes — x forward, y left,
z up along the fuselage (the thrust direction) — and a world frame with x along the
flight direction, y left, z up. Topics use ENU (REP-103) with the flight direction
along east, so world coordinates go to topics unchanged. Pitch θ is the rotation about
+y; θ > 0 tilts the thrust forward (toward world +x), which is also the paper's plot
convention ("forward pitch positive", Kajak et al. 2019 Figs. 8-22). The longitudinal
model moves in the world x-z plane and rotates about y only.

The paper's printed equations (Kajak et al. 2019 §3, Eq. 2-14) use an aerospace-style
body frame with z pointing down the fuselage (w positive "down" in hover) and, in Eq.
2-3, pitch positive nose-up (backward). :func:`model_to_paper` gives a state in the
paper's plot convention; docs/model.md explains every sign.

Pitch crosses topics as a quaternion (nav_msgs/Odometry), and the round trip θ → (w, y)
→ 2·atan2(y, w) can move θ by an ulp — enough to flip one step of the autopilot's
integer command filter. So the encoding and the continuous decoding are compiled
kernels (:func:`pitch_quaternion`, :func:`continuous_pitch`) that the nodes call and the
batch engine applies where the node graph sends a pitch (:func:`transported_pitch`):
both see the same bits.
"""

from __future__ import annotations

import math

from flapping_sil._jit import njit

import numpy as np


@njit
def pitch_quaternion(theta):
    """(w, y) of the pure pitch rotation θ about +y (x = z = 0)."""
    half = 0.5 * theta
    return math.cos(half), math.sin(half)


@njit
def continuous_pitch(w, y, previous):
    """Pitch 2·atan2(y, w) of a quaternion, on the branch nearest ``previous`` (a 360° flip
    keeps counting; the quaternion alone cannot tell 0 from 2π)."""
    step = 2.0 * math.atan2(y, w) - previous
    while step > math.pi:
        step -= 2.0 * math.pi
    while step < -math.pi:
        step += 2.0 * math.pi
    return previous + step


@njit
def transported_pitch(theta, previous):
    """θ as a subscriber decodes it from the quaternion a publisher encoded
    (:func:`continuous_pitch` of :func:`pitch_quaternion`)."""
    w, y = pitch_quaternion(theta)
    return continuous_pitch(w, y, previous)


@njit
def relative_rotation_kernel(ref, qw, qx, qy, qz):
    """(x, y, z) of log(ref⁻¹ ⊗ q), the rotation vector in the reference's body frame from
    the unit quaternion ``ref`` (qw..qz) to q (:func:`relative_rotation`, as a kernel)."""
    aw = ref[0]
    ax = -ref[1]
    ay = -ref[2]
    az = -ref[3]
    rw = aw * qw - ax * qx - ay * qy - az * qz
    rx = aw * qx + ax * qw + ay * qz - az * qy
    ry = aw * qy - ax * qz + ay * qw + az * qx
    rz = aw * qz + ax * qy - ay * qx + az * qw
    norm = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    if rw < 0.0:
        norm = -norm
    rw /= norm
    rx /= norm
    ry /= norm
    rz /= norm
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    scale = 2.0 if s < 1e-300 else 2.0 * math.atan2(s, rw) / s
    return scale * rx, scale * ry, scale * rz


def pitch_to_quaternion(theta: float) -> tuple[float, float, float, float]:
    """Orientation (w, x, y, z) of the FLU body in the ENU world for pitch θ about +y."""
    w, y = pitch_quaternion(float(theta))
    return (w, 0.0, y, 0.0)


def quaternion_to_pitch(w: float, x: float, y: float, z: float) -> float:
    """Pitch about +y of a rotation that is (close to) a pure pitch rotation.

    ``2·atan2(y, w)`` covers the whole circle, so a 360° flip does not hit the Euler-angle
    singularity at ±90°; the roll/yaw parts (x, z) of a longitudinal flight are ~0.
    """
    theta = 2.0 * math.atan2(y, w)
    return math.remainder(theta, 2.0 * math.pi)


def body_to_world(theta: np.ndarray | float, vx: np.ndarray | float, vz: np.ndarray | float):
    """Rotate a body-frame x-z vector into the world x-z plane (pitch about +y)."""
    c, s = np.cos(theta), np.sin(theta)
    return c * vx + s * vz, -s * vx + c * vz


def model_to_paper(u, w, q, theta):
    """(u, w, q, θ) in the paper's plot convention: forward speed and forward pitch
    positive, w positive down the fuselage (Kajak et al. 2019 Eq. 13 sign of w)."""
    return u, -np.asarray(w), q, theta


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation vector ``v``."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = 0.5 * angle
    return np.concatenate([[math.cos(half)], math.sin(half) * np.asarray(v) / angle])


def rotation_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of the unit quaternion ``q`` (the shorter way round)."""
    q = np.asarray(q, dtype=float) / np.linalg.norm(q)
    if q[0] < 0.0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-300:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) * q[1:] / s


def quaternion_to_euler(q: np.ndarray) -> tuple[float, float, float]:
    """(roll φ, pitch θ, yaw ψ) of a unit quaternion (qw, qx, qy, qz), ZYX: body-to-world
    R = Rz(ψ)·Ry(θ)·Rx(φ), θ in [−π/2, π/2] (the motion capture's angles)."""
    w, i, j, k = (float(c) for c in q)
    return (math.atan2(2 * (w * i + j * k), 1 - 2 * (i * i + j * j)),
            math.asin(max(-1.0, min(1.0, 2 * (w * j - k * i)))),
            math.atan2(2 * (w * k + i * j), 1 - 2 * (j * j + k * k)))


def relative_rotation(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Rotation vector, in the reference's body frame, from ``reference`` to ``q``:
    log(reference⁻¹ ⊗ q)."""
    conj = np.asarray(reference, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])
    return rotation_log(quaternion_multiply(conj, q))
