"""The RoboBee's closed loop in one process: plant ticks and the wingbeat regulator.

The regulator (flapping_sil.autopilot.robobee_regulator) acts once per wingbeat; the
control tick divides the wingbeat into ``ticks_per_wingbeat`` (8 at 120 Hz: a 960 Hz
tick), and each tick advances the plant with its own compiled step (``Plant.step``, RK4
with the steps of the set point's wingbeat map), holding the command. A node graph runs
the same ticks, each in its own process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flapping_sil.autopilot.robobee_regulator import RegulatorGains, WingbeatRegulator, body_coordinates
from flapping_sil.models import robobee as rb
from flapping_sil.models.integrators import new_work

__all__ = ["RegulatedFlight", "fly_regulated"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RegulatedFlight:
    """States at every tick (first row: the start) and the input of every wingbeat."""

    time: FloatArray          # (n_ticks + 1,) s
    states: FloatArray        # (n_ticks + 1, n_state)
    inputs: FloatArray        # (wingbeats, 4)
    ticks_per_wingbeat: int


def fly_regulated(model: rb.RoboBeeModel, gains: RegulatorGains, x0: FloatArray, wingbeats: int,
                  ticks_per_wingbeat: int = 8, steps_per_wingbeat: int = 200) -> RegulatedFlight:
    """Fly ``wingbeats`` wingbeats from ``x0`` (drive phase 0) under the regulator, with
    truth feedback at the start of each wingbeat."""
    if steps_per_wingbeat % ticks_per_wingbeat:
        raise ValueError(f"{steps_per_wingbeat} RK4 steps per wingbeat do not divide into {ticks_per_wingbeat} ticks")
    plant = rb.RoboBeePlant(model)
    tick = model.period / ticks_per_wingbeat
    n_sub = steps_per_wingbeat // ticks_per_wingbeat
    x = np.array(x0, dtype=float)
    work = new_work(plant.n_state)
    y = np.empty(plant.n_output)
    n = wingbeats * ticks_per_wingbeat
    states = np.empty((n + 1, plant.n_state))
    states[0] = x
    inputs = np.empty((wingbeats, 4))
    regulator = WingbeatRegulator(gains)
    for k in range(wingbeats):
        u = regulator.step(body_coordinates(x, gains.attitude_star))
        inputs[k] = u
        for j in range(ticks_per_wingbeat):
            plant.step(x, u, plant.params, tick, n_sub, work, y)
            states[k * ticks_per_wingbeat + j + 1] = x
    return RegulatedFlight(np.arange(n + 1) * tick, states, inputs, ticks_per_wingbeat)
