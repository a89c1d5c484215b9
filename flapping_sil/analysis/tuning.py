"""Tuning the Nimble's pitch PD gains against written requirements (Kajak et al. 2019 §4).

The paper's point is that the model is good enough for control design: its stability map
and simulations predicted the fast-flight pitch oscillation of §4.6 and the higher K_D
that removed it on the robot. :func:`tune` makes that a search. A candidate (K_P, K_D) is
judged by three requirements (:class:`Requirements`, a YAML file the user writes):

- **stability** (§4.1): the least damping ratio ζ of the linearised closed loop (PD and
  the 15 Hz command filter, :func:`flapping_sil.analysis.linearise.closed_loop_matrices`)
  over the level-flight trims of a speed range must reach ``min_damping``;
- **step** (§4.3): in the nonlinear closed loop (the batch engine), the 90 % response time
  of its step and the overshoot beyond the set point;
- **fast flight** (§4.6): the pitch oscillation (half peak-to-peak θ) 8-12 s into the 70°
  hold at full throttle, the window of the paper's claim (analysis/claims.py);

each over every repeat of its scenario (their variation of start and timing), the worst
repeat counting: tuned on one repeat, the winner sat on the oscillation's edge and
oscillated by 36° in another (measured).

Every candidate of a generation flies in one batch (a variant each). The search is scipy's
differential evolution over the gain box; the cost is the step's response time when every
requirement is met, else 1 s more per unit of the requirements' violations, each relative
to its limit, so a feasible candidate always beats an infeasible one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from flapping_sil.analysis.claims import LATE_WINDOW_S, Trial, oscillation, overshoot_deg, response_time_s
from flapping_sil.analysis.linearise import SaturatedTrimError, closed_loop_matrices, damping_ratio, linearise_trim
from flapping_sil.analysis.trim import TrimError, level_flight_trim
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.distributed import Mapper, simulate_chunked
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario, merge
from flapping_sil.models.nimble import U_DIH
from flapping_sil.paths import resolve

__all__ = ["Evaluation", "Requirements", "TuneResult", "Tuner", "load_requirements", "tune"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GainBox:
    kp_min: float = param(0.2, lo=0.0, lo_open=True, hi=5.0, doc="least K_P searched [rad/rad]")
    kp_max: float = param(1.5, lo=0.0, lo_open=True, hi=5.0, doc="largest K_P searched [rad/rad]")
    kd_min: float = param(0.02, lo=0.0, lo_open=True, hi=2.0, unit="s", doc="least K_D searched")
    kd_max: float = param(0.4, lo=0.0, lo_open=True, hi=2.0, unit="s", doc="largest K_D searched")

    def validate(self, source: str, prefix: str) -> None:
        for name in ("kp", "kd"):
            if getattr(self, f"{name}_min") >= getattr(self, f"{name}_max"):
                raise ConfigError(source, f"{prefix}{name}_min", f"must be below {name}_max")


@dataclass(frozen=True)
class StabilitySpec:
    speed_min: float = param(0.0, unit="m/s", lo=0.0, hi=10.0, doc="slowest level flight checked")
    speed_max: float = param(6.0, unit="m/s", lo=0.0, hi=10.0, doc="fastest level flight checked")
    points: int = param(13, lo=2, hi=200, doc="speeds checked, evenly spaced")
    min_damping: float = param(0.05, lo=-1.0, hi=1.0, doc="least damping ratio ζ allowed at any of them")

    def validate(self, source: str, prefix: str) -> None:
        if self.speed_min >= self.speed_max:
            raise ConfigError(source, f"{prefix}speed_min", "must be below speed_max")


@dataclass(frozen=True)
class StepSpec:
    scenario: str = param("step_30_nominal", doc="scenario with a pitch step (name in config/scenarios or path)")
    max_response_time_s: float = param(0.4, unit="s", lo=0.0, lo_open=True, hi=10.0,
                                       doc="longest time to 90 % of the step")
    max_overshoot_deg: float = param(10.0, unit="deg", lo=0.0, lo_open=True, hi=90.0,
                                     doc="largest pitch beyond the set point while it is held")


@dataclass(frozen=True)
class FastFlightSpec:
    scenario: str = param("fast_forward_70", doc="the 70° full-throttle flight of §4.6 (or one like it)")
    max_oscillation_deg: float = param(2.0, unit="deg", lo=0.0, lo_open=True, hi=90.0,
                                       doc="largest pitch oscillation (half peak-to-peak) 8-12 s into the hold")


@dataclass(frozen=True)
class Requirements:
    gains: GainBox
    stability: StabilitySpec
    step: StepSpec
    fast_flight: FastFlightSpec
    source: str = ""


def load_requirements(path: str | Path) -> Requirements:
    """A requirements file: sections ``gains``, ``stability``, ``step``, ``fast_flight``
    (each optional, every key optional; unknown keys are refused)."""
    source = str(path)
    data = load_yaml(path)
    known = {"gains", "stability", "step", "fast_flight"}
    if set(data) - known:
        raise ConfigError(source, sorted(set(data) - known)[0], f"unknown key (known keys: {', '.join(sorted(known))})")
    return Requirements(build(GainBox, data.get("gains"), source, "gains."),
                        build(StabilitySpec, data.get("stability"), source, "stability."),
                        build(StepSpec, data.get("step"), source, "step."),
                        build(FastFlightSpec, data.get("fast_flight"), source, "fast_flight."), source)


@dataclass(frozen=True)
class Evaluation:
    """One candidate against the requirements."""

    kp: float
    kd: float
    min_damping: float            # least ζ over the speed range (−inf: no trim there)
    response_time_s: float        # NaN: the step was never reached
    overshoot_deg: float
    oscillation_deg: float
    violations: tuple[str, ...]   # the requirements it misses, in words
    cost: float

    @property
    def meets(self) -> bool:
        return not self.violations


@dataclass(frozen=True)
class TuneResult:
    nominal: Evaluation           # the scenario's own gains
    best: Evaluation
    evaluations: int
    generations: int


def _scenario(name: str) -> Scenario:
    path = Path(name)
    return load_scenario(path if path.suffix in (".yaml", ".yml") else resolve(f"scenarios/{name}.yaml"))


class Tuner:
    """Evaluates candidate gains (module docstring): the linearised models of the speed
    range computed once, every candidate's flights in one batch per scenario (``mapper``:
    in chunks through it, e.g. a Dask cluster; the same numbers)."""

    def __init__(self, requirements: Requirements, mapper: Mapper | None = None) -> None:
        self.req = requirements
        self.mapper = mapper
        self.step = _scenario(requirements.step.scenario)
        self.fast = _scenario(requirements.fast_flight.scenario)
        flown = merge(self.step.autopilot_data, self.step.variants[0].autopilot_overrides)
        self.nominal_gains = (float(flown["pd"]["kp"]), float(flown["pd"]["kd"]))
        self.filter_cutoff_hz = float(flown.get("command_filter", {}).get("cutoff_hz", 15.0))
        s = requirements.stability
        self.models = []                   # (A_r, B_r) of each level-flight trim
        for speed in np.linspace(s.speed_min, s.speed_max, s.points):
            try:
                self.models.append(linearise_trim(self.step.plant_params,
                                                  level_flight_trim(self.step.plant_params, float(speed))))
            except (TrimError, SaturatedTrimError):
                self.models.append(None)   # no level flight there: it counts as unstable
        self.evaluations = 0

    def min_damping(self, kp: FloatArray, kd: FloatArray) -> FloatArray:
        """Least damping ratio over the speed range, per candidate."""
        least = np.full(kp.shape, np.inf)
        for model in self.models:
            if model is None:
                return np.full(kp.shape, -np.inf)
            a_cl = closed_loop_matrices(model[0], model[1], kp, kd, self.filter_cutoff_hz, True, input_index=U_DIH)
            least = np.minimum(least, damping_ratio(np.linalg.eigvals(a_cl)).min(axis=-1))
        return least

    def fly(self, scenario: Scenario, gains: Sequence[tuple[float, float]], repeats: int | None = 1
            ) -> list[list[Trial]]:
        """The repeats of ``scenario``'s first variant (None: all of its own) with each
        candidate's gains, in one batch; per candidate, its repeats. Every candidate flies the
        same starts and timings (common random numbers: the ranking is the gains')."""
        first = dataclasses.replace(scenario, variants=scenario.variants[:1])
        repeated = build_runs(first, repeats=repeats)
        runs = [dataclasses.replace(run, autopilot=dataclasses.replace(
                    run.autopilot, pd=dataclasses.replace(run.autopilot.pd, kp=kp, kd=kd)),
                    metadata={**run.metadata, "candidate": i})
                for i, (kp, kd) in enumerate(gains) for run in repeated]
        res = (simulate(runs, scenario.n_ticks, scenario.settings(), progress=False) if self.mapper is None
               else simulate_chunked(runs, scenario.n_ticks, scenario.settings(), self.mapper))
        trials: list[list[Trial]] = [[] for _ in gains]
        for i, meta in enumerate(res.metadata):
            sig = res.run(i)
            changes = np.flatnonzero(np.diff(sig["pitch_sp"]) != 0)
            if not changes.size:
                raise ConfigError(scenario.source, "pilot", "the scenario has no pitch step to judge")
            trials[int(meta["candidate"])].append(
                Trial(sig, int(changes[0]) + 1, int(changes[1]) + 1 if changes.size > 1 else len(sig["time"])))
        return trials

    def evaluate(self, gains: Sequence[tuple[float, float]]) -> list[Evaluation]:
        gains = [(float(kp), float(kd)) for kp, kd in gains]
        kp = np.array([g[0] for g in gains])
        kd = np.array([g[1] for g in gains])
        zeta = self.min_damping(kp, kd)
        steps, fasts = self.fly(self.step, gains, None), self.fly(self.fast, gains, None)
        self.evaluations += len(gains)
        r = self.req
        out = []
        for i, (p, d) in enumerate(gains):
            # the worst repeat: a pair that passes one start and timing but not the next is no answer
            t90 = max(response_time_s(t) for t in steps[i])
            over = max(overshoot_deg(t) for t in steps[i])
            osc = max(oscillation(t, *LATE_WINDOW_S)[0] for t in fasts[i])
            ratios = {  # how far past each limit, relative to it (0: met)
                f"least damping {zeta[i]:.3f} < {r.stability.min_damping:g}":
                    max(0.0, (r.stability.min_damping - zeta[i]) / max(abs(r.stability.min_damping), 0.05)),
                f"step response {t90:.3f} s > {r.step.max_response_time_s:g} s":
                    1.0 if math.isnan(t90) else max(0.0, t90 / r.step.max_response_time_s - 1.0),
                f"overshoot {over:.2f}° > {r.step.max_overshoot_deg:g}°":
                    max(0.0, over / r.step.max_overshoot_deg - 1.0),
                f"fast-flight oscillation {osc:.2f}° > {r.fast_flight.max_oscillation_deg:g}°":
                    max(0.0, osc / r.fast_flight.max_oscillation_deg - 1.0),
            }
            missed = tuple(text for text, excess in ratios.items() if excess > 0.0)
            excess = sum(min(v, 10.0) if np.isfinite(v) else 10.0 for v in ratios.values())   # no trim: 10
            cost = (t90 if not math.isnan(t90) else r.step.max_response_time_s * 2) + (1.0 + excess if missed else 0.0)
            out.append(Evaluation(p, d, float(zeta[i]), t90, over, osc, missed, float(cost)))
        return out


def tune(requirements: Requirements, seed: int = 0, generations: int = 12, population: int = 8,
         mapper: Mapper | None = None) -> TuneResult:
    """The gains that meet ``requirements`` best (module docstring), by differential evolution
    over the gain box (``population`` × 2 candidates a generation, each generation one
    batch), seeded: the same call gives the same gains, here or through ``mapper``."""
    tuner = Tuner(requirements, mapper)
    nominal = tuner.evaluate([tuner.nominal_gains])[0]
    g = requirements.gains
    best: list[Evaluation] = []

    def cost(x: FloatArray) -> FloatArray:               # x: (2, S), a generation
        evaluated = tuner.evaluate(list(zip(x[0], x[1])))
        best.extend(evaluated)
        return np.array([e.cost for e in evaluated])

    result = differential_evolution(cost, [(g.kp_min, g.kp_max), (g.kd_min, g.kd_max)], seed=seed,
                                    maxiter=generations, popsize=population, vectorized=True, updating="deferred",
                                    polish=False, tol=1e-3)
    winner = min(best, key=lambda e: e.cost)
    return TuneResult(nominal, winner, tuner.evaluations, int(result.nit))
