"""Scenario files (config/scenarios/*.yaml): what to fly, with which robot and settings.

A scenario names the plant parameter set and battery configuration, the autopilot and
sensor parameter files (each with optional overrides), engine settings, the pilot's
set-point profile, how many repeats with which realistic variation (Kajak et al. 2019
§4.3: every trial repeated ≥ 5 times), and optional named variants (parameter sets).
:func:`build_runs` expands it into one :class:`RunSpec` per variant × repeat.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from flapping_sil.autopilot.paparazzi import AutopilotParams
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.engine.batch import EngineSettings, RunSpec
from flapping_sil.engine.faults import Fault, compile_faults, parse_faults
from flapping_sil.engine.setpoints import Profile, parse_profile
from flapping_sil.models import nimble
from flapping_sil.paths import resolve
from flapping_sil.sensors.imu import ImuParams
from flapping_sil.sensors.mocap import MocapParams

TOP_KEYS = {"name", "description", "duration_s", "plant", "autopilot", "sensors", "engine",
            "pilot", "repeats", "variants", "faults"}


@dataclass(frozen=True)
class RepeatSpec:
    """Realistic trial-to-trial variation (seeded): initial condition and timing."""

    count: int = param(5, lo=1, hi=100000, doc="repeats per variant")
    seed: int = param(1, lo=0, hi=2**63 - 1, doc="base seed of variation and sensor noise")
    initial_pitch_std_deg: float = param(0.5, unit="deg", lo=0.0, hi=45.0)
    initial_rate_std_deg_s: float = param(2.0, unit="deg/s", lo=0.0, hi=500.0)
    initial_speed_std: float = param(0.05, unit="m/s", lo=0.0, hi=5.0, doc="u and w, each")
    setpoint_delay_std_s: float = param(0.02, unit="s", lo=0.0, hi=5.0,
                                        doc="pilot timing: the profile starts this much later/earlier")


@dataclass(frozen=True)
class EngineSpec:
    control_rate_hz: float = param(512.0, unit="Hz", lo=1.0, hi=100000.0)
    substeps: int = param(1, lo=1, hi=1000, doc="RK4 steps per control period")
    command_delay_ticks: int = param(0, lo=0, hi=1, doc="1: command applied one tick late")


@dataclass(frozen=True)
class Variant:
    name: str
    plant_overrides: Mapping[str, Any]
    autopilot_overrides: Mapping[str, Any]
    configuration: str


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    source: str
    plant_params: nimble.NimbleParams       # before the configuration is applied
    configurations: Mapping[str, nimble.MassConfiguration]
    autopilot_data: Mapping[str, Any]       # merged YAML of the autopilot (pre-variant)
    imu: ImuParams
    mocap: MocapParams
    engine: EngineSpec
    profile: Profile                        # segments, or set points from a bag
    repeats: RepeatSpec
    variants: tuple[Variant, ...]
    faults: tuple[Fault, ...] = ()          # injected into every run (flapping_sil.engine.faults)

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration_s * self.engine.control_rate_hz))

    def settings(self, record_every: int = 1) -> EngineSettings:
        return EngineSettings(control_rate_hz=self.engine.control_rate_hz, substeps=self.engine.substeps,
                              command_delay_ticks=self.engine.command_delay_ticks, record_every=record_every)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario and every file it references."""
    path = Path(path)
    src = str(path)
    data = load_yaml(path)
    here = path.parent
    if data.get("robot", "nimble") != "nimble":
        robot = data.get("robot")
        raise ConfigError(src, "robot", f"this is a {robot!r} scenario, not the Nimble's: fly it with flapping-sil "
                                        "simulate or run (they read its robot) or ros2 launch flapping_sil wingbeat.launch.py")
    data.pop("robot", None)
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise ConfigError(src, sorted(unknown)[0], f"unknown key (known keys: {', '.join(sorted(TOP_KEYS))})")
    for key in ("name", "duration_s", "pilot"):
        if key not in data:
            raise ConfigError(src, key, "required key is missing")
    duration = data["duration_s"]
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 < duration <= 3600:
        raise ConfigError(src, "duration_s", f"expected seconds in (0, 3600], got {duration!r}")

    plant_sec = _section(data, "plant", src, {"params", "configuration", "overrides"})
    plant_file = resolve(plant_sec.get("params", "nimble/closed_loop.yaml"), here)
    plant_data = dict(load_yaml(plant_file))
    plant_data.update(_mapping(plant_sec.get("overrides", {}), src, "plant.overrides"))
    plant_params = build(nimble.NimbleParams, plant_data, f"{plant_file} (+ {src} plant.overrides)")
    configurations = nimble.load_configurations(resolve("nimble/configurations.yaml", here))
    configuration = plant_sec.get("configuration", "balanced")
    if configuration not in configurations:
        raise ConfigError(src, "plant.configuration",
                          f"{configuration!r} is not one of {', '.join(configurations)}")

    ap_sec = _section(data, "autopilot", src, {"params", "overrides"})
    ap_file = resolve(ap_sec.get("params", "autopilot/paparazzi_nimble.yaml"), here)
    ap_data = merge(load_yaml(ap_file), _mapping(ap_sec.get("overrides", {}), src, "autopilot.overrides"))
    AutopilotParams.from_mapping(ap_data, f"{ap_file} (+ {src} autopilot.overrides)")

    sensors = _section(data, "sensors", src, {"imu", "mocap"})
    imu = _load_sensor(ImuParams, sensors.get("imu", "sensors/imu_mpu6000.yaml"), here, src, "sensors.imu")
    mocap = _load_sensor(MocapParams, sensors.get("mocap", "sensors/mocap_optitrack.yaml"), here, src,
                         "sensors.mocap")

    engine = build(EngineSpec, data.get("engine"), src, "engine.")
    if abs(imu.sample_rate_hz - engine.control_rate_hz) > 1e-9:
        raise ConfigError(src, "sensors.imu",
                          f"the IMU samples at {imu.sample_rate_hz} Hz but the control loop runs at "
                          f"{engine.control_rate_hz} Hz; the engine samples the IMU once per tick")
    if isinstance(data["pilot"], Mapping) and "from_bag" in data["pilot"]:   # recorded set points
        from flapping_sil.engine.bag_setpoints import parse_bag_pilot

        profile = parse_bag_pilot(data["pilot"], src, here, float(duration), engine.control_rate_hz,
                                  plant_params.freq_max_hz)
    else:
        profile = parse_profile(data["pilot"], src, plant_params.freq_max_hz)
    repeats = build(RepeatSpec, data.get("repeats"), src, "repeats.")

    variants = []
    raw_variants = data.get("variants") or [{"name": "nominal"}]
    if not isinstance(raw_variants, list):
        raise ConfigError(src, "variants", "expected a list of {name, plant, autopilot, configuration}")
    for i, v in enumerate(raw_variants):
        key = f"variants[{i}]"
        v = _mapping(v, src, key)
        extra = set(v) - {"name", "plant", "autopilot", "configuration"}
        if extra or "name" not in v:
            raise ConfigError(src, f"{key}.{sorted(extra)[0]}" if extra else f"{key}.name",
                              "unknown key" if extra else "required key is missing")
        conf = v.get("configuration", configuration)
        if conf not in configurations:
            raise ConfigError(src, f"{key}.configuration", f"{conf!r} is not one of {', '.join(configurations)}")
        variant = Variant(str(v["name"]), _mapping(v.get("plant", {}), src, f"{key}.plant"),
                          _mapping(v.get("autopilot", {}), src, f"{key}.autopilot"), conf)
        # validate now, so a bad variant fails at load time, naming itself
        _variant_plant(plant_params, configurations, variant, src, key)
        AutopilotParams.from_mapping(merge(ap_data, variant.autopilot_overrides), f"{src} {key}.autopilot")
        variants.append(variant)
    names = [v.name for v in variants]
    if len(set(names)) != len(names):
        raise ConfigError(src, "variants", f"variant names must be unique, got {names}")

    faults = parse_faults(data.get("faults"), src)
    try:     # what the robot cannot take (a propulsor it lacks, a wind axis it does not model)
        compile_faults(faults, nimble.NimblePlant(plant_params), 1.0 / engine.control_rate_hz)
    except ConfigError as exc:
        raise ConfigError(src, f"faults ({exc.source}).{exc.key}", exc.problem) from None

    return Scenario(str(data["name"]), str(data.get("description", "")), float(duration), src,
                    plant_params, configurations, ap_data, imu, mocap, engine, profile, repeats,
                    tuple(variants), faults)


