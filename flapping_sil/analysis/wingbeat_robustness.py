"""Robustness of a wingbeat robot's regulator (the four-bar robot, the RoboBee): a seeded
Monte-Carlo over model uncertainty and the start's perturbation, robot-neutral.

A spec (``config/robustness/fourbar_hover.yaml`` is one) names the robot and scenario (its
design is the regulator judged, or a gains file ``tune`` wrote), the samples, the
uncertainty of the robot's parameters, the perturbations a start may meet and what counts
as a recovery:

```yaml
robot: fourbar
scenario: fourbar_perturbation_nose_down
samples: 200
seed: 0
parameters:                  # the robot's parameter fields: a number is a relative 1-sigma,
  inertia_yy: 0.10           # {sigma: S} an absolute one (for a field whose value is 0);
  shoulder_height: {sigma: 0.002}    # normal, clipped at 3 sigma
perturbations:               # each sample starts with one, drawn uniformly, its size uniform in [lo, hi]
  - {kind: nose_down, size: [-30, 30]}
success: {wingbeats: 60, settle_wingbeats: 40, final_attitude_deg: 3, final_position_m: 0.1}
```

Sample i draws from the i-th child of the seed (it does not change when ``samples`` does),
flies with the drawn parameters under the unchanged regulator (the design knows the
nominal model only: this is the model error a real robot brings) in the robot's batch
loop, and is judged by the recovery measures of :mod:`flapping_sil.analysis.wingbeat_tuning`
(no fall, settled by, final errors, commands at a bound). The plant faults of
engine/faults.py (wind, thrust loss, …) are the Nimble's so far: the wingbeat robots'
aerodynamics take still air.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flapping_sil.analysis.perturbations import PERTURBATIONS, perturb
from flapping_sil.analysis.robustness import wilson_interval
from flapping_sil.analysis.wingbeat_tuning import (
    CaseMeasures, Recovery, TunablePlant, Uncertainty, check_uncertainty, draw_parameters, measure_starts,
    parse_uncertainty, recovery_violations, scenario_path,
)
from flapping_sil.config import ConfigError, build, load_yaml

__all__ = ["WingbeatOutcome", "WingbeatRobustness", "WingbeatRobustnessSpec", "load_spec", "remote_samples",
           "run_robustness"]


@dataclass(frozen=True)
class PerturbationRange:
    kind: str
    lo: float
    hi: float


@dataclass(frozen=True)
class WingbeatRobustnessSpec:
    source: str
    robot: str
    scenario: Path
    samples: int
    seed: int
    parameters: tuple[Uncertainty, ...]
    perturbations: tuple[PerturbationRange, ...]
    success: Recovery


def _range(value: Any, source: str, key: str) -> tuple[float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value), float(value)
    if (isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                            for v in value) and value[0] <= value[1]):
        return float(value[0]), float(value[1])
    raise ConfigError(source, key, f"expected a number or [lo, hi] with lo <= hi, got {value!r}")


def load_spec(path: str | Path) -> WingbeatRobustnessSpec:
    """A wingbeat robot's robustness spec (module docstring); ConfigError names what is wrong."""
    source = str(path)
    data = load_yaml(path)
    known = {"robot", "scenario", "samples", "seed", "parameters", "perturbations", "success", "description"}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], f"unknown key (known keys: {', '.join(sorted(known))})")
    scenario = scenario_path(data, path, "judged")
    samples, seed = data.get("samples", 200), data.get("seed", 0)
    for key, value, lo in (("samples", samples, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise ConfigError(source, key, f"expected a whole number of at least {lo}, got {value!r}")
    params = parse_uncertainty(data.get("parameters"), source, "parameters")
    perturbations = []
    for i, item in enumerate(data.get("perturbations") or []):
        if not isinstance(item, dict) or set(item) != {"kind", "size"}:
            raise ConfigError(source, f"perturbations[{i}]", "expected {kind: KIND, size: [lo, hi]}")
        if item["kind"] not in PERTURBATIONS:
            raise ConfigError(source, f"perturbations[{i}].kind", f"{item['kind']!r} is not one of "
                                                                 f"{', '.join(PERTURBATIONS)}")
        perturbations.append(PerturbationRange(item["kind"], *_range(item["size"], source, f"perturbations[{i}].size")))
    success = build(Recovery, data.get("success") or {}, source, "success.")
    return WingbeatRobustnessSpec(source, str(data.get("robot")), scenario, samples, seed, params,
                                  tuple(perturbations), success)


@dataclass(frozen=True)
class WingbeatOutcome:
    index: int
    parameters: dict[str, float]          # the drawn values of the uncertain fields
    perturbation: tuple[str, float]       # (kind, size); ("none", 0) without perturbations
    measures: CaseMeasures
    success: bool
    violations: tuple[str, ...]


@dataclass(frozen=True)
class WingbeatRobustness:
    spec: WingbeatRobustnessSpec
    outcomes: tuple[WingbeatOutcome, ...]

    @property
    def successes(self) -> int:
        return sum(o.success for o in self.outcomes)

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, len(self.outcomes))

    def shift(self, base: Any) -> dict[str, tuple[float, float]]:
        """Each uncertain field's mean relative deviation (or absolute, for a field of value
        0) among the successes and the failures: what the failures share."""
        out = {}
        for u in self.spec.parameters:
            nominal = getattr(base, u.field)

            def mean(group: list[WingbeatOutcome]) -> float:
                if not group:
                    return math.nan
                values = np.array([o.parameters[u.field] for o in group])
                return float(np.mean(values / nominal - 1.0) if nominal else np.mean(values))

            out[u.field] = (mean([o for o in self.outcomes if o.success]),
                            mean([o for o in self.outcomes if not o.success]))
        return out

    def worst(self, n: int) -> list[WingbeatOutcome]:
        def badness(o: WingbeatOutcome) -> tuple:
            m = o.measures
            return (m.fell, m.settled_wingbeat is None, m.final_attitude_deg, m.saturated_wingbeats)

        return sorted((o for o in self.outcomes if not o.success), key=badness, reverse=True)[:n]


def _sample(spec: WingbeatRobustnessSpec, plant: TunablePlant, gains: Any, index: int,
            seed: np.random.SeedSequence) -> WingbeatOutcome:
    rng = np.random.default_rng(seed)
    base = plant.base_params
    drawn = draw_parameters(base, spec.parameters, rng)
    if spec.perturbations:
        p = spec.perturbations[int(rng.integers(len(spec.perturbations)))]
        kind, size = p.kind, float(rng.uniform(p.lo, p.hi))
        start = perturb(plant.nominal, plant.body_index, kind, size)
    else:
        kind, size, start = "none", 0.0, plant.nominal.copy()
    m = measure_starts(plant, gains, start[None, :], [f"{kind} {size:.3g}"], spec.success,
                       dataclasses.replace(base, **drawn))[0]
    violations = tuple(what for what, _ in recovery_violations(m, spec.success))
    return WingbeatOutcome(index, drawn, (kind, size), m, not violations, violations)


def run_robustness(spec: WingbeatRobustnessSpec, plant: TunablePlant, gains: Any = None, mapper=None,
                   remote: tuple[str, str | None] | None = None) -> WingbeatRobustness:
    """Every sample drawn, flown and judged (module docstring); ``gains``: the regulator
    judged (None: the scenario's own design). ``mapper`` with ``remote`` (the spec's path,
    the gains file or None) flies chunks of samples on its workers, each loading the plant
    once: the same outcomes."""
    check_uncertainty(spec.parameters, plant.base_params, plant.robot, spec.source, "parameters")
    if mapper is not None and remote is not None:
        chunks = [c for c in np.array_split(np.arange(spec.samples), 2 * getattr(mapper, "workers", 1)) if c.size]
        parts = mapper(remote_samples, [(*remote, int(c[0]), int(c[-1]) + 1, spec.samples) for c in chunks])
        return WingbeatRobustness(spec, tuple(o for part in parts for o in part))
    if gains is None:
        gains, _ = plant.design(plant.shipped_scales)
    children = np.random.SeedSequence(spec.seed).spawn(spec.samples)
    return WingbeatRobustness(spec, tuple(_sample(spec, plant, gains, i, c) for i, c in enumerate(children)))


_LOADED: dict[tuple[str, str | None], tuple[WingbeatRobustnessSpec, TunablePlant, Any]] = {}


def remote_samples(spec_path: str, gains_file: str | None, first: int, end: int, samples: int
                   ) -> list[WingbeatOutcome]:
    """Samples ``first`` … ``end`` − 1 of a spec of ``samples`` samples, on a worker."""
    key = (spec_path, gains_file)
    if key not in _LOADED:
        from flapping_sil.engine.wingbeat_run import load_tunable_plant

        spec = load_spec(spec_path)
        plant = load_tunable_plant(spec.scenario)
        _LOADED[key] = (spec, plant, plant.load_gains(gains_file) if gains_file else plant.design(plant.shipped_scales)[0])
    spec, plant, gains = _LOADED[key]
    spec = dataclasses.replace(spec, samples=samples)
    children = np.random.SeedSequence(spec.seed).spawn(samples)
    return [_sample(spec, plant, gains, i, children[i]) for i in range(first, end)]
