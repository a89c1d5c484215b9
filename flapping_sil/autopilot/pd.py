"""Parallel PD(+I, +feed-forward) pitch attitude controller (Kajak et al. 2019 §4.1, Fig. 16).

The dihedral command that pitches the robot towards the reference::

    u   = K_P (θ_ref − θ_m) + K_D (q_ref − q_m) + K_I ∫(θ_ref − θ_m) dt + K_FF a_ref
    cmd = clip(u, ±cmd_max)

This is Paparazzi's ``stabilization_attitude_euler_int.c`` (``stabilization_attitude_run``)
in SI units. There, cmd_pprz = (P·err·2¹² + D·rate_err·2¹²) >> 11, bounded to ±MAX_PPRZ =
9600; the Nimble airframe's P = 7800 and D = 1000 give 15600 and 2000 pprz per rad and per
rad/s. With the paper's K_P = 0.511 rad/rad this makes 9600 pprz ≈ 0.3145 rad ≈ 18° of
dihedral (an inference, not stated in the paper) and K_D = 2000/15600·0.511 = 0.0655 s.
The integrator exists in Paparazzi but its gain is 0 on the Nimble, as is the
reference-acceleration feed-forward (THETA_DDGAIN).

Anti-windup: the integral is clamped to ±integral_max (Paparazzi's MAX_SUM_ERR) and, unlike
Paparazzi, is not advanced on a tick where that would drive an already saturated command
further into saturation (conditional integration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import param

__all__ = ["PDParams", "initial_state", "pd_step", "scheduled_gain"]

# Parameter vector layout (PDParams.as_array).
PD_P_KP = 0
PD_P_KD = 1
PD_P_KI = 2
PD_P_KFF = 3
PD_P_CMD_MAX = 4
PD_P_INTEGRAL_MAX = 5
PD_N_PARAMS = 6

# State layout (initial_state).
PD_S_INTEGRAL = 0   # ∫(θ_ref − θ_m) dt [rad·s]
PD_N_STATE = 1

# Output layout (pd_step's out).
PD_OUT_CMD = 0         # saturated dihedral command [rad]
PD_OUT_SATURATED = 1   # 1.0 if the unsaturated command exceeded ±cmd_max, else 0.0
PD_N_OUT = 2

#: Paparazzi MAX_SUM_ERR (2¹² rad per unit, summed every tick) at 512 Hz, in rad·s.
PAPARAZZI_INTEGRAL_MAX = 4000000.0 / 4096.0 / 512.0


@dataclass(frozen=True)
class PDParams:
    """Pitch PD gains in SI units; defaults are the paper's (Kajak et al. 2019 §4.1)."""

    kp: float = param(
        0.511, unit="rad/rad", lo=0.0,
        doc="proportional gain K_P, rad of dihedral per rad of pitch error (paper §4.1; "
            "Nimble airframe THETA_PGAIN 7800)")
    kd: float = param(
        0.0654, unit="s", lo=0.0,
        doc="derivative gain K_D, rad of dihedral per rad/s of rate error (paper §4.1; "
            "Nimble airframe THETA_DGAIN 1000)")
    ki: float = param(
        0.0, unit="1/s", lo=0.0,
        doc="integral gain K_I, rad of dihedral per rad·s (Nimble airframe THETA_IGAIN 0)")
    kff: float = param(
        0.0, unit="s^2", lo=0.0,
        doc="feed-forward gain on a_ref, rad of dihedral per rad/s^2 (Nimble THETA_DDGAIN 0)")
    cmd_max: float = param(
        math.radians(18.0), unit="rad", lo=0.0, lo_open=True, hi=math.pi / 2.0,
        doc="dihedral command limit = the +-9600 pprz range (inference: 18 deg from the "
            "airframe's integer gains and the paper's SI gains)")
    integral_max: float = param(
        PAPARAZZI_INTEGRAL_MAX, unit="rad*s", lo=0.0,
        doc="integral clamp (Paparazzi MAX_SUM_ERR = 4e6 in 2^-12 rad ticks at 512 Hz)")

    def as_array(self) -> np.ndarray:
        """Float64 parameter vector indexed by ``PD_P_*``."""
        p = np.zeros(PD_N_PARAMS)
        p[PD_P_KP] = self.kp
        p[PD_P_KD] = self.kd
        p[PD_P_KI] = self.ki
        p[PD_P_KFF] = self.kff
        p[PD_P_CMD_MAX] = self.cmd_max
        p[PD_P_INTEGRAL_MAX] = self.integral_max
        return p


def initial_state() -> np.ndarray:
    """Empty integrator."""
    return np.zeros(PD_N_STATE)


@njit
def pd_update(state: np.ndarray, p: np.ndarray, theta_ref: float, q_ref: float,
              a_ref: float, theta_m: float, q_m: float, dt: float) -> tuple[float, float]:
    """Control law and integrator update in place; returns (command [rad], saturated flag)."""
    err = theta_ref - theta_m
    base = p[PD_P_KP] * err + p[PD_P_KD] * (q_ref - q_m) + p[PD_P_KFF] * a_ref
    integral_max = p[PD_P_INTEGRAL_MAX]
    cmd_max = p[PD_P_CMD_MAX]
    old = state[PD_S_INTEGRAL]
    new = min(max(old + err * dt, -integral_max), integral_max)
    u = base + p[PD_P_KI] * new
    if (u > cmd_max and err > 0.0) or (u < -cmd_max and err < 0.0):
        new = old                      # conditional integration: do not wind up
        u = base + p[PD_P_KI] * old
    state[PD_S_INTEGRAL] = new
    saturated = 1.0 if abs(u) > cmd_max else 0.0
    return min(max(u, -cmd_max), cmd_max), saturated


@njit
def pd_step(state: np.ndarray, p: np.ndarray, theta_ref: float, q_ref: float, a_ref: float,
            theta_m: float, q_m: float, dt: float, out: np.ndarray) -> None:
    """One controller tick; out = (dihedral command [rad], saturated flag)."""
    cmd, saturated = pd_update(state, p, theta_ref, q_ref, a_ref, theta_m, q_m, dt)
    out[PD_OUT_CMD] = cmd
    out[PD_OUT_SATURATED] = saturated


@njit
def scheduled_gain(x, xs, gains, n):
    """A gain scheduled over ``x`` (the first ``n`` points ``xs``, increasing): linear
    between points, held beyond (np.interp's rule, in one kernel for the node and the
    batch engine alike)."""
    if x <= xs[0]:
        return gains[0]
    for i in range(1, n):
        if x <= xs[i]:
            w = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return gains[i - 1] + w * (gains[i] - gains[i - 1])
    return gains[n - 1]


@njit
def schedule_speed(vx, vz):
    """The speed a K_D schedule is read at: |(u, w)| of the body velocity."""
    return math.sqrt(vx * vx + vz * vz)
