"""Robustness of the shipped controller: a Monte-Carlo over faults and parameter uncertainty.

A spec (YAML, ``config/robustness/*.yaml``) names the flight, how many samples, the model's
uncertainty, the faults that may strike, and what counts as success:

```yaml
scenario: step_30_nominal        # its first variant; sample i starts as its repeat i does
samples: 200
seed: 0
parameters:                      # relative 1-sigma of NimbleParams fields (normal, clipped at 3 sigma)
  drag_bx: 0.1
faults:                          # each drawn with its probability; a [lo, hi] key uniform in it
  - {kind: wind, probability: 0.5, start_s: [1.0, 3.0], duration_s: [0.2, 0.8], x: [-1.5, 1.5],
     shape: one_minus_cosine}
success:
  max_tracking_error_deg: 15     # |θ − θ_ref| after the start window, at any time
  max_pitch_deg: 80              # |θ| at any time (tumbling)
  final_error_deg: 3             # mean |θ − θ_ref| over the last final_window_s
  max_altitude_loss_m: 1.0       # below the start (attitude held while falling is no success)
```

Every sample is its own seeded draw (sample i from the i-th child of the seed), so a
sample does not change when ``samples`` does. All samples fly as one batch (or chunks on a
Dask cluster, :mod:`flapping_sil.engine.distributed`). The result: the success rate with
its Wilson 95 % interval, each fault kind's rate when present and absent, the worst
samples with what struck them, each as a scenario file that flies it again (batch or graph).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.engine.batch import RunSpec, simulate
from flapping_sil.engine.distributed import Mapper, simulate_chunked
from flapping_sil.engine.faults import FAULT_KINDS, Fault, parse_faults
from flapping_sil.engine.results import Results
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario
from flapping_sil.models import nimble
from flapping_sil.paths import resolve

__all__ = ["Outcome", "RobustnessResult", "RobustnessSpec", "SuccessSpec", "load_spec", "run_robustness",
           "wilson_interval"]


@dataclass(frozen=True)
class SuccessSpec:
    max_tracking_error_deg: float = param(15.0, unit="deg", lo=0.0, lo_open=True, hi=180.0,
                                          doc="largest |θ − θ_ref| after start_window_s")
    max_pitch_deg: float = param(80.0, unit="deg", lo=0.0, lo_open=True, hi=360.0, doc="largest |θ| (tumbling)")
    final_error_deg: float = param(3.0, unit="deg", lo=0.0, lo_open=True, hi=180.0,
                                   doc="mean |θ − θ_ref| over the last final_window_s")
    max_altitude_loss_m: float = param(1.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
                                       doc="largest drop below the starting altitude (a level attitude while falling is no success)")
    start_window_s: float = param(0.5, unit="s", lo=0.0, hi=60.0, doc="not judged: the start's transient")
    final_window_s: float = param(0.5, unit="s", lo=0.0, lo_open=True, hi=60.0)


@dataclass(frozen=True)
class FaultTemplate:
    kind: str
    probability: float
    keys: Mapping[str, Any]          # value, or (lo, hi) drawn uniformly


@dataclass(frozen=True)
class RobustnessSpec:
    scenario: Scenario
    scenario_file: Path
    samples: int
    seed: int
    parameters: Mapping[str, float]  # field -> relative 1-sigma
    faults: tuple[FaultTemplate, ...]
    success: SuccessSpec
    source: str


def load_spec(path: str | Path) -> RobustnessSpec:
    """A robustness spec (module docstring), every key checked."""
    src = str(path)
    data = load_yaml(path)
    known = {"scenario", "samples", "seed", "parameters", "faults", "success"}
    if set(data) - known:
        raise ConfigError(src, sorted(set(data) - known)[0], f"unknown key (known keys: {', '.join(sorted(known))})")
    name = data.get("scenario")
    if not isinstance(name, str):
        raise ConfigError(src, "scenario", "required: a scenario name (config/scenarios) or path")
    scenario_file = Path(name) if name.endswith((".yaml", ".yml")) else resolve(f"scenarios/{name}.yaml")
    scenario = load_scenario(scenario_file)
    samples, seed = data.get("samples", 100), data.get("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= 100_000:
        raise ConfigError(src, "samples", f"expected an integer in [1, 100000], got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(src, "seed", f"expected a non-negative integer, got {seed!r}")
    parameters = data.get("parameters") or {}
    if not isinstance(parameters, Mapping):
        raise ConfigError(src, "parameters", "a mapping of NimbleParams fields to relative 1-sigma")
    floats = {f.name for f in dataclasses.fields(nimble.NimbleParams) if f.type in ("float", float)}
    for key, std in parameters.items():
        if key not in floats:
            raise ConfigError(src, f"parameters.{key}", f"not a parameter of the model (one of {', '.join(sorted(floats))})")
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not 0.0 <= std <= 1.0:
            raise ConfigError(src, f"parameters.{key}", f"a relative 1-sigma in [0, 1], got {std!r}")
    templates = []
    raw = data.get("faults") or []
    if not isinstance(raw, list):
        raise ConfigError(src, "faults", "a list of fault templates")
    for i, entry in enumerate(raw):
        where = f"faults[{i}]"
        if not isinstance(entry, Mapping) or entry.get("kind") not in FAULT_KINDS:
            raise ConfigError(src, where, f"needs a kind, one of {', '.join(FAULT_KINDS)}")
        keys = {k: v for k, v in entry.items() if k not in ("kind", "probability")}
        probability = entry.get("probability", 1.0)
        if isinstance(probability, bool) or not isinstance(probability, (int, float)) or not 0 <= probability <= 1:
            raise ConfigError(src, f"{where}.probability", f"expected a probability in [0, 1], got {probability!r}")
        for key, value in keys.items():
            if isinstance(value, list) and not (len(value) == 2 and all(isinstance(v, (int, float)) for v in value)
                                                and value[0] <= value[1]):
                raise ConfigError(src, f"{where}.{key}", "a range is [lo, hi] with lo <= hi")
        template = FaultTemplate(entry["kind"], float(probability),
                                 {k: tuple(v) if isinstance(v, list) else v for k, v in keys.items()})
        for corner in (0, 1):          # both ends of every range must make a valid fault
            parse_faults([_draw_keys(template, corner=corner)], src, where)
        templates.append(template)
    success = build(SuccessSpec, data.get("success"), src, "success.")
    return RobustnessSpec(scenario, scenario_file, samples, seed, dict(parameters), tuple(templates), success, src)


def _draw_keys(t: FaultTemplate, rng: np.random.Generator | None = None, corner: int | None = None) -> dict:
    out: dict[str, Any] = {"kind": t.kind}
    for key, value in t.keys.items():
        if isinstance(value, tuple):
            out[key] = float(value[corner]) if corner is not None else float(rng.uniform(value[0], value[1]))
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class Sample:
    index: int
    faults: tuple[Fault, ...]
    parameters: Mapping[str, float]          # the perturbed fields' values


def draw_samples(spec: RobustnessSpec) -> list[Sample]:
    """Every sample's faults and parameters, each from its own child of the seed."""
    base = spec.scenario.plant_params
    out = []
    for i, seq in enumerate(np.random.SeedSequence(spec.seed).spawn(spec.samples)):
        rng = np.random.default_rng(seq)
        params = {k: getattr(base, k) * (1.0 + std * float(np.clip(rng.standard_normal(), -3.0, 3.0)))
                  for k, std in spec.parameters.items()}
        faults = []
        for j, t in enumerate(spec.faults):
            strikes = rng.uniform() < t.probability
            keys = _draw_keys(t, rng)               # drawn either way: the stream does not depend on the outcome
            if strikes:
                keys.setdefault("name", f"{t.kind}_{j}")
                faults.append(keys)
        out.append(Sample(i, parse_faults(faults, spec.source), params))
    return out


