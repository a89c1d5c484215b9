"""The Nimble's rigid body driven by recorded actuator states, for many parameter sets at once.

Kajak et al. 2019 §3.5 fits l_z and I by simulating the pitch response to the measured
inputs of free-flight manoeuvres: the dihedral and the flapping frequency as the robot
flew them, not the commands (the servo and flapping models are identified apart, §3.4).
:func:`driven_pitch` integrates the model's rigid-body states (u, w, θ, q; x, z ride
along) with :func:`~flapping_sil.models.nimble.nimble_evaluate`, the actuator states of
its state vector overwritten by the recording at every RK4 stage:

- the servo dihedral γ_servo and its rate between two samples by the cubic Hermite
  polynomial through both samples' values and rates (the recording's JointState carries
  both), so the midpoint stage sees a γ consistent with its γ̇ (linear interpolation of
  γ would not be);
- each wing pair's frequency linearly.

Every parameter set (a row of ``params``, layout ``NimbleParams.as_array``) is one
independent integration in a parallel loop: one generation of a global optimiser is one
call.
"""

from __future__ import annotations

import numba
import numpy as np

from flapping_sil.models.nimble import (EXTRA_OUTPUT_NAMES, N_PARAMS, S_DIH, S_DIH_RATE, S_FL, S_FR, S_THETA,
                                       STATE_NAMES, nimble_evaluate)
from flapping_sil.models.plant import N_RIGID_BODY_OUTPUTS

__all__ = ["DRIVEN_INPUTS", "RIGID_STATES", "driven_pitch"]

#: Columns of the recorded inputs: servo dihedral [rad], its rate [rad/s], left and right frequency [Hz].
DRIVEN_INPUTS = ("dihedral", "dihedral_rate", "freq_left", "freq_right")
#: The integrated states (indices into the Nimble's state vector): x, z, u, w, θ, q.
RIGID_STATES = 6
_N_STATE = len(STATE_NAMES)
_N_OUT = N_RIGID_BODY_OUTPUTS + len(EXTRA_OUTPUT_NAMES)


@numba.njit(cache=True)
def _stage(x, inp, p, xdot, y, cmd):
    x[S_DIH] = inp[0]
    x[S_DIH_RATE] = inp[1]
    x[S_FL] = inp[2]
    x[S_FR] = inp[3]
    nimble_evaluate(x, cmd, p, xdot, y)


@numba.njit(parallel=True, cache=True)
def _driven(params, t, inputs, x0, theta_out):
    n_steps = t.shape[0]
    for r in numba.prange(params.shape[0]):
        p = params[r]
        x = np.zeros(_N_STATE)
        x[:RIGID_STATES] = x0
        xs = np.zeros(_N_STATE)
        k1 = np.zeros(_N_STATE)
        k2 = np.zeros(_N_STATE)
        k3 = np.zeros(_N_STATE)
        k4 = np.zeros(_N_STATE)
        y = np.zeros(_N_OUT)
        cmd = np.zeros(3)
        mid = np.zeros(4)
        theta_out[r, 0] = x[S_THETA]
        for k in range(n_steps - 1):
            h = t[k + 1] - t[k]
            a = inputs[k]
            b = inputs[k + 1]
            # cubic Hermite midpoint of the dihedral from both ends' angle and rate
            mid[0] = 0.5 * (a[0] + b[0]) + h * (a[1] - b[1]) / 8.0
            mid[1] = 1.5 * (b[0] - a[0]) / h - 0.25 * (a[1] + b[1])
            mid[2] = 0.5 * (a[2] + b[2])
            mid[3] = 0.5 * (a[3] + b[3])
            xs[:] = x
            _stage(xs, a, p, k1, y, cmd)
            for i in range(RIGID_STATES):
                xs[i] = x[i] + 0.5 * h * k1[i]
            _stage(xs, mid, p, k2, y, cmd)
            for i in range(RIGID_STATES):
                xs[i] = x[i] + 0.5 * h * k2[i]
            _stage(xs, mid, p, k3, y, cmd)
            for i in range(RIGID_STATES):
                xs[i] = x[i] + h * k3[i]
            _stage(xs, b, p, k4, y, cmd)
            for i in range(RIGID_STATES):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            theta_out[r, k + 1] = x[S_THETA]


def driven_pitch(params: np.ndarray, t: np.ndarray, inputs: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Pitch θ [rad] at the sample times ``t`` (K,) for every parameter row of ``params``
    (N, N_PARAMS), driven by ``inputs`` (K, 4: :data:`DRIVEN_INPUTS`) from the rigid-body
    state ``x0`` = (x, z, u, w, θ, q) at ``t[0]``. Returns (N, K)."""
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    if params.shape[1] != N_PARAMS:
        raise ValueError(f"params must have {N_PARAMS} columns (NimbleParams.as_array), got {params.shape[1]}")
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must hold at least 2 strictly increasing sample times")
    if inputs.shape != (t.size, len(DRIVEN_INPUTS)):
        raise ValueError(f"inputs must be ({t.size}, {len(DRIVEN_INPUTS)}): {', '.join(DRIVEN_INPUTS)}")
    if x0.shape != (RIGID_STATES,):
        raise ValueError("x0 must be (x, z, u, w, theta, q)")
    if not (np.all(np.isfinite(params)) and np.all(np.isfinite(inputs)) and np.all(np.isfinite(x0))):
        raise ValueError("params, inputs and x0 must be finite")
    theta = np.empty((params.shape[0], t.size))
    _driven(params, t, inputs, x0, theta)
    return theta
