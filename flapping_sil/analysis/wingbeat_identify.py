"""Identifying a wingbeat-resolved robot's model parameters from recorded flights (bags),
robot-neutral: the wingbeat map's one-step prediction.

A recorded wingbeat flight holds, at every section k, the body state b_k the controller
was given (``section_state``) and the command u_k it sent (``actuator_controls``). With
parameters θ the robot's wingbeat map predicts b̂_{k+1} = P_θ(b_k, u_k); the fit minimises

    J(θ) = mean over k and coordinates of ((b̂_{k+1} ⊖ b_{k+1}) / s)²

an equation error: each wingbeat is flown from its recorded start, so a robot that is
unstable in open loop (the four-bar robot's pitch grows 1.38× a wingbeat, docs/fourbar.md
§7) does not run away over the record as a simulation of the whole flight would. ⊖ is
the difference in position, body velocity and body rate, and for the attitude the rotation
vector from the recorded to the predicted attitude; s is the spread of each coordinate's
recorded one-step change, so every coordinate counts by how much the flight moves it.
The search is :func:`flapping_sil.analysis.identify.global_fit` (differential evolution,
each generation one parallel prediction of every candidate and wingbeat, then a
least-squares polish; standard errors, correlation, cost landscape), as for the Nimble.

The robot gives its predictor (``identifiable_plant`` in its module in flapping_sil/robots/):
its parameter record, the fields that may be freed, and the batch prediction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.identify import FreeParameter, GlobalFit, IdentifyError, global_fit

__all__ = ["RecordedFlight", "WingbeatFit", "WingbeatPredictor", "WingbeatProblem", "fit_wingbeats",
           "one_step_residuals", "remote_cost"]

FloatArray = NDArray[np.float64]


class WingbeatPredictor(Protocol):
    robot: str
    base: Any                              # the robot's parameter record (a dataclass)
    free_fields: tuple[str, ...]           # the fields a fit may free

    def predict(self, records: Sequence[Any], bodies: FloatArray, commands: FloatArray) -> FloatArray:
        """The body after each wingbeat (sets, wingbeats, 13), flown from ``bodies[k]``
        (wingbeats, 13) under ``commands[k]`` with each parameter record."""


@dataclass(frozen=True)
class RecordedFlight:
    source: str
    bodies: FloatArray      # (wingbeats + 1, 13) at the sections
    commands: FloatArray    # (wingbeats, n_input)


def _attitude_difference(q_rec: FloatArray, q_hat: FloatArray) -> FloatArray:
    """The rotation vector (small-angle: twice the vector part) of q_rec⁻¹ ⊗ q_hat."""
    w0, v0 = q_rec[..., 0], q_rec[..., 1:]
    w, v = q_hat[..., 0], q_hat[..., 1:]
    scalar = w0 * w + np.sum(v0 * v, axis=-1)
    vector = w0[..., None] * v - w[..., None] * v0 - np.cross(v0, v)
    return 2.0 * np.sign(scalar)[..., None] * vector


def one_step_residuals(predicted: FloatArray, recorded: FloatArray) -> FloatArray:
    """(…, 12): position, attitude (rotation vector), velocity and rate of the predicted
    body states (…, 13) off the recorded ones."""
    return np.concatenate([predicted[..., 0:3] - recorded[..., 0:3],
                           _attitude_difference(recorded[..., 3:7], predicted[..., 3:7]),
                           predicted[..., 7:13] - recorded[..., 7:13]], axis=-1)


class WingbeatProblem:
    """J(θ) of the module docstring over one or more recorded flights."""

    def __init__(self, predictor: WingbeatPredictor, flights: Sequence[RecordedFlight],
                 free: Sequence[FreeParameter], mapper=None, scenario: str | None = None, chunks: int = 1) -> None:
        if not flights:
            raise IdentifyError("no recorded flights to identify from")
        for p in free:
            if p.name not in predictor.free_fields:
                raise IdentifyError(f"cannot identify {p.name!r} of the {predictor.robot}; choose from "
                                    f"{', '.join(predictor.free_fields)}")
            if not p.lo < p.hi:
                raise IdentifyError(f"the range of {p.name} is empty ({p.lo} … {p.hi})")
        self.predictor = predictor
        self.free = tuple(free)
        self.flights = tuple(flights)
        self.starts = np.concatenate([f.bodies[:-1] for f in flights])
        self.ends = np.concatenate([f.bodies[1:] for f in flights])
        self.commands = np.concatenate([f.commands for f in flights])
        if self.starts.shape[0] < 2 * len(free):
            raise IdentifyError(f"{self.starts.shape[0]} wingbeats are too few to identify {len(free)} parameters")
        changes = one_step_residuals(self.ends, self.starts)
        self.scale = np.maximum(np.std(changes, axis=0), 1e-9)
        self.evaluations = 0
        if mapper is not None and scenario is None:
            raise ValueError("a mapper's workers load the predictor from the scenario: give scenario")
        self.mapper, self.scenario, self.chunks = mapper, scenario, max(1, chunks)

    @property
    def start_values(self) -> FloatArray:
        return np.array([getattr(self.predictor.base, p.name) for p in self.free], dtype=float)

    def records(self, values: FloatArray) -> list[Any]:
        return [dataclasses.replace(self.predictor.base, **{p.name: float(v) for p, v in zip(self.free, row)})
                for row in np.atleast_2d(values)]

    def _residuals(self, values: FloatArray) -> FloatArray:
        records = self.records(values)
        self.evaluations += len(records)
        predicted = self.predictor.predict(records, self.starts, self.commands)
        return one_step_residuals(predicted, self.ends[None]) / self.scale

    def cost(self, values: FloatArray) -> FloatArray:
        values = np.atleast_2d(np.asarray(values, dtype=float))
        if self.mapper is None:
            return _cost(self._residuals(values))
        self.evaluations += values.shape[0]
        parts = [c for c in np.array_split(values, self.chunks) if c.size]
        names = tuple(p.name for p in self.free)
        found = self.mapper(remote_cost, [(self.scenario, names, self.starts, self.ends, self.commands, self.scale, c)
                                          for c in parts])
        return np.concatenate(found)

    def residuals(self, values: FloatArray) -> FloatArray:
        r = self._residuals(np.asarray(values, dtype=float)[None])[0].ravel()
        return np.where(np.isfinite(r), r, 1e3)


def _cost(r: FloatArray) -> FloatArray:
    cost = np.mean(r * r, axis=(1, 2))
    return np.where(np.isfinite(cost), cost, 1e6)


_PREDICTORS: dict[str, WingbeatPredictor] = {}


def remote_cost(scenario: str, names: tuple[str, ...], starts: FloatArray, ends: FloatArray, commands: FloatArray,
                scale: FloatArray, values: FloatArray) -> FloatArray:
    """J of each row of ``values`` on a worker (its predictor loaded from the scenario once a process)."""
    if scenario not in _PREDICTORS:
        from flapping_sil.engine.wingbeat_run import load_identifiable_plant

        _PREDICTORS[scenario] = load_identifiable_plant(scenario)
    predictor = _PREDICTORS[scenario]
    records = [dataclasses.replace(predictor.base, **{n: float(v) for n, v in zip(names, row)}) for row in values]
    return _cost(one_step_residuals(predictor.predict(records, starts, commands), ends[None]) / scale)


@dataclass(frozen=True)
class WingbeatFit:
    names: tuple[str, ...]
    values: tuple[float, ...]
    start_values: tuple[float, ...]
    fit: GlobalFit
    wingbeats: int
    sources: tuple[str, ...]

    def record(self, base: Any) -> Any:
        return dataclasses.replace(base, **dict(zip(self.names, self.values)))


def fit_wingbeats(problem: WingbeatProblem, seed: int = 0, generations: int = 30, population: int = 10,
                  landscape_points: int = 21) -> WingbeatFit:
    """The free parameters minimising J (module docstring)."""
    fit = global_fit(problem, [(p.lo, p.hi) for p in problem.free], problem.start_values, seed, generations,
                     population, landscape_points)
    return WingbeatFit(tuple(p.name for p in problem.free), tuple(float(v) for v in fit.values),
                       tuple(float(v) for v in problem.start_values), fit, problem.starts.shape[0],
                       tuple(f.source for f in problem.flights))
