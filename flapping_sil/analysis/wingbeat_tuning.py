"""Tuning a wingbeat-resolved robot's once-per-wingbeat regulator against written
requirements (the four-bar robot, the RoboBee), robot-neutral.

Both robots' regulators are discrete LQR designs on their linearised wingbeat maps with
Bryson's-rule weights on four state groups (position, attitude, velocity, rate:
analysis/fourbar_control.py, Vejdani et al. §5.2 Eq. 5; analysis/robobee_control.py,
Clawson et al. 2020 §V). A candidate is a log10 scale of each group's weight; the robot
(:class:`TunablePlant`, given by its module in flapping_sil/robots/) designs it and flies
it in its batch loop. It is judged by requirements the user writes (:class:`Requirements`):

- **linear**: the largest closed-loop |λ| of the wingbeat map at most ``max_spectral_radius``
  (the decay per wingbeat; Eq. 5's objective);
- **recovery**, in the nonlinear closed loop from each perturbed start of ``cases``
  (analysis/perturbations.py): it must not fall (every state finite, the attitude never
  more than 90° off), must settle by ``settle_wingbeats`` (the wingbeat after which the
  command stays within ``settle_fraction`` of its largest deviation from the trim,
  Vejdani et al. §6's "time intervals approach their nominal values"), end within
  ``final_attitude_deg`` and ``final_position_m`` of the set point's orbit, and hold a
  command bound in at most ``max_saturated_wingbeats`` wingbeats.

The cost is Eq. (5)'s max |λ| when every requirement is met, else 1 more per unit of the
violations, each relative to its limit: a feasible candidate always beats an infeasible
one. The search is scipy's differential evolution over ±``decades`` per group. Eq. (5)
alone (the same box, no nonlinear requirement) is reported beside it: for the four-bar
robot the linear optimum is a design the robot does not survive (docs/fourbar.md §7).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, minimize

from flapping_sil.analysis.perturbations import PerturbationSpec, perturb
from flapping_sil.config import ConfigError, build, load_yaml, param

__all__ = ["CaseMeasures", "DesignFailed", "Evaluation", "GROUPS", "Recovery", "Requirements", "Search", "TunablePlant",
           "WingbeatTuneResult", "evaluate", "evaluate_remote", "linear_optimum", "load_requirements", "measure_cases",
           "measure_starts", "recovery_violations", "robust_models", "tune_wingbeat", "Uncertainty", "Robust",
           "check_uncertainty", "describe_uncertainty", "draw_parameters", "parse_uncertainty", "scenario_path"]

FloatArray = NDArray[np.float64]
#: The state groups whose Bryson weights a candidate scales (both robots' designs).
GROUPS = ("position", "attitude", "velocity", "rate")
#: An attitude further off than this at any section: the robot fell [rad].
FALLEN_RAD = math.pi / 2
#: A command deviation below this (the robot's own measure: a share of the period or of
#: the input's range) is settled whatever its peak: a hover's rounding drift is no recovery.
SETTLE_FLOOR = 1e-4


class DesignFailed(Exception):
    """The robot's design gave no stabilising regulator for these weights."""