def build_runs(scenario: Scenario, repeats: int | None = None, seed: int | None = None) -> list[RunSpec]:
    """One RunSpec per variant × repeat, with seeded initial-condition and timing variation."""
    count = scenario.repeats.count if repeats is None else repeats
    base_seed = scenario.repeats.seed if seed is None else seed
    dt = 1.0 / scenario.engine.control_rate_hz
    events = scenario.profile.events()
    # segments that end early make a run read set points further ahead: sample enough
    extra = sum(end - start for start, end, _ in events)
    t = np.arange(scenario.n_ticks + int(math.ceil(extra / dt)) + 2) * dt
    rep = scenario.repeats
    runs = []
    for vi, variant in enumerate(scenario.variants):
        params = _variant_plant(scenario.plant_params, scenario.configurations, variant, scenario.source,
                                f"variant {variant.name}")
        plant = nimble.NimblePlant(params)
        autopilot = AutopilotParams.from_mapping(merge(scenario.autopilot_data, variant.autopilot_overrides),
                                                 f"{scenario.source} variant {variant.name}")
        f_hover = nimble.hover_frequency(params)
        for ri in range(count):
            seq = np.random.SeedSequence([base_seed, vi, ri])
            variation_seq, noise_seq = seq.spawn(2)
            rng = np.random.default_rng(variation_seq)
            x0 = nimble.hover_state(params)
            x0[nimble.S_THETA] += math.radians(rep.initial_pitch_std_deg) * rng.standard_normal()
            x0[nimble.S_Q] += math.radians(rep.initial_rate_std_deg_s) * rng.standard_normal()
            x0[nimble.S_U] += rep.initial_speed_std * rng.standard_normal()
            x0[nimble.S_W] += rep.initial_speed_std * rng.standard_normal()
            delay = rep.setpoint_delay_std_s * rng.standard_normal()
            setpoints = scenario.profile.sample(t - delay, f_hover)
            runs.append(RunSpec(
                plant=plant, autopilot=autopilot, imu=scenario.imu, mocap=scenario.mocap,
                setpoints=setpoints, initial_state=x0,
                seed=int(noise_seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)),
                metadata={"scenario": scenario.name, "variant": variant.name, "repeat": ri,
                          "setpoint_delay_s": delay},
                events=tuple((start + delay, end + delay, threshold) for start, end, threshold in events),
                faults=scenario.faults,
            ))
    return runs


def merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive dictionary merge (overrides win); inputs are not modified."""
    merged = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def _variant_plant(base: nimble.NimbleParams, configurations, variant: Variant, src: str, key: str):
    data = dataclasses.asdict(base)
    data.update(variant.plant_overrides)
    params = build(nimble.NimbleParams, data, f"{src} {key}.plant")
    return configurations[variant.configuration].apply(params)


def _section(data: Mapping[str, Any], name: str, src: str, keys: set[str]) -> Mapping[str, Any]:
    section = _mapping(data.get(name, {}), src, name)
    extra = set(section) - keys
    if extra:
        raise ConfigError(src, f"{name}.{sorted(extra)[0]}", f"unknown key (known keys: {', '.join(sorted(keys))})")
    return section


def _mapping(value: Any, src: str, key: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(src, key, f"expected a mapping, got {type(value).__name__}")
    return value


def _load_sensor(cls, reference: Any, here: Path, src: str, key: str):
    if isinstance(reference, Mapping):
        return build(cls, reference, src, key + ".")
    path = resolve(str(reference), here)
    return build(cls, load_yaml(path), str(path))
