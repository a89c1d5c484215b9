"""Four-bar scenario files (config/scenarios/fourbar_*.yaml): what a four-bar flight is.

A scenario names ``robot: fourbar``, the plant parameter file, the regulator's design
settings, the perturbation of the hover it starts from (Vejdani et al. §6: nose down and
others, flapping_sil.analysis.fourbar_recovery.PERTURBATIONS), how many wingbeats to
fly, and the IMU (parameter file, samples per wingbeat, seed). :func:`load_fourbar_run`
makes the one run it describes: the limit cycle, the design and the start state — the
same numbers in every process that loads it, so the node graph and the batch loop fly
the same run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flapping_sil.analysis.fourbar_control import Design, RegulatorWeights, design_regulator
from flapping_sil.analysis.fourbar_recovery import PERTURBATIONS, perturbed_start
from flapping_sil.analysis.fourbar_trim import HoverOrbit, TrimError, hover_orbit
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.models import fourbar as fb
from flapping_sil.paths import resolve
from flapping_sil.sensors.imu import ImuParams, load_imu_params

__all__ = ["FourBarRun", "ROBOT", "load_fourbar_run", "scenario_robot"]

ROBOT = "fourbar"
TOP_KEYS = {"name", "description", "robot", "plant", "controller", "perturbation", "wingbeats", "imu"}


@dataclass(frozen=True)
class PerturbationSpec:
    kind: str = param("none", doc="one of PERTURBATIONS, or none (the limit cycle itself)")
    size: float = param(0.0, lo=-1e3, hi=1e3, doc="deg (attitude), deg/s (rates) or m/s (velocities)")

    def validate(self, source: str, prefix: str) -> None:
        if self.kind != "none" and self.kind not in PERTURBATIONS:
            raise ConfigError(source, f"{prefix}kind", f"{self.kind!r} is not none or one of {', '.join(PERTURBATIONS)}")


@dataclass(frozen=True)
class ImuSpec:
    params: str = param("sensors/imu_mpu6000.yaml", doc="IMU parameter file")
    samples_per_piece: int = param(10, lo=1, hi=1000,
                                   doc="IMU samples in each of the wingbeat's six integration pieces")
    seed: int = param(1, lo=0, hi=2**63 - 1, doc="seed of the IMU noise")


@dataclass(frozen=True)
class FourBarRun:
    """One four-bar flight: model, limit cycle, regulator design, start state."""

    name: str
    model: fb.FourBarModel
    orbit: HoverOrbit
    design: Design
    start: np.ndarray
    wingbeats: int
    perturbation: PerturbationSpec
    imu: ImuParams
    imu_samples_per_piece: int
    imu_seed: int


def scenario_robot(path: str | Path) -> str:
    """The ``robot`` a scenario file names (``nimble`` when it names none)."""
    data = load_yaml(path)
    robot = data.get("robot", "nimble")
    if not isinstance(robot, str):
        raise ConfigError(str(path), "robot", f"expected a robot name, got {robot!r}")
    return robot


def _section(data: dict[str, Any], key: str, source: str) -> dict[str, Any]:
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__}")
    return value


def load_fourbar_run(path: str | Path) -> FourBarRun:
    """The run a four-bar scenario file describes (module docstring); ConfigError when the
    file or what it refers to is bad, or no hover limit cycle exists for its parameters."""
    source = str(path)
    data = load_yaml(path)
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], f"unknown key (known keys: {', '.join(sorted(TOP_KEYS))})")
    if data.get("robot") != ROBOT:
        raise ConfigError(source, "robot", f"a four-bar scenario says robot: {ROBOT}, got {data.get('robot')!r}")
    name = data.get("name", Path(path).stem)
    wingbeats = data.get("wingbeats", 40)
    if isinstance(wingbeats, bool) or not isinstance(wingbeats, int) or not 1 <= wingbeats <= 100000:
        raise ConfigError(source, "wingbeats", f"expected a whole number of wingbeats in [1, 100000], got {wingbeats!r}")
    here = Path(path).resolve().parent
    plant = _section(data, "plant", source)
    unknown = set(plant) - {"params"}
    if unknown:
        raise ConfigError(source, f"plant.{sorted(unknown)[0]}", "unknown key (known keys: params)")
    model = fb.load_model(resolve(plant.get("params", "fourbar/fourbar.yaml"), here))
    weights = build(RegulatorWeights, _section(data, "controller", source), source, "controller.")
    perturbation = build(PerturbationSpec, _section(data, "perturbation", source), source, "perturbation.")
    imu_spec = build(ImuSpec, _section(data, "imu", source), source, "imu.")
    imu = load_imu_params(resolve(imu_spec.params, here))
    try:
        orbit = hover_orbit(model)
    except TrimError as exc:
        raise ConfigError(source, "plant.params", str(exc)) from None
    design = design_regulator(model, orbit, weights)
    start = orbit.state.copy() if perturbation.kind == "none" else \
        perturbed_start(orbit, perturbation.kind, perturbation.size)
    return FourBarRun(str(name), model, orbit, design, start, wingbeats, perturbation, imu,
                      imu_spec.samples_per_piece, imu_spec.seed)