@dataclass(frozen=True)
class Outcome:
    sample: Sample
    max_tracking_error_deg: float
    max_pitch_deg: float
    final_error_deg: float
    altitude_loss_m: float
    failures: tuple[str, ...]

    @property
    def success(self) -> bool:
        return not self.failures


@dataclass(frozen=True)
class RobustnessResult:
    spec: RobustnessSpec
    outcomes: tuple[Outcome, ...]
    results: Results
    runs: tuple[RunSpec, ...]

    @property
    def success_rate(self) -> float:
        return sum(o.success for o in self.outcomes) / len(self.outcomes)

    def by_kind(self) -> dict[str, tuple[int, int, int, int]]:
        """Per fault kind: (samples with it, of them successful, samples without, of them successful)."""
        table = {}
        for kind in dict.fromkeys(t.kind for t in self.spec.faults):
            hit = [o for o in self.outcomes if any(f.kind == kind for f in o.sample.faults)]
            miss = [o for o in self.outcomes if o not in hit]
            table[kind] = (len(hit), sum(o.success for o in hit), len(miss), sum(o.success for o in miss))
        return table

    def worst(self, n: int = 5) -> list[Outcome]:
        return sorted(self.outcomes, key=lambda o: (o.success, -o.max_tracking_error_deg))[:n]


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _judge(sample: Sample, signals: Mapping[str, np.ndarray], spec: SuccessSpec) -> Outcome:
    t = signals["time"]
    closed = signals["mode"] == 0.0
    judged = closed & (t >= spec.start_window_s)
    error = np.degrees(np.abs(signals["theta"] - signals["theta_ref"]))
    tracking = float(error[judged].max()) if judged.any() else 0.0
    pitch = float(np.degrees(np.abs(signals["theta"])).max())
    final = error[closed & (t >= t[-1] - spec.final_window_s)]
    final_error = float(final.mean()) if final.size else 0.0
    z = signals["z"]
    loss = float(z[0] - z.min())
    failures = []
    if not math.isfinite(tracking) or tracking > spec.max_tracking_error_deg:
        failures.append(f"tracking error {tracking:.1f}° > {spec.max_tracking_error_deg:g}°")
    if not math.isfinite(pitch) or pitch > spec.max_pitch_deg:
        failures.append(f"pitch {pitch:.1f}° > {spec.max_pitch_deg:g}°")
    if not math.isfinite(final_error) or final_error > spec.final_error_deg:
        failures.append(f"final error {final_error:.2f}° > {spec.final_error_deg:g}°")
    if not math.isfinite(loss) or loss > spec.max_altitude_loss_m:
        failures.append(f"altitude loss {loss:.2f} m > {spec.max_altitude_loss_m:g} m")
    return Outcome(sample, tracking, pitch, final_error, loss, tuple(failures))


