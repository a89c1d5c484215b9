"""The RoboBee's closed loop in one process: plant ticks and the wingbeat regulator.

The regulator (flapping_sil.autopilot.robobee_regulator) acts once per wingbeat; the
control tick divides the wingbeat into ``ticks_per_wingbeat`` (8 at 120 Hz: a 960 Hz
tick), and each tick advances the plant with its own compiled step (``Plant.step``, RK4
with the steps of the set point's wingbeat map), holding the command. A node graph runs
the same ticks, each in its own process. :func:`fly_regulated_batch` flies many runs in
one compiled loop, parallel over runs, with the same kernels in the same order: each run
equals :func:`fly_regulated` from the same start, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np
from numpy.typing import NDArray

from flapping_sil.autopilot.robobee_regulator import (
    RegulatorGains, ScheduledRegulator, body_coordinates_kernel, regulator_kernel,
)
from flapping_sil.engine.wingbeat_run import WingbeatSamples
from flapping_sil.models import robobee as rb
from flapping_sil.models.integrators import new_work, rk4_integrate
from flapping_sil.sensors.imu import ImuParams

__all__ = ["RegulatedFlight", "RoboBeePlantSide", "TICKS_PER_WINGBEAT", "fly_regulated", "fly_regulated_batch"]

FloatArray = NDArray[np.float64]
#: Control ticks per wingbeat in the wingbeat graph (960 Hz at 120 Hz flapping).
TICKS_PER_WINGBEAT = 8


@dataclass(frozen=True)
class RegulatedFlight:
    """States at every tick (first row: the start) and the input of every wingbeat."""

    time: FloatArray          # (n_ticks + 1,) s
    states: FloatArray        # (n_ticks + 1, n_state)
    inputs: FloatArray        # (wingbeats, 4)
    ticks_per_wingbeat: int


def fly_regulated(model: rb.RoboBeeModel, gains: RegulatorGains, x0: FloatArray, wingbeats: int,
                  ticks_per_wingbeat: int = 8, steps_per_wingbeat: int = 200,
                  schedule: Callable[[int], RegulatorGains] | None = None) -> RegulatedFlight:
    """Fly ``wingbeats`` wingbeats from ``x0`` (drive phase 0) under the regulator, with
    truth feedback at the start of each wingbeat: around ``gains``' set point, or around
    the set point ``schedule(k)`` commands for wingbeat k (ScheduledRegulator; ``gains``
    those of wingbeat 0)."""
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
    regulator = ScheduledRegulator(gains)
    for k in range(wingbeats):
        u = regulator.step(x, gains if schedule is None else schedule(k))
        inputs[k] = u
        for j in range(ticks_per_wingbeat):
            plant.step(x, u, plant.params, tick, n_sub, work, y)
            states[k * ticks_per_wingbeat + j + 1] = x
    return RegulatedFlight(np.arange(n + 1) * tick, states, inputs, ticks_per_wingbeat)


@numba.njit(parallel=True, nogil=True, cache=True)
def _batch(x, p, u_star, body_star, velocity_world, period, gain, stroke_a, stroke_b, u_min, u_max, attitude_star,
           wingbeats, ticks, n_sub, tick, states, inputs):
    n_runs, n_state = x.shape
    for r in numba.prange(n_runs):
        xr = x[r]
        work = np.empty((5, n_state))
        y = np.empty(rb.N_RIGID_BODY_OUTPUTS + len(rb.EXTRA_OUTPUT_NAMES))
        body = np.empty(11)
        stroke = np.zeros(4)
        u = np.empty(4)
        states[r, 0] = xr
        for k in range(wingbeats):
            body_coordinates_kernel(xr, attitude_star, body)
            regulator_kernel(u_star, body_star, velocity_world, period, gain, stroke_a, stroke_b, u_min, u_max,
                             k, body, stroke, u)
            inputs[r, k] = u
            for _ in range(ticks):
                rk4_integrate(rb.robobee_evaluate, xr, u, p, tick, n_sub, work, y)
            states[r, k + 1] = xr


def fly_regulated_batch(model: rb.RoboBeeModel, gains: RegulatorGains, x0: FloatArray, wingbeats: int,
                        ticks_per_wingbeat: int = 8, steps_per_wingbeat: int = 200) -> tuple[FloatArray, FloatArray]:
    """Fly every start state in ``x0`` (runs × n_state) like :func:`fly_regulated`, in one
    compiled loop parallel over runs. Returns the states at the start of every wingbeat
    and after the last (runs × (wingbeats + 1) × n_state) and the inputs (runs ×
    wingbeats × 4)."""
    if steps_per_wingbeat % ticks_per_wingbeat:
        raise ValueError(f"{steps_per_wingbeat} RK4 steps per wingbeat do not divide into {ticks_per_wingbeat} ticks")
    x = np.array(x0, dtype=float, ndmin=2)
    if x.shape[1] != rb.N_STATE or not np.all(np.isfinite(x)):
        raise ValueError(f"start states must be finite rows of {rb.N_STATE} RoboBee states")
    plant = rb.RoboBeePlant(model)
    states = np.empty((x.shape[0], wingbeats + 1, rb.N_STATE))
    inputs = np.empty((x.shape[0], wingbeats, 4))
    g = gains
    _batch(x, plant.params, g.u_star, g.body_star, g.velocity_world, g.period, g.gain, g.stroke_a, g.stroke_b,
           g.u_min, g.u_max, g.attitude_star, wingbeats, ticks_per_wingbeat, steps_per_wingbeat // ticks_per_wingbeat,
           model.period / ticks_per_wingbeat, states, inputs)
    return states, inputs


class RoboBeePlantSide:
    """The RoboBee as the wingbeat plant node flies it: each wingbeat in TICKS_PER_WINGBEAT
    ticks of ``Plant.step`` (the steps of fly_regulated), the IMU sampled after each tick."""

    def __init__(self, model: rb.RoboBeeModel, start: np.ndarray, steps_per_wingbeat: int, imu_params: ImuParams,
                 seed: int) -> None:
        from flapping_sil.sensors.imu import ImuStream
        from flapping_sil.sensors.rng import NormalStream

        self.plant = rb.RoboBeePlant(model)
        self.tick = model.period / TICKS_PER_WINGBEAT
        self.n_sub = steps_per_wingbeat // TICKS_PER_WINGBEAT
        self.imu = ImuStream(imu_params, NormalStream(seed))
        self.x = np.array(start, dtype=float)
        self.k = 0
        self.time = 0.0
        self._work = new_work(self.plant.n_state)
        self._y = np.empty(self.plant.n_output)
        self._xdot = np.empty(self.plant.n_state)

    def fly(self, u: np.ndarray) -> WingbeatSamples:
        u = np.ascontiguousarray(u, dtype=float)
        times, states, imu = [], [], []
        y = np.empty(self.plant.n_output)
        for j in range(TICKS_PER_WINGBEAT):
            self.plant.step(self.x, u, self.plant.params, self.tick, self.n_sub, self._work, self._y)
            self.plant.evaluate(self.x, u, self.plant.params, self._xdot, y)
            imu.append(self.imu.sample(y[rb.out.OUT_RATE_P:rb.out.OUT_RATE_R + 1],
                                       y[rb.out.OUT_FORCE_X:rb.out.OUT_FORCE_Z + 1],
                                       y[rb.out.OUT_FLAP_FREQ], y[rb.out.OUT_FLAP_PHASE], self.tick))
            times.append((self.k * TICKS_PER_WINGBEAT + j + 1) * self.tick)
            states.append(self.x.copy())
        self.k += 1
        self.time = self.k * TICKS_PER_WINGBEAT * self.tick
        return WingbeatSamples(np.array(times), np.array(states), np.array(imu))
