"""The clamped-robot experiments of Clawson et al. 2020 §VIII (Fig. 18-20): the body held
in a steady wind while the wings flap at hover amplitude.

The wind is the body's own velocity through still air (the body is clamped at it:
``RoboBeePlant(clamped=True)``). The paper's sideslip β = arctan(−v/u) is written in its
body frame (x forward, y right, z down): β > 0 is wind from the robot's left, which in
this project's FLU body frame is a velocity with v > 0 (toward the left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.wingbeat import flow, outputs
from flapping_sil.models import robobee as rb

__all__ = ["ClampedMeans", "clamped_wingbeat", "sideslip_velocity"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ClampedMeans:
    """Wingbeat means with the body clamped, FLU body frame: the wings' mean pitch angles
    [rad], the aerodynamic force and torque about G [N, N m], and the paper's Eq. (70)
    ΔF = ∫ (F_r − F_l) dt over one wingbeat [N s]."""

    pitch_right: float
    pitch_left: float
    force: FloatArray
    torque: FloatArray
    delta_force: FloatArray


def sideslip_velocity(speed: float, sideslip_deg: float) -> FloatArray:
    """FLU body velocity of a robot meeting a wind of ``speed`` at the paper's sideslip β."""
    beta = math.radians(sideslip_deg)
    return np.array([speed * math.cos(beta), speed * math.sin(beta), 0.0])


def clamped_wingbeat(model: rb.RoboBeeModel, cmd: FloatArray, velocity: FloatArray = np.zeros(3),
                     settle_wingbeats: int = 16, steps_per_period: int = 200) -> ClampedMeans:
    """Means over one wingbeat after ``settle_wingbeats`` with the body clamped at the
    body-frame ``velocity`` (upright, no rotation)."""
    plant = rb.RoboBeePlant(model, clamped=True)
    period = model.period
    cmd = np.asarray(cmd, dtype=float)
    x = rb.initial_state(model, cmd[rb.U_A], cmd[rb.U_P])
    x[rb.S_U:rb.S_W + 1] = velocity
    x, _ = flow(plant, x, cmd, settle_wingbeats * period, period / steps_per_period)
    _, states = flow(plant, x, cmd, period, period / steps_per_period, record_every=1)
    states = states[:-1]
    y = outputs(plant, states, cmd)
    force = y[:, rb.Y_FORCE:rb.Y_FORCE + 3].mean(0)
    right = y[:, rb.Y_FORCE_RIGHT:rb.Y_FORCE_RIGHT + 3].mean(0)
    return ClampedMeans(pitch_right=float(states[:, rb.S_PSI_R].mean()),
                        pitch_left=float(states[:, rb.S_PSI_L].mean()),
                        force=force, torque=y[:, rb.Y_TORQUE:rb.Y_TORQUE + 3].mean(0),
                        delta_force=(2.0 * right - force) * period)
