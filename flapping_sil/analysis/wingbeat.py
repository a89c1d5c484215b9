"""Fixed-step flight of a plant at a constant command, with its own compiled RK4 loop
(``Plant.flow``): the flow over whole wingbeats is the wingbeat (Poincaré) map
x_{k+1} = P(x_k) of Clawson et al. 2020 Eq. 59-60, taken with the same model kernel and
steps as the plant's ``step``.
"""

from __future__ import annotations

import numpy as np

from flapping_sil.models.integrators import new_work
from flapping_sil.models.plant import Plant


def flow(plant: Plant, x0: np.ndarray, cmd: np.ndarray, duration: float, step: float,
         record_every: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """Integrate ``duration`` (a whole number of ``step``) at fixed ``cmd``. Returns the final
    state and, with ``record_every`` > 0, the states every that many steps (first and last
    included)."""
    if plant.flow is None:
        raise ValueError(f"plant {plant.name!r} has no compiled flow loop")
    n_steps = int(round(duration / step))
    if n_steps <= 0 or abs(n_steps * step - duration) > 1e-9 * max(duration, step):
        raise ValueError(f"duration {duration} s is not a whole number of {step} s steps")
    x = np.array(x0, dtype=float)
    work = new_work(plant.n_state)
    y = np.empty(plant.n_output)
    n_rec = n_steps // record_every + 1 if record_every > 0 else 1
    states = np.empty((n_rec, plant.n_state))
    plant.flow(x, np.asarray(cmd, dtype=float), plant.params, step, n_steps, work, y, record_every, states)
    return x, (states if record_every > 0 else None)


def outputs(plant: Plant, states: np.ndarray, cmd: np.ndarray) -> np.ndarray:
    """The plant's outputs ``y`` at each recorded state."""
    y = np.empty((len(states), plant.n_output))
    xdot = np.empty(plant.n_state)
    cmd = np.asarray(cmd, dtype=float)
    for i, x in enumerate(states):
        plant.evaluate(np.ascontiguousarray(x), cmd, plant.params, xdot, y[i])
    return y