class TunablePlant(Protocol):
    """What a wingbeat robot gives ``tune`` (its module's ``tunable_plant(scenario)``)."""

    robot: str
    scenario: str
    body_index: int
    nominal: FloatArray               # the set point's state at a section: what cases perturb
    start: FloatArray                 # the scenario's own start (its perturbation applied)
    wingbeats: int                    # the scenario's
    shipped_scales: FloatArray        # the log10 group scales of the scenario's own design
    base_params: Any                  # the scenario's parameter record

    def design(self, log_scales: FloatArray) -> tuple[Any, float]:
        """(gains, max closed-loop |λ|) for the scaled weights; DesignFailed if none."""

    def fly(self, gains: Any, starts: FloatArray, wingbeats: int, params: Any = None) -> tuple[FloatArray, FloatArray]:
        """(sections (runs, wingbeats + 1, n_state), commands (runs, wingbeats, n_input))
        of the batch loop from each start; ``params``: the robot's parameter record to fly
        (None: the scenario's; the design stays the scenario's)."""

    def load_gains(self, path: str | Path) -> Any:
        """A gains file (tune's) of this robot's regulator."""

    def errors(self, gains: Any, sections: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(attitude [rad], position [m]) off the set point's orbit at every section."""

    def command_deviation(self, gains: Any, commands: FloatArray) -> FloatArray:
        """Each wingbeat's command deviation from the trim (runs, wingbeats), the robot's
        own measure (what settling is judged on)."""


@dataclass(frozen=True)
class Recovery:
    wingbeats: int = param(60, lo=2, hi=10000, doc="wingbeats flown from each perturbed start")
    settle_wingbeats: int = param(30, lo=1, hi=10000, doc="settled by this wingbeat")
    settle_fraction: float = param(0.05, lo=0.0, lo_open=True, hi=1.0,
                                   doc="settled: the command within this share of its largest deviation")
    final_attitude_deg: float = param(1.0, unit="deg", lo=0.0, lo_open=True, hi=90.0,
                                      doc="attitude error at the last section at most")
    final_position_m: float = param(0.05, unit="m", lo=0.0, lo_open=True, hi=100.0,
                                    doc="position error at the last section at most")
    max_saturated_wingbeats: int = param(0, lo=0, hi=10000, doc="wingbeats with a command at its bound, at most")


@dataclass(frozen=True)
class Search:
    decades: float = param(2.0, lo=0.0, lo_open=True, hi=4.0, doc="each group's weight scaled within ±decades")


@dataclass(frozen=True)
class Uncertainty:
    """One uncertain parameter of the robot's record: a 1-sigma, relative or absolute."""

    field: str
    sigma: float
    relative: bool


def parse_uncertainty(data: Any, source: str, key: str) -> tuple[Uncertainty, ...]:
    """``{field: relative sigma, field: {sigma: absolute}, ...}``."""
    if data is None:
        return ()
    if not isinstance(data, dict):
        raise ConfigError(source, key, f"expected a mapping of parameter: 1-sigma, got {data!r}")
    out = []
    for name, value in data.items():
        sigma, relative = (value["sigma"], False) if isinstance(value, dict) and set(value) == {"sigma"} else (value, True)
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not sigma >= 0.0:
            raise ConfigError(source, f"{key}.{name}", f"expected a 1-sigma >= 0 (relative) or {{sigma: S}} "
                                                       f"(absolute), got {value!r}")
        out.append(Uncertainty(str(name), float(sigma), relative))
    return tuple(out)


def check_uncertainty(uncertainty: Sequence[Uncertainty], base: Any, robot: str, source: str, key: str) -> None:
    """ConfigError for a field the record has no float of, or a relative sigma on a value of 0."""
    for u in uncertainty:
        value = getattr(base, u.field, None)
        if not isinstance(value, float):
            raise ConfigError(source, f"{key}.{u.field}", f"not a float parameter of the {robot}")
        if u.relative and value == 0.0 and u.sigma > 0.0:
            raise ConfigError(source, f"{key}.{u.field}", "its value is 0: give an absolute {sigma: S}")


def describe_uncertainty(uncertainty: Sequence[Uncertainty]) -> str:
    """``inertia_yy ±10%, shoulder_height ±0.002``: for reports."""
    return ", ".join(f"{u.field} ±{u.sigma:.0%}" if u.relative else f"{u.field} ±{u.sigma:g}"
                     for u in uncertainty) or "none"


def draw_parameters(base: Any, uncertainty: Sequence[Uncertainty], rng: np.random.Generator) -> dict[str, float]:
    """One draw of the uncertain fields: normal, clipped at 3 sigma."""
    drawn = {}
    for u in uncertainty:
        nominal = getattr(base, u.field)
        z = float(np.clip(rng.standard_normal(), -3.0, 3.0))
        drawn[u.field] = nominal * (1.0 + u.sigma * z) if u.relative else nominal + u.sigma * z
    return drawn


@dataclass(frozen=True)
class Robust:
    samples: int = param(0, lo=0, hi=100, doc="drawn models every candidate must also recover under (0: none)")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="seed of the draws (the same models for every candidate)")


