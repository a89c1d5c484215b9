"""Fixed-step integration of a plant over one control period.

Classic 4th-order Runge-Kutta with ``n_sub`` equal sub-steps inside the control period
and the actuator command held (zero-order hold, as the autopilot's PWM output is).
Fixed steps keep runs deterministic and make the node graph and the batch engine take
exactly the same steps.

:func:`rk4_integrate` is generic over the model kernel and, like every kernel here
(flapping_sil._jit), inlined into its caller at numba's IR level, where the caller names
the kernel: so every compiled loop holds exactly the models it
flies (``flapping_sil.models.kernels.rk4_step`` for the batch engine's robots, a robot's
own loops for the rest) and numba still caches it, which a kernel passed at run time
would prevent.
"""

from __future__ import annotations

import numpy as np

from flapping_sil._jit import njit


@njit
def rk4_integrate(evaluate, x, cmd, p, period, n_sub, work, y_scratch):
    """Advance the state ``x`` in place by ``period`` with the kernel ``evaluate(x, cmd,
    p, xdot, y)``. ``work``: scratch of shape (5, n_state); ``y_scratch``: scratch for the
    plant's outputs (the caller evaluates the outputs it needs at the tick itself)."""
    n = x.shape[0]
    h = period / n_sub
    tmp = work[4]
    for sub in range(n_sub):
        # One call site for the model: LLVM inlines a callee at every call site, and a
        # wingbeat-resolved model inlined four times made a loop compile for minutes.
        for stage in range(4):
            if stage == 0:
                for i in range(n):
                    tmp[i] = x[i]
            else:
                coef = h if stage == 3 else 0.5 * h
                prev = work[stage - 1]
                for i in range(n):
                    tmp[i] = x[i] + coef * prev[i]
            evaluate(tmp, cmd, p, work[stage], y_scratch)
        k1 = work[0]
        k2 = work[1]
        k3 = work[2]
        k4 = work[3]
        for i in range(n):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def new_work(n_state: int) -> np.ndarray:
    """Scratch space for :func:`rk4_integrate`."""
    return np.empty((5, n_state))


@njit
def fixed_step_flow(evaluate, x, cmd, p, step, n_steps, work, y_scratch, record_every, states):
    """``n_steps`` single RK4 steps of ``step`` at constant ``cmd``; with ``record_every``
    > 0 the state before every that many steps, and the last, go into ``states``."""
    k = 0
    for i in range(n_steps):
        if record_every > 0 and i % record_every == 0:
            states[k, :] = x
            k += 1
        rk4_integrate(evaluate, x, cmd, p, step, 1, work, y_scratch)
    if record_every > 0:
        states[k, :] = x
