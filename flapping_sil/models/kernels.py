"""The batch engine's robots behind one entry point, dispatched on the plant's ``kind``.

The engine's compiled loops call :func:`evaluate`, :func:`mix` and :func:`rk4_step` with
the plant's id instead of closing over the plant's own functions: a closure is compiled
afresh in every process (tens of seconds for the batch loop), a module-level function is
cached on disk by numba. The branch is the same for every tick of a run, so it costs
nothing measurable. Callers check the id against :data:`KINDS` first (a kernel cannot
raise without making the engine's parallel loop serial).

Only robots flown by the batch engine's closed loop (the Paparazzi autopilot) have a
branch here: every branch is compiled into that loop, and a wingbeat-resolved model
would add a minute to its compilation for every user. Such a robot compiles its own
loops over :func:`~flapping_sil.models.integrators.rk4_integrate` (the RoboBee:
``flapping_sil.models.robobee``).
"""

from __future__ import annotations

from flapping_sil._jit import njit
from flapping_sil.models.integrators import rk4_integrate
from flapping_sil.models.nimble import nimble_evaluate, nimble_mix
from flapping_sil.models.plant import PLANT_NIMBLE

__all__ = ["KINDS", "evaluate", "mix", "rk4_step"]

#: The plant ids that have kernels here.
KINDS = (PLANT_NIMBLE,)


@njit
def evaluate(kind, x, cmd, p, xdot, y):
    """``Plant.evaluate`` of the robot ``kind`` (see flapping_sil.models.plant)."""
    if kind == PLANT_NIMBLE:
        nimble_evaluate(x, cmd, p, xdot, y)


@njit
def mix(kind, pitch_cmd, thrust_cmd, cmd):
    """``Plant.mix`` of the robot ``kind``."""
    if kind == PLANT_NIMBLE:
        nimble_mix(pitch_cmd, thrust_cmd, cmd)


@njit
def rk4_step(kind, x, cmd, p, period, n_sub, work, y_scratch):
    """:func:`~flapping_sil.models.integrators.rk4_integrate` of the robot ``kind``."""
    if kind == PLANT_NIMBLE:
        rk4_integrate(nimble_evaluate, x, cmd, p, period, n_sub, work, y_scratch)