@dataclass(frozen=True)
class Requirements:
    source: str
    robot: str
    scenario: Path
    max_spectral_radius: float
    recovery: Recovery
    cases: tuple[PerturbationSpec, ...]
    search: Search = field(default_factory=Search)
    uncertainty: tuple[Uncertainty, ...] = ()
    robust: Robust = field(default_factory=Robust)


def scenario_path(data: dict, path: str | Path, what: str) -> Path:
    """The ``scenario`` a tuning or robustness file names: a file (relative to it) or a shipped name."""
    from flapping_sil.paths import resolve

    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise ConfigError(str(path), "scenario", f"name the scenario whose regulator is {what} (a file or a shipped "
                                                 "name)")
    return (resolve(scenario, Path(path).resolve().parent) if scenario.endswith((".yaml", ".yml"))
            else resolve(f"scenarios/{scenario}.yaml"))


def load_requirements(path: str | Path) -> Requirements:
    """A wingbeat robot's tuning requirements (config/tuning/fourbar_lqr.yaml is one)."""
    source = str(path)
    data = load_yaml(path)
    known = {"robot", "scenario", "max_spectral_radius", "recovery", "cases", "search", "uncertainty", "robust",
             "description"}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], f"unknown key (known keys: {', '.join(sorted(known))})")
    robot = data.get("robot")
    scenario = scenario_path(data, path, "tuned")
    rho = data.get("max_spectral_radius", 0.95)
    if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not 0.0 < rho < 1.0:
        raise ConfigError(source, "max_spectral_radius", f"expected a number in (0, 1), got {rho!r}")
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases:
        raise ConfigError(source, "cases", "expected a list of perturbations ({kind: nose_down, size: 30}, ...)")
    specs = tuple(build(PerturbationSpec, c, source, f"cases[{i}].") for i, c in enumerate(cases))
    if any(s.kind == "none" for s in specs):
        raise ConfigError(source, "cases", "every case is a perturbation (kind none recovers from nothing)")
    recovery = build(Recovery, data.get("recovery") or {}, source, "recovery.")
    if recovery.settle_wingbeats > recovery.wingbeats:
        raise ConfigError(source, "recovery.settle_wingbeats", "must not exceed recovery.wingbeats")
    uncertainty = parse_uncertainty(data.get("uncertainty"), source, "uncertainty")
    robust = build(Robust, data.get("robust") or {}, source, "robust.")
    if robust.samples and not uncertainty:
        raise ConfigError(source, "robust.samples", "draws models from the uncertainty: give uncertainty too")
    return Requirements(source, str(robot), scenario, float(rho), recovery, specs,
                        build(Search, data.get("search") or {}, source, "search."), uncertainty, robust)


@dataclass(frozen=True)
class CaseMeasures:
    case: str
    fell: bool
    settled_wingbeat: int | None          # None: not settled within the flight
    final_attitude_deg: float
    final_position_m: float
    saturated_wingbeats: int


@dataclass(frozen=True)
class Evaluation:
    log_scales: FloatArray
    spectral_radius: float                # nan: no design
    cases: tuple[CaseMeasures, ...]
    violations: tuple[str, ...]
    cost: float

    @property
    def meets(self) -> bool:
        return not self.violations


def _case_name(c: PerturbationSpec) -> str:
    return f"{c.kind} {c.size:g}"


def _settled(deviation: FloatArray, fraction: float) -> int | None:
    peak = float(np.max(deviation)) if deviation.size else 0.0
    if not math.isfinite(peak):
        return None
    above = np.nonzero(deviation > max(fraction * peak, SETTLE_FLOOR))[0]
    if above.size == 0:                   # the command never moved more than the floor
        return 0
    last = int(above[-1]) + 1
    return last if last < deviation.size else None


def _case_starts(plant: TunablePlant, req: Requirements) -> FloatArray:
    return np.array([perturb(plant.nominal, plant.body_index, c.kind, c.size) for c in req.cases])


def measure_cases(plant: TunablePlant, gains: Any, req: Requirements) -> tuple[CaseMeasures, ...]:
    """Fly every case in one batch from the set point's perturbed orbit; its measures."""
    return measure_starts(plant, gains, _case_starts(plant, req), [_case_name(c) for c in req.cases], req.recovery)


