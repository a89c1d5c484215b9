"""Kernels every 6-DOF body shares: the attitude quaternion's rotation matrix, the
kinematics ṗ = R v, q̇ = ½ q ⊗ (0, ω), and the rigid-body outputs of
:data:`flapping_sil.models.plant.RIGID_BODY_OUTPUT_NAMES`.

A body's state holds, from index ``i``: position (world), the unit quaternion qw..qz
(world from body), body velocity, body rate — 13 consecutive entries.
"""

from __future__ import annotations

import math

from flapping_sil._jit import njit
from flapping_sil.models import plant as out

__all__ = ["body_kinematics", "body_outputs", "unit_attitude"]


@njit
def unit_attitude(x, i):
    """(qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22): the quaternion at
    ``x[i + 3]`` normalised and its world-from-body rotation matrix."""
    qw = x[i + 3]
    qx = x[i + 4]
    qy = x[i + 5]
    qz = x[i + 6]
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw /= qn
    qx /= qn
    qy /= qn
    qz /= qn
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    return qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22


@njit
def body_kinematics(x, xdot, i, qw, qx, qy, qz, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """Position and attitude rows of ``xdot``: world velocity R v_b and q̇ = ½ q ⊗ (0, ω_b)."""
    vb0 = x[i + 7]
    vb1 = x[i + 8]
    vb2 = x[i + 9]
    wb0 = x[i + 10]
    wb1 = x[i + 11]
    wb2 = x[i + 12]
    xdot[i] = r00 * vb0 + r01 * vb1 + r02 * vb2
    xdot[i + 1] = r10 * vb0 + r11 * vb1 + r12 * vb2
    xdot[i + 2] = r20 * vb0 + r21 * vb1 + r22 * vb2
    xdot[i + 3] = 0.5 * (-qx * wb0 - qy * wb1 - qz * wb2)
    xdot[i + 4] = 0.5 * (qw * wb0 + qy * wb2 - qz * wb1)
    xdot[i + 5] = 0.5 * (qw * wb1 + qz * wb0 - qx * wb2)
    xdot[i + 6] = 0.5 * (qw * wb2 + qx * wb1 - qy * wb0)


@njit
def body_outputs(x, y, i, r00, r10, r20, r21, r22):
    """Position, ZYX (yaw-pitch-roll) Euler angles, body velocity and rate into ``y``."""
    y[out.OUT_POS_X] = x[i]
    y[out.OUT_POS_Y] = x[i + 1]
    y[out.OUT_POS_Z] = x[i + 2]
    y[out.OUT_ROLL] = math.atan2(r21, r22)
    y[out.OUT_PITCH] = math.asin(max(-1.0, min(1.0, -r20)))
    y[out.OUT_YAW] = math.atan2(r10, r00)
    y[out.OUT_VEL_U] = x[i + 7]
    y[out.OUT_VEL_V] = x[i + 8]
    y[out.OUT_VEL_W] = x[i + 9]
    y[out.OUT_RATE_P] = x[i + 10]
    y[out.OUT_RATE_Q] = x[i + 11]
    y[out.OUT_RATE_R] = x[i + 12]