def sample_runs(spec: RobustnessSpec, samples: Sequence[Sample]) -> list[RunSpec]:
    """Sample i as repeat i of the scenario's first variant (its start and timing), with its
    parameters and faults."""
    first = dataclasses.replace(spec.scenario, variants=spec.scenario.variants[:1])
    runs = build_runs(first, repeats=spec.samples, seed=spec.seed)
    out = []
    for run, s in zip(runs, samples):
        plant = nimble.NimblePlant(dataclasses.replace(run.plant.record, **s.parameters)) if s.parameters else run.plant
        out.append(dataclasses.replace(run, plant=plant, faults=s.faults,
                                       metadata={**run.metadata, "sample": s.index}))
    return out


def run_robustness(spec: RobustnessSpec, mapper: Mapper | None = None) -> RobustnessResult:
    samples = draw_samples(spec)
    runs = sample_runs(spec, samples)
    scenario = spec.scenario
    results = (simulate(runs, scenario.n_ticks, scenario.settings(), progress=None) if mapper is None
               else simulate_chunked(runs, scenario.n_ticks, scenario.settings(), mapper))
    outcomes = tuple(_judge(s, results.run(i), spec.success) for i, s in enumerate(samples))
    return RobustnessResult(spec, outcomes, results, tuple(runs))


def sample_scenario(spec: RobustnessSpec, sample: Sample) -> dict[str, Any]:
    """The scenario file (as data) that flies ``sample`` again: the spec's scenario with the
    sample's faults and parameters, its repeats such that run ``sample.index`` is the sample."""
    data = load_yaml(spec.scenario_file)
    here = spec.scenario_file.parent
    for section in ("plant", "autopilot"):
        sec = dict(data.get(section) or {})
        if "params" in sec:
            sec["params"] = str(resolve(sec["params"], here))
        data[section] = sec
    data["name"] = f"{data['name']}_sample_{sample.index}"
    data["description"] = f"robustness sample {sample.index} of {spec.source}"
    data["plant"]["overrides"] = {**dict(data["plant"].get("overrides") or {}),
                                  **{k: float(v) for k, v in sample.parameters.items()}}
    data["faults"] = []
    for f in sample.faults:
        entry = {"name": f.name, "kind": f.kind, "start_s": f.start_s, **f.settings()}
        if not math.isinf(f.spec.duration_s):
            entry["duration_s"] = f.spec.duration_s
        data["faults"].append(entry)
    data["repeats"] = {**dict(data.get("repeats") or {}), "count": sample.index + 1, "seed": spec.seed}
    data.pop("variants", None)
    if spec.scenario.variants[0].name != "nominal" or len(spec.scenario.variants) > 1:
        v = spec.scenario.variants[0]
        data["variants"] = [{"name": v.name, "plant": dict(v.plant_overrides), "autopilot": dict(v.autopilot_overrides),
                             "configuration": v.configuration}]
    return data