def robust_models(plant: TunablePlant, req: Requirements) -> list[Any]:
    """The ``robust.samples`` parameter records every candidate must also recover under,
    drawn from ``uncertainty`` (the same for every candidate: the search stays deterministic)."""
    check_uncertainty(req.uncertainty, plant.base_params, plant.robot, req.source, "uncertainty")
    rng = np.random.default_rng(req.robust.seed)
    return [dataclasses.replace(plant.base_params, **draw_parameters(plant.base_params, req.uncertainty, rng))
            for _ in range(req.robust.samples)]


def measure_starts(plant: TunablePlant, gains: Any, starts: FloatArray, names: Sequence[str], recovery: Recovery,
                   params: Any = None) -> tuple[CaseMeasures, ...]:
    """Fly from each start in one batch (with the robot's parameter record ``params``, None:
    the scenario's) and measure each recovery. With the design's own model the command
    settles on the trim u*; with other values (a model error) on the trim that error leaves
    it, so settling is then judged against the last wingbeat's command."""
    sections, commands = plant.fly(gains, starts, recovery.wingbeats, params)
    attitude, position = plant.errors(gains, sections)
    settled_on = commands if params is None else commands - commands[:, -1:] + np.asarray(gains.u_star)
    deviation = plant.command_deviation(gains, settled_on)
    low, high = np.asarray(gains.u_min), np.asarray(gains.u_max)
    out = []
    for i, name in enumerate(names):
        finite = bool(np.all(np.isfinite(sections[i])))
        fell = not finite or bool(np.any(~(attitude[i] <= FALLEN_RAD)))
        at_bound = (commands[i] <= low * (1 + 1e-12)) | (commands[i] >= high * (1 - 1e-12))
        settled = None if fell else _settled(deviation[i], recovery.settle_fraction)
        out.append(CaseMeasures(name, fell, settled,
                                math.degrees(float(attitude[i, -1])) if finite else math.inf,
                                float(position[i, -1]) if finite else math.inf,
                                int(np.count_nonzero(np.any(at_bound, axis=1)))))
    return tuple(out)


def _excess(value: float, limit: float) -> float:
    return min(10.0, (value - limit) / limit) if value > limit else 0.0


def recovery_violations(m: CaseMeasures, r: Recovery) -> list[tuple[str, float]]:
    """What a recovery breaks of ``r``: (what, its excess over the limit, relative; a fall 10)."""
    if m.fell:
        return [("falls", 10.0)]
    out = []
    settled = r.wingbeats + 1 if m.settled_wingbeat is None else m.settled_wingbeat
    if settled > r.settle_wingbeats:
        out.append(("not settled" if m.settled_wingbeat is None
                    else f"settled after {settled} wingbeats > {r.settle_wingbeats}", _excess(settled, r.settle_wingbeats)))
    if m.final_attitude_deg > r.final_attitude_deg:
        out.append((f"final attitude error {m.final_attitude_deg:.3f}° > {r.final_attitude_deg:g}°",
                    _excess(m.final_attitude_deg, r.final_attitude_deg)))
    if m.final_position_m > r.final_position_m:
        out.append((f"final position error {m.final_position_m:.4f} m > {r.final_position_m:g} m",
                    _excess(m.final_position_m, r.final_position_m)))
    if m.saturated_wingbeats > r.max_saturated_wingbeats:
        out.append((f"a command at its bound in {m.saturated_wingbeats} wingbeats > {r.max_saturated_wingbeats}",
                    min(10.0, (m.saturated_wingbeats - r.max_saturated_wingbeats) / (r.max_saturated_wingbeats + 1))))
    return out


