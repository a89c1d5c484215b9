"""The four-bar robot's closed loop in one process: whole wingbeats of the plant and the
regulator's update at every downstroke start (Vejdani et al. §5.2, §6).

The plant flies each wingbeat with the kink-aligned integrator
(:func:`flapping_sil.models.fourbar.fourbar_wingbeat`); the regulator
(:mod:`flapping_sil.autopilot.fourbar_regulator`) sees the state at the section, with
truth feedback. :func:`fly_regulated_batch` flies many runs in one compiled loop, parallel
over runs, with the same kernels in the same order: each run equals
:func:`fly_regulated` from the same start, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from flapping_sil.autopilot.fourbar_regulator import (
    COORDINATES, FourBarGains, regulator_kernel, section_coordinates_kernel,
)
from flapping_sil.engine.wingbeat_run import WingbeatFlight, WingbeatSamples
from flapping_sil.models import fourbar as fb
from flapping_sil.models.integrators import new_work
from flapping_sil.models.plant import OUT_FLAP_FREQ, OUT_FLAP_PHASE, OUT_FORCE_X, OUT_FORCE_Z, OUT_RATE_P, OUT_RATE_R
from flapping_sil.sensors.imu import ImuParams

__all__ = ["FourBarPlantSide", "RegulatedFlight", "fly_regulated", "fly_regulated_batch", "predict_wingbeats"]

FloatArray = NDArray[np.float64]
_RATES = slice(OUT_RATE_P, OUT_RATE_R + 1)
_FORCE = slice(OUT_FORCE_X, OUT_FORCE_Z + 1)


@dataclass(frozen=True)
class RegulatedFlight(WingbeatFlight):
    """The state at every section (first row: the start, last: after the last wingbeat),
    the durations of every wingbeat and, if recorded, every RK4 step's state
    ((wingbeats, 6 × steps_per_piece, n_state))."""

    steps: FloatArray | None = None

    @property
    def periods(self) -> FloatArray:
        return self.inputs[:, :4].sum(axis=1)

    @property
    def section_times(self) -> FloatArray:
        return np.concatenate([[0.0], np.cumsum(self.periods)])


def _check_start(x0: FloatArray) -> FloatArray:
    x = np.array(x0, dtype=float, ndmin=2)
    if x.shape[1] != fb.N_STATE or not np.all(np.isfinite(x)):
        raise ValueError(f"start states must be finite rows of {fb.N_STATE} four-bar states")
    return x


def fly_regulated(model: fb.FourBarModel, gains: FourBarGains, x0: FloatArray, wingbeats: int,
                  steps_per_piece: int, record: bool = False) -> RegulatedFlight:
    """Fly ``wingbeats`` wingbeats from ``x0`` (at a section) under the regulator."""
    x = _check_start(x0)[0].copy()
    plant = fb.FourBarPlant(model)
    work = new_work(fb.N_STATE)
    y = np.empty(plant.n_output)
    coords = np.empty(len(COORDINATES))
    sections = np.empty((wingbeats + 1, fb.N_STATE))
    inputs = np.empty((wingbeats, 6))
    steps = np.empty((wingbeats, 6 * steps_per_piece, fb.N_STATE)) if record else None
    sections[0] = x
    g = gains
    for k in range(wingbeats):
        section_coordinates_kernel(x, g.attitude_star, coords)
        u = np.empty(6)
        regulator_kernel(g.u_star, g.x_star, g.gain, g.u_min, g.u_max, g.min_segment, coords, u)
        inputs[k] = u
        fb.fourbar_wingbeat(x, u, plant.params, steps_per_piece, work, y, record,
                            steps[k] if record else np.empty((0, fb.N_STATE)))
        sections[k + 1] = x
    return RegulatedFlight(sections, inputs, steps)


@numba.njit(parallel=True, nogil=True, cache=True)
def _batch(x, p, u_star, x_star, attitude_star, gain, u_min, u_max, min_segment, wingbeats, steps_per_piece,
           sections, inputs):
    n_runs, n_state = x.shape
    for r in numba.prange(n_runs):
        xr = x[r]
        work = np.empty((5, n_state))
        y = np.empty(fb.N_RIGID_BODY_OUTPUTS + len(fb.EXTRA_OUTPUT_NAMES))
        coords = np.empty(12)
        none = np.empty((0, n_state))
        sections[r, 0] = xr
        for k in range(wingbeats):
            section_coordinates_kernel(xr, attitude_star, coords)
            u = np.empty(6)
            regulator_kernel(u_star, x_star, gain, u_min, u_max, min_segment, coords, u)
            inputs[r, k] = u
            fb.fourbar_wingbeat(xr, u, p, steps_per_piece, work, y, False, none)
            sections[r, k + 1] = xr


def fly_regulated_batch(model: fb.FourBarModel, gains: FourBarGains, x0: FloatArray, wingbeats: int,
                        steps_per_piece: int) -> tuple[FloatArray, FloatArray]:
    """Fly every start state in ``x0`` (runs × n_state) like :func:`fly_regulated`, in one
    compiled loop parallel over runs. Returns the sections (runs × (wingbeats + 1) ×
    n_state) and the durations (runs × wingbeats × 6)."""
    x = _check_start(x0)
    plant = fb.FourBarPlant(model)
    sections = np.empty((x.shape[0], wingbeats + 1, fb.N_STATE))
    inputs = np.empty((x.shape[0], wingbeats, 6))
    g = gains
    _batch(x, plant.params, g.u_star, g.x_star, g.attitude_star, g.gain, g.u_min, g.u_max, g.min_segment,
           wingbeats, steps_per_piece, sections, inputs)
    return sections, inputs


@numba.njit(parallel=True, nogil=True, cache=True)
def _predict(p, starts, commands, steps_per_piece, out):
    n_sets = p.shape[0]
    n_beats, n_state = starts.shape
    for j in numba.prange(n_sets * n_beats):
        s, k = j // n_beats, j % n_beats
        x = starts[k].copy()
        fb.fourbar_wingbeat(x, commands[k], p[s], steps_per_piece, np.empty((5, n_state)),
                            np.empty(fb.N_RIGID_BODY_OUTPUTS + len(fb.EXTRA_OUTPUT_NAMES)), False,
                            np.empty((0, n_state)))
        out[s, k] = x


def predict_wingbeats(params: FloatArray, starts: FloatArray, commands: FloatArray,
                      steps_per_piece: int) -> FloatArray:
    """Each wingbeat flown from its own start under its own command, for every parameter
    vector (rows of ``params``): (sets, wingbeats, n_state), parallel over both. The
    one-step predictions of identification (analysis/wingbeat_identify.py)."""
    p = np.ascontiguousarray(np.atleast_2d(params), dtype=float)
    x = _check_start(starts)
    u = np.ascontiguousarray(commands, dtype=float)
    if u.shape != (x.shape[0], 6):
        raise ValueError(f"one command of 6 durations per start, got {u.shape} for {x.shape[0]} starts")
    out = np.empty((p.shape[0], x.shape[0], fb.N_STATE))
    _predict(p, x, u, steps_per_piece, out)
    return out


class FourBarPlantSide:
    """The four-bar plant node's numerics: the state at each section, and one wingbeat at
    a time under the durations the controller sent, measured by the IMU as it goes
    (flapping_sil.engine.wingbeat_run.PlantSide). The wingbeat is
    :func:`flapping_sil.models.fourbar.fourbar_wingbeat`, as in the loops above, so a
    graph flies the batch loop's numbers."""

    def __init__(self, model: fb.FourBarModel, start: FloatArray, steps_per_piece: int, imu: ImuParams,
                 imu_samples_per_piece: int, imu_seed: int) -> None:
        from flapping_sil.sensors.imu import ImuStream
        from flapping_sil.sensors.rng import NormalStream

        self.plant = fb.FourBarPlant(model)
        self.steps = steps_per_piece
        if self.steps % imu_samples_per_piece:
            raise ValueError(f"{imu_samples_per_piece} IMU samples per piece do not divide the "
                             f"{self.steps} integration steps of a piece")
        self.every = self.steps // imu_samples_per_piece
        self.imu = ImuStream(imu, NormalStream(imu_seed))
        self.x = np.array(start, dtype=float)
        self.k = 0
        self.time = 0.0
        self._work = new_work(fb.N_STATE)
        self._y = np.empty(self.plant.n_output)
        self._rows = np.empty((6 * self.steps, fb.N_STATE))

    def fly(self, u: FloatArray) -> WingbeatSamples:
        """Fly wingbeat k with the durations ``u`` (checked: a wingbeat the model can fly)."""
        u = fb.check_control(u)
        edges = fb.piece_edges(u)
        fb.fourbar_wingbeat(self.x, u, self.plant.params, self.steps, self._work, self._y, True, self._rows)
        pick = np.arange(self.every - 1, 6 * self.steps, self.every)
        piece = pick // self.steps
        pick = pick[edges[piece + 1] > edges[piece]]      # a piece of zero length has no samples
        t_local = fb.step_times(u, self.steps)[pick]
        states = self._rows[pick].copy()
        outputs = fb.outputs_at(self.plant, states, t_local, u)
        imu = np.empty((len(pick), 6))
        previous = 0.0
        for i, y in enumerate(outputs):
            imu[i] = self.imu.sample(y[_RATES], y[_FORCE], y[OUT_FLAP_FREQ], y[OUT_FLAP_PHASE], t_local[i] - previous)
            previous = t_local[i]
        samples = WingbeatSamples(self.time + t_local, states, imu)
        self.time += float(np.sum(u[:4]))
        self.k += 1
        return samples
