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
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from flapping_sil.analysis.claims import LATE_WINDOW_S, Trial, oscillation, overshoot_deg, response_time_s
from flapping_sil.analysis.linearise import SaturatedTrimError, closed_loop_matrices, damping_ratio, linearise_trim
from flapping_sil.analysis.trim import TrimError, level_flight_trim
from flapping_sil.autopilot.schedule import design_kd_schedule
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.engine.batch import RunSpec, simulate
from flapping_sil.engine.distributed import Mapper, simulate_chunked
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario, merge
from flapping_sil.models.nimble import U_DIH
from flapping_sil.paths import resolve

__all__ = ["Evaluation", "Requirements", "TuneResult", "Tuner", "flight_measures", "load_requirements", "step_trial",
           "tune"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GainBox:
    kp_min: float = param(0.2, lo=0.0, lo_open=True, hi=5.0, doc="least K_P searched [rad/rad]")
    kp_max: float = param(1.5, lo=0.0, lo_open=True, hi=5.0, doc="largest K_P searched [rad/rad]")
    kd_min: float = param(0.02, lo=0.0, lo_open=True, hi=2.0, unit="s", doc="least K_D searched")
    kd_max: float = param(0.4, lo=0.0, lo_open=True, hi=2.0, unit="s", doc="largest K_D searched")
    cutoff_min_hz: float = param(0.0, lo=0.0, hi=200.0, unit="Hz",
                                 doc="least command-filter cut-off searched (both 0: not searched, the scenario's)")
    cutoff_max_hz: float = param(0.0, lo=0.0, hi=200.0, unit="Hz", doc="largest command-filter cut-off searched")

    @property
    def searches_cutoff(self) -> bool:
        return self.cutoff_max_hz > 0.0

    def validate(self, source: str, prefix: str) -> None:
        for name in ("kp", "kd"):
            if getattr(self, f"{name}_min") >= getattr(self, f"{name}_max"):
                raise ConfigError(source, f"{prefix}{name}_min", f"must be below {name}_max")
        if self.searches_cutoff and not 0.0 < self.cutoff_min_hz < self.cutoff_max_hz:
            raise ConfigError(source, f"{prefix}cutoff_min_hz", "must be above 0 and below cutoff_max_hz "
                                                                "(or both 0: the cut-off is not searched)")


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
    kd: float | tuple[float, ...]  # scheduled: one per schedule speed
    cutoff_hz: float              # the command filter's cut-off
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
    nominal: Evaluation           # the scenario's own gains (scheduled: the controller's start-up design)
    best: Evaluation
    evaluations: int
    generations: int
    schedule_speeds: tuple[float, ...] = ()    # scheduled: the speeds of the K_D schedule [m/s]
    baselines: tuple[tuple[str, Evaluation], ...] = ()   # other gains shown beside (the constant nominal K_D)


def _scenario(name: str) -> Scenario:
    path = Path(name)
    return load_scenario(path if path.suffix in (".yaml", ".yml") else resolve(f"scenarios/{name}.yaml"))


class Tuner:
    """Evaluates candidate gains (module docstring): the linearised models of the speed
    range computed once, every candidate's flights in one batch per scenario (``mapper``:
    in chunks through it, e.g. a Dask cluster; the same numbers)."""

    def __init__(self, requirements: Requirements, mapper: Mapper | None = None,
                 schedule_speeds: Sequence[float] | None = None) -> None:
        self.req = requirements
        self.mapper = mapper
        # candidates' K_D: one number, or with schedule_speeds one per speed (scheduled_pd)
        self.schedule_speeds = None if schedule_speeds is None else np.asarray(schedule_speeds, dtype=float)
        self.step = _scenario(requirements.step.scenario)
        self.fast = _scenario(requirements.fast_flight.scenario)
        flown = merge(self.step.autopilot_data, self.step.variants[0].autopilot_overrides)
        self.nominal_gains = (float(flown["pd"]["kp"]), float(flown["pd"]["kd"]))
        self.filter_cutoff_hz = float(flown.get("command_filter", {}).get("cutoff_hz", 15.0))
        s = requirements.stability
        self.speeds = np.linspace(s.speed_min, s.speed_max, s.points)
        self.models = []                   # (A_r, B_r) of each level-flight trim
        for speed in self.speeds:
            try:
                self.models.append(linearise_trim(self.step.plant_params,
                                                  level_flight_trim(self.step.plant_params, float(speed))))
            except (TrimError, SaturatedTrimError):
                self.models.append(None)   # no level flight there: it counts as unstable
        self.evaluations = 0

    def min_damping(self, kp: FloatArray, kd: FloatArray, cutoff_hz: FloatArray | None = None) -> FloatArray:
        """Least damping ratio over the speed range, per candidate; ``kd`` (S,) or, scheduled,
        (S, G): each speed's K_D read off the schedule (linear between, held beyond);
        ``cutoff_hz`` (S,): each candidate's filter cut-off (default the scenario's)."""
        cutoff = np.full(kp.shape, self.filter_cutoff_hz) if cutoff_hz is None else np.asarray(cutoff_hz)
        least = np.full(kp.shape, np.inf)
        for speed, model in zip(self.speeds, self.models):
            if model is None:
                return np.full(kp.shape, -np.inf)
            kd_here = kd if kd.ndim == 1 else np.array([np.interp(speed, self.schedule_speeds, row) for row in kd])
            for c in np.unique(cutoff):            # one closed loop per cut-off, vectorised over the gains
                at = cutoff == c
                a_cl = closed_loop_matrices(model[0], model[1], kp[at], kd_here[at], float(c), True,
                                            input_index=U_DIH)
                least[at] = np.minimum(least[at], damping_ratio(np.linalg.eigvals(a_cl)).min(axis=-1))
        return least

    def fly(self, scenario: Scenario, gains: Sequence[tuple[float, float]], repeats: int | None = 1
            ) -> list[list[Trial]]:
        """The repeats of ``scenario``'s first variant (None: all of its own) with each
        candidate's gains, in one batch; per candidate, its repeats. Every candidate flies the
        same starts and timings (common random numbers: the ranking is the gains')."""
        first = dataclasses.replace(scenario, variants=scenario.variants[:1])
        repeated = build_runs(first, repeats=repeats)
        runs = [self._with_gains(run, *gain, candidate=i) for i, gain in enumerate(gains) for run in repeated]
        res = (simulate(runs, scenario.n_ticks, scenario.settings(), progress=False) if self.mapper is None
               else simulate_chunked(runs, scenario.n_ticks, scenario.settings(), self.mapper))
        trials: list[list[Trial]] = [[] for _ in gains]
        for i, meta in enumerate(res.metadata):
            trials[int(meta["candidate"])].append(step_trial(res.run(i), scenario.source))
        return trials

    def _with_gains(self, run: RunSpec, kp: float, kd: float | tuple[float, ...], cutoff_hz: float | None = None, *,
                    candidate: int) -> RunSpec:
        meta = {**run.metadata, "candidate": candidate}
        autopilot = run.autopilot
        if cutoff_hz is not None:
            autopilot = dataclasses.replace(autopilot, command_filter=dataclasses.replace(autopilot.command_filter,
                                                                                          cutoff_hz=cutoff_hz))
        if isinstance(kd, tuple):          # scheduled: K_D set every tick from the schedule
            pd = dataclasses.replace(autopilot.pd, kp=kp)
            return dataclasses.replace(run, autopilot=dataclasses.replace(autopilot, pd=pd), metadata=meta,
                                       kd_schedule=(self.schedule_speeds, np.array(kd)))
        pd = dataclasses.replace(autopilot.pd, kp=kp, kd=kd)
        return dataclasses.replace(run, autopilot=dataclasses.replace(autopilot, pd=pd), metadata=meta)

    def evaluate(self, gains: Sequence[tuple]) -> list[Evaluation]:
        """Each candidate (K_P, K_D[, filter cut-off]), K_D a number or, scheduled, one per
        schedule speed; without a cut-off the scenario's."""
        gains = [(float(g[0]), tuple(float(k) for k in g[1]) if np.ndim(g[1]) else float(g[1]),
                  float(g[2]) if len(g) > 2 else self.filter_cutoff_hz) for g in gains]
        kp = np.array([g[0] for g in gains])
        kd = np.array([g[1] for g in gains])
        zeta = self.min_damping(kp, kd, np.array([g[2] for g in gains]))
        steps, fasts = self.fly(self.step, gains, None), self.fly(self.fast, gains, None)
        self.evaluations += len(gains)
        r = self.req
        out = []
        for i, (p, d, c) in enumerate(gains):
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
            out.append(Evaluation(p, d, c, float(zeta[i]), t90, over, osc, missed, float(cost)))
        return out


def step_trial(signals: Mapping[str, np.ndarray], source: str) -> Trial:
    """A flight (``time``, ``theta``, ``pitch_sp`` on the tick grid) as the trial of its first
    pitch step: from the first set-point change to the next (or the end)."""
    changes = np.flatnonzero(np.diff(signals["pitch_sp"]) != 0)
    if not changes.size:
        raise ConfigError(source, "pilot", "the scenario has no pitch step to judge")
    return Trial(signals, int(changes[0]) + 1, int(changes[1]) + 1 if changes.size > 1 else len(signals["time"]))


def flight_measures(trial: Trial) -> dict[str, float]:
    """What the requirements judge of one flight: the step's 90 % response time [s] and
    overshoot [°], the oscillation 8-12 s into the hold [°] (NaN where the hold is shorter)."""
    long_enough = (trial.k1 - trial.k0) * trial.dt >= LATE_WINDOW_S[1] - 1e-9
    return {"response_time_s": response_time_s(trial), "overshoot_deg": overshoot_deg(trial),
            "oscillation_deg": oscillation(trial, *LATE_WINDOW_S)[0] if long_enough else math.nan}


def tune(requirements: Requirements, seed: int = 0, generations: int = 12, population: int = 8,
         mapper: Mapper | None = None, schedule: bool = False, knots: int = 3) -> TuneResult:
    """The gains that meet ``requirements`` best (module docstring), by differential evolution
    over the gain box (``population`` × D candidates a generation, each generation one
    batch), seeded: the same call gives the same gains, here or through ``mapper``.

    ``schedule``: a K_D schedule for the scheduled_pd controller instead (K_P fixed at the
    scenario's): one K_D per speed of the schedule that controller designs at start-up
    (:func:`flapping_sil.autopilot.schedule.design_kd_schedule`, its ``schedule.speeds``),
    linear between ``knots`` evenly spaced speeds whose K_D are searched in the box's K_D
    range (a search over every speed's K_D on its own left the ones no requirement binds
    at random, a jagged schedule: measured); the start-up design is the one to beat, the
    constant nominal K_D is shown beside it."""
    g = requirements.gains
    if not schedule:
        tuner = Tuner(requirements, mapper)
        nominal = tuner.evaluate([tuner.nominal_gains])[0]
        bounds = [(g.kp_min, g.kp_max), (g.kd_min, g.kd_max)]
        if g.searches_cutoff:
            bounds.append((g.cutoff_min_hz, g.cutoff_max_hz))

        def candidates(x: FloatArray) -> list:
            return list(zip(*x))
        baselines: tuple[tuple[str, Evaluation], ...] = ()
        speeds: tuple[float, ...] = ()
    else:
        probe = Tuner(requirements, mapper)
        kp0, kd0 = probe.nominal_gains
        design = design_kd_schedule(build_runs(probe.step, repeats=1)[0].plant.record, kp0)
        speeds = tuple(float(v) for v in design.speeds)
        if not 2 <= knots <= len(speeds):
            raise ValueError(f"knots must be between 2 and the schedule's {len(speeds)} speeds, got {knots}")
        tuner = Tuner(requirements, mapper, speeds)
        nominal, constant = tuner.evaluate([(kp0, tuple(design.kd)), (kp0, (kd0,) * len(speeds))])
        bounds = [(g.kd_min, g.kd_max)] * knots
        at = np.linspace(speeds[0], speeds[-1], knots)

        def candidates(x: FloatArray) -> list:
            return [(kp0, tuple(float(v) for v in np.interp(speeds, at, column))) for column in x.T]
        baselines = (("constant nominal K_D", constant),)
    best: list[Evaluation] = []

    def cost(x: FloatArray) -> FloatArray:               # x: (D, S), a generation
        evaluated = tuner.evaluate(candidates(x))
        best.extend(evaluated)
        return np.array([e.cost for e in evaluated])

    result = differential_evolution(cost, bounds, seed=seed, maxiter=generations, popsize=population,
                                    vectorized=True, updating="deferred", polish=False, tol=1e-3)
    winner = min(best, key=lambda e: e.cost)
    return TuneResult(nominal, winner, tuner.evaluations, int(result.nit), speeds, baselines)