def evaluate(plant: TunablePlant, req: Requirements, log_scales: FloatArray) -> Evaluation:
    """One candidate designed, flown from every case and judged (module docstring)."""
    z = np.asarray(log_scales, dtype=float)
    try:
        gains, rho = plant.design(z)
    except DesignFailed as exc:
        return Evaluation(z, math.nan, (), (f"no design: {exc}",), 20.0)
    cases = measure_cases(plant, gains, req)
    violations, excess = [], 0.0
    if rho > req.max_spectral_radius:
        violations.append(f"spectral radius {rho:.4f} > {req.max_spectral_radius:g}")
        excess += _excess(rho, req.max_spectral_radius)
    for m in cases:
        for what, over in recovery_violations(m, req.recovery):
            violations.append(f"{m.case}: {what}")
            excess += over
    if req.robust.samples:
        starts = _case_starts(plant, req)
        for k, params in enumerate(robust_models(plant, req)):
            for m in measure_starts(plant, gains, starts, [_case_name(c) for c in req.cases], req.recovery, params):
                for what, over in recovery_violations(m, req.recovery):
                    violations.append(f"model {k + 1}: {m.case}: {what}")
                    excess += over
    cost = rho if not violations else 1.0 + excess
    return Evaluation(z, rho, cases, tuple(violations), cost)


def linear_optimum(plant: TunablePlant, decades: float) -> FloatArray:
    """Eq. (5) alone: the group scales within ±``decades`` that minimise max |λ| (Nelder-Mead
    from Bryson's weights, as the four-bar design searches), no nonlinear requirement."""
    def radius(z: FloatArray) -> float:
        try:
            return plant.design(np.clip(z, -decades, decades))[1]
        except DesignFailed:
            return 10.0

    start = np.zeros(len(GROUPS))
    found = minimize(radius, start, method="Nelder-Mead",
                     options={"maxiter": 2000, "xatol": 1e-4, "fatol": 1e-7,
                              "initial_simplex": np.vstack([start, start + 0.5 * decades * np.eye(len(GROUPS))])})
    z = np.clip(found.x, -decades, decades)
    return z if radius(z) <= radius(start) else start


@dataclass(frozen=True)
class WingbeatTuneResult:
    requirements: Requirements
    shipped: Evaluation            # the scenario's own design
    linear: Evaluation             # Eq. (5) alone over the same box
    best: Evaluation
    evaluations: int
    generations: int


def tune_wingbeat(plant: TunablePlant, req: Requirements, seed: int = 1, generations: int = 12,
                  population: int = 6, mapper=None, remote: tuple | None = None) -> WingbeatTuneResult:
    """Differential evolution over the group scales (module docstring). ``mapper`` (with
    ``remote``, the picklable (requirements path) its workers load the plant from) evaluates
    each generation's candidates elsewhere; without it, here, one after another (each
    candidate's cases fly in parallel over the cores)."""
    d = req.search.decades
    robust_models(plant, req)                 # a bad uncertainty is refused before the search
    seen: list[Evaluation] = []

    def generation(zs: FloatArray) -> FloatArray:
        candidates = [np.array(z, dtype=float) for z in np.atleast_2d(zs.T)]
        if mapper is not None and remote is not None:
            found = mapper(evaluate_remote, [(*remote, z) for z in candidates])
        else:
            found = [evaluate(plant, req, z) for z in candidates]
        seen.extend(found)
        return np.array([e.cost for e in found])

    result = differential_evolution(generation, [(-d, d)] * len(GROUPS), seed=seed, maxiter=generations,
                                    popsize=population, tol=0.0, atol=0.0, polish=False, vectorized=True,
                                    updating="deferred", init="sobol",
                                    x0=np.clip(plant.shipped_scales, -d, d))
    best = min(seen, key=lambda e: e.cost)
    return WingbeatTuneResult(req, evaluate(plant, req, plant.shipped_scales),
                              evaluate(plant, req, linear_optimum(plant, d)),
                              best, len(seen), int(result.nit))


def evaluate_remote(requirements: str, z: FloatArray) -> Evaluation:
    """:func:`evaluate` on a worker: the plant loaded from the requirements once per process."""
    req, plant = _loaded(requirements)
    return evaluate(plant, req, z)


_LOADED: dict[str, tuple[Requirements, TunablePlant]] = {}


def _loaded(requirements: str) -> tuple[Requirements, TunablePlant]:
    if requirements not in _LOADED:
        from flapping_sil.engine.wingbeat_run import load_tunable_plant

        req = load_requirements(requirements)
        _LOADED[requirements] = (req, load_tunable_plant(req.scenario))
    return _LOADED[requirements]
