"""Recovery of the four-bar robot from perturbations of its hover (Vejdani et al. §6).

The paper's evidence (Fig. 8 and its text): after an initial nose-down pitch
perturbation "all the time intervals approach their nominal values for the unperturbed
periodic cycle after about ten wingbeats", and "the maximum change of the wingbeat period
with respect to the reference value (T_ref) is about 4 %". The metrics here are those two
sentences: the wingbeat after which every duration stays within ``settle_fraction`` of
its largest deviation from u* (Fig. 8's curves flattening onto their nominal values),
and max_k |T_k / T_ref − 1|. The paper gives no perturbation size; the report sweeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.fourbar_trim import HoverOrbit
from flapping_sil.analysis.perturbations import PERTURBATIONS, perturb
from flapping_sil.autopilot.fourbar_regulator import FourBarGains
from flapping_sil.engine.fourbar_loop import RegulatedFlight, fly_regulated_batch
from flapping_sil.frames import quaternion_multiply
from flapping_sil.models import fourbar as fb

__all__ = ["Case", "PERTURBATIONS", "Recovery", "perturbed_start", "recovery", "recovery_forces", "sweep"]

FloatArray = NDArray[np.float64]

def perturbed_start(orbit: HoverOrbit, kind: str, size: float) -> FloatArray:
    """The limit cycle's section state with one perturbation (:data:`PERTURBATIONS`)."""
    return perturb(orbit.state, fb.S_X, kind, size)


@dataclass(frozen=True)
class Recovery:
    settled_wingbeat: int | None     # None: not settled within the flight
    max_period_change: float         # max |T_k/T_ref − 1|
    max_input_change: float          # max |u_k − u*| / T_ref
    final_position_error: float      # m, at the last section
    final_attitude_error: float      # rad, at the last section
    saturated: bool                  # some duration reached its bound


def recovery(flight: RegulatedFlight, orbit: HoverOrbit, u_min: FloatArray, u_max: FloatArray,
             settle_fraction: float = 0.05) -> Recovery:
    """The §6 metrics of a regulated flight from a perturbed start (module docstring)."""
    t_ref = orbit.period
    dev = np.max(np.abs(flight.inputs - orbit.control), axis=1)
    peak = float(np.max(dev))
    settled: int | None = 0
    if peak > 0.0:
        above = np.nonzero(dev > settle_fraction * peak)[0]
        last = int(above[-1]) + 1
        settled = last if last < len(dev) else None
    final = flight.sections[-1]
    rel = quaternion_multiply(orbit.state[fb.S_QW:fb.S_QZ + 1] * np.array([1, -1, -1, -1]),
                              final[fb.S_QW:fb.S_QZ + 1])
    angle = 2.0 * math.atan2(float(np.linalg.norm(rel[1:])), abs(float(rel[0])))
    sat = bool(np.any(flight.inputs <= u_min * (1 + 1e-12)) or np.any(flight.inputs >= u_max * (1 - 1e-12)))
    return Recovery(settled, float(np.max(np.abs(flight.periods / t_ref - 1.0))), peak / t_ref,
                    float(np.linalg.norm(final[fb.S_X:fb.S_Z + 1] - orbit.state[fb.S_X:fb.S_Z + 1])), angle, sat)


@dataclass(frozen=True)
class Case:
    kind: str
    size: float
    result: Recovery


def sweep(model: fb.FourBarModel, orbit: HoverOrbit, gains: FourBarGains, cases: Sequence[tuple[str, float]],
          wingbeats: int) -> list[Case]:
    """The §6 metrics of every (perturbation, size) in ``cases``, flown together in the
    batch loop."""
    if not cases:
        return []
    starts = np.array([perturbed_start(orbit, kind, size) for kind, size in cases])
    sections, inputs = fly_regulated_batch(model, gains, starts, wingbeats, orbit.steps_per_piece)
    return [Case(kind, size, recovery(RegulatedFlight(sections[i], inputs[i], None), orbit, gains.u_min, gains.u_max))
            for i, (kind, size) in enumerate(cases)]


def recovery_forces(model: fb.FourBarModel, flight: RegulatedFlight, steps_per_piece: int
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(time, aerodynamic force / body weight, aerodynamic moment / (body weight × wing
    length)) through a regulated flight, body frame (Fig. 9's normalisation), from every
    wingbeat's RK4 steps."""
    plant = fb.FourBarPlant(model)
    weight = model.weight
    times, forces, moments = [], [], []
    start = 0.0
    for k, u in enumerate(flight.inputs):
        t, _, y = fb.wingbeat_history(plant, flight.sections[k], u, steps_per_piece)
        times.append(start + t[:-1])
        forces.append(y[:-1, fb.Y_FORCE:fb.Y_FORCE + 3] / weight)
        moments.append(y[:-1, fb.Y_TORQUE:fb.Y_TORQUE + 3] / (weight * model.params.wing_length))
        start += t[-1]
    return np.concatenate(times), np.vstack(forces), np.vstack(moments)
