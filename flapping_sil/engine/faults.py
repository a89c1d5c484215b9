"""Faults injected into a run: when they act and what they do, robot-neutral.

A scenario's ``faults:`` list (or a Monte-Carlo draw, flapping_sil.analysis.robustness)
names each fault's kind, ``start_s`` and ``duration_s`` (absent: to the end of the run):

| kind | keys | effect |
|---|---|---|
| ``wind`` | ``x``, ``y``, ``z`` [m/s, world ENU], ``shape`` ``step`` or ``one_minus_cosine`` | the air moves (a steady wind, or a discrete gust rising and falling over the window); the aerodynamics see the air-relative velocity |
| ``thrust_loss`` | ``fraction`` (0, 1], ``propulsor`` (a name of the plant's, or ``all``) | that propulsor's thrust × (1 − fraction) (the Nimble: a wing pair, left or right) |
| ``actuator_slow`` | ``factor`` (0, 1] | the attitude actuator's bandwidth × factor (the Nimble's dihedral servo ω_n) |
| ``actuator_stuck`` | — | the attitude actuator holds its position |
| ``com_shift`` | ``forward_m``, ``down_m`` | the CoM moves (the Nimble: as a battery configuration, §4.4) |
| ``imu_bias`` | ``gyro_x/y/z`` [rad/s], ``accel_x/y/z`` [m/s²] | added to every IMU sample |
| ``imu_dropout`` | — | no new IMU sample: the last delivered one is delivered again |
| ``mocap_dropout`` | — | the mocap's exposures are lost |
| ``mocap_latency`` | ``extra_s`` | exposures arrive ``extra_s`` later; in order (a late sample holds back the ones behind it, as a queue does) |

Plant and IMU faults act on ticks: from the first tick at or after ``start_s`` to the
first at or after its end (:func:`flapping_sil.engine.batch.tick_at`); the wind is held over
a tick. Mocap faults act on exposures whose exposure time is in [start, end). Plant
faults become a few parameter vectors, each from a tick on (the robot's
``Plant.fault_params``), the wind a table evaluated per tick, the sensor faults tables the
sensor kernels read (:mod:`flapping_sil.sensors.imu`, :mod:`flapping_sil.sensors.mocap`):
the batch engine and the plant and mocap nodes (engine/lockstep.py) read the same tables
with the same kernels, so a faulty run is the same run in both.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import ConfigError, build, param
from flapping_sil.models.plant import Plant, PlantFaultEffects
from flapping_sil.sensors.imu import IMU_FAULT_BIAS, IMU_FAULT_DROPOUT, IMU_FAULT_WIDTH
from flapping_sil.sensors.mocap import MOCAP_FAULT_DROPOUT, MOCAP_FAULT_LATENCY, MOCAP_FAULT_WIDTH

__all__ = ["FAULT_KINDS", "CompiledFaults", "Fault", "FaultTransition", "compile_faults", "describe", "mocap_table", "parse_faults",
           "plant_row_at", "timeline", "wind_at"]

WIND_STEP, WIND_ONE_MINUS_COSINE = 0, 1
# wind table columns
W_START, W_END, W_X, W_Y, W_Z, W_SHAPE = range(6)


@dataclass(frozen=True)
class _Window:
    start_s: float = param(0.0, unit="s", lo=0.0, doc="when the fault starts (run time)")
    duration_s: float = param(math.inf, unit="s", lo=0.0, lo_open=True, doc="how long it lasts (absent: to the end)")


@dataclass(frozen=True)
class Wind(_Window):
    x: float = param(0.0, unit="m/s", lo=-20.0, hi=20.0, doc="wind towards world east (+x)")
    y: float = param(0.0, unit="m/s", lo=-20.0, hi=20.0, doc="wind towards world north (+y)")
    z: float = param(0.0, unit="m/s", lo=-20.0, hi=20.0, doc="wind upwards (+z)")
    shape: str = param("step", choices=("step", "one_minus_cosine"),
                       doc="step: constant over the window; one_minus_cosine: a gust from 0 to the peak and back")


@dataclass(frozen=True)
class ThrustLoss(_Window):
    fraction: float = param(0.5, lo=0.0, lo_open=True, hi=1.0, doc="thrust lost (1: none left)")
    propulsor: str = param("all", doc="which propulsor (the plant's names) or all")


@dataclass(frozen=True)
class ActuatorSlow(_Window):
    factor: float = param(0.5, lo=0.0, lo_open=True, hi=1.0, doc="bandwidth kept")


@dataclass(frozen=True)
class ActuatorStuck(_Window):
    pass


@dataclass(frozen=True)
class ComShift(_Window):
    forward_m: float = param(0.0, unit="m", lo=-0.05, hi=0.05, doc="CoM shift towards the nose")
    down_m: float = param(0.0, unit="m", lo=-0.05, hi=0.05, doc="CoM shift downwards")


@dataclass(frozen=True)
class ImuBias(_Window):
    gyro_x: float = param(0.0, unit="rad/s", lo=-10.0, hi=10.0)
    gyro_y: float = param(0.0, unit="rad/s", lo=-10.0, hi=10.0)
    gyro_z: float = param(0.0, unit="rad/s", lo=-10.0, hi=10.0)
    accel_x: float = param(0.0, unit="m/s^2", lo=-100.0, hi=100.0)
    accel_y: float = param(0.0, unit="m/s^2", lo=-100.0, hi=100.0)
    accel_z: float = param(0.0, unit="m/s^2", lo=-100.0, hi=100.0)


@dataclass(frozen=True)
class ImuDropout(_Window):
    pass


@dataclass(frozen=True)
class MocapDropout(_Window):
    pass


@dataclass(frozen=True)
class MocapLatency(_Window):
    extra_s: float = param(0.05, unit="s", lo=0.0, lo_open=True, hi=10.0, doc="added latency")


FAULT_KINDS: dict[str, type] = {
    "wind": Wind, "thrust_loss": ThrustLoss, "actuator_slow": ActuatorSlow, "actuator_stuck": ActuatorStuck,
    "com_shift": ComShift, "imu_bias": ImuBias, "imu_dropout": ImuDropout, "mocap_dropout": MocapDropout,
    "mocap_latency": MocapLatency,
}
PLANT_KINDS = ("thrust_loss", "actuator_slow", "actuator_stuck", "com_shift")


@dataclass(frozen=True)
class Fault:
    """One fault: its kind, a name for reports and the timeline, and its settings."""

    kind: str
    name: str
    spec: Any                       # the kind's record (Wind, ThrustLoss, ...)

    @property
    def start_s(self) -> float:
        return self.spec.start_s

    @property
    def end_s(self) -> float:
        return self.spec.start_s + self.spec.duration_s

    def settings(self) -> dict[str, Any]:
        """The kind's own keys (no timing), for the timeline."""
        return {k: v for k, v in asdict(self.spec).items() if k not in ("start_s", "duration_s")}


def parse_faults(data: Any, source: str, key: str = "faults") -> tuple[Fault, ...]:
    """A scenario's ``faults:`` list (module docstring); each entry a mapping with
    ``kind`` and optionally ``name`` (default: kind and position)."""
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ConfigError(source, key, "must be a list of faults, each a mapping with a kind")
    out = []
    for i, entry in enumerate(data):
        where = f"{key}[{i}]"
        if not isinstance(entry, Mapping) or "kind" not in entry:
            raise ConfigError(source, where, f"needs a kind, one of {', '.join(FAULT_KINDS)}")
        entry = dict(entry)
        kind = entry.pop("kind")
        if kind not in FAULT_KINDS:
            raise ConfigError(source, f"{where}.kind", f"{kind!r} is not one of {', '.join(FAULT_KINDS)}")
        name = entry.pop("name", f"{kind}_{i}")
        if not isinstance(name, str) or not name:
            raise ConfigError(source, f"{where}.name", "must be a non-empty string")
        out.append(Fault(kind, name, build(FAULT_KINDS[kind], entry, source, f"{where}.")))
    names = [f.name for f in out]
    if len(set(names)) != len(names):
        raise ConfigError(source, key, "two faults have the same name")
    return tuple(out)


@dataclass(frozen=True)
class CompiledFaults:
    """One run's faults as the kernels read them (module docstring)."""

    plant_ticks: np.ndarray          # (S,) int64: segment i's parameter vector from this tick on
    plant_rows: np.ndarray           # (S, n_params)
    wind: np.ndarray                 # (W, 6): start tick, end tick, x, y, z, shape
    wind_columns: np.ndarray         # (3,) int64: where x, y, z go in the parameter vector (-1: not modelled)
    imu: np.ndarray                  # (I, IMU_FAULT_WIDTH): sensors.imu.imu_apply_faults
    mocap: np.ndarray                # (M, MOCAP_FAULT_WIDTH): sensors.mocap.mocap_fault_effect


def _tick(t: float, dt: float) -> float:
    """tick_at as a float (inf stays inf)."""
    return math.inf if math.isinf(t) else float(max(0, math.ceil(t / dt - 1e-9)))


def _effects(plant: Plant, active: Sequence[Fault]) -> PlantFaultEffects:
    gains = [1.0] * len(plant.propulsors)
    bandwidth, stuck, forward, down = 1.0, False, 0.0, 0.0
    for f in active:
        s = f.spec
        if f.kind == "thrust_loss":
            if s.propulsor != "all" and s.propulsor not in plant.propulsors:
                raise ConfigError(f.name, "propulsor", f"{s.propulsor!r} is not one of the {plant.name}'s: "
                                                       f"{', '.join(plant.propulsors)} or all")
            for i, name in enumerate(plant.propulsors):
                if s.propulsor in ("all", name):
                    gains[i] *= 1.0 - s.fraction
        elif f.kind == "actuator_slow":
            bandwidth *= s.factor
        elif f.kind == "actuator_stuck":
            stuck = True
        elif f.kind == "com_shift":
            forward += s.forward_m
            down += s.down_m
    return PlantFaultEffects(tuple(gains), bandwidth, stuck, forward, down)


def compile_faults(faults: Sequence[Fault], plant: Plant, dt: float) -> CompiledFaults:
    """The tables of one run (module docstring). Raises ConfigError for a fault the robot
    cannot take (plant faults on a plant without ``fault_params``, a wind axis it does not
    model, an unknown propulsor)."""
    plant_faults = [f for f in faults if f.kind in PLANT_KINDS]
    if plant_faults and plant.fault_params is None:
        raise ConfigError(plant_faults[0].name, "kind", f"the {plant.name} model takes no {plant_faults[0].kind} fault")
    bounds = sorted({0.0} | {_tick(t, dt) for f in plant_faults for t in (f.start_s, f.end_s) if not math.isinf(t)})
    ticks, rows = [], []
    for b in bounds:
        active = [f for f in plant_faults if _tick(f.start_s, dt) <= b < _tick(f.end_s, dt)]
        ticks.append(int(b))
        rows.append(plant.fault_params(_effects(plant, active)) if active else plant.params)
    winds = []
    for f in faults:
        if f.kind != "wind":
            continue
        s = f.spec
        if s.shape == "one_minus_cosine" and math.isinf(s.duration_s):
            raise ConfigError(f.name, "duration_s", "a one_minus_cosine gust needs a duration (it rises and falls over it)")
        for axis, value, column in zip("xyz", (s.x, s.y, s.z), plant.wind_columns):
            if value != 0.0 and column < 0:
                raise ConfigError(f.name, axis, f"the {plant.name} model has no wind along world {axis}")
        winds.append((_tick(f.start_s, dt), _tick(f.end_s, dt), s.x, s.y, s.z,
                      WIND_STEP if s.shape == "step" else WIND_ONE_MINUS_COSINE))
    imu = []
    for f in faults:
        if f.kind == "imu_bias":
            s = f.spec
            imu.append((_tick(f.start_s, dt), _tick(f.end_s, dt), IMU_FAULT_BIAS,
                        s.gyro_x, s.gyro_y, s.gyro_z, s.accel_x, s.accel_y, s.accel_z))
        elif f.kind == "imu_dropout":
            imu.append((_tick(f.start_s, dt), _tick(f.end_s, dt), IMU_FAULT_DROPOUT) + (0.0,) * 6)
    return CompiledFaults(np.array(ticks, dtype=np.int64), np.array(rows, dtype=np.float64),
                          np.array(winds, dtype=np.float64).reshape(-1, 6),
                          np.array(plant.wind_columns, dtype=np.int64),
                          np.array(imu, dtype=np.float64).reshape(-1, IMU_FAULT_WIDTH), mocap_table(faults))


def mocap_table(faults: Sequence[Fault]) -> np.ndarray:
    """The mocap's fault windows (rows MOCAP_FAULT_*: start, end, kind, extra latency)."""
    rows = [(f.start_s, f.end_s, MOCAP_FAULT_DROPOUT if f.kind == "mocap_dropout" else MOCAP_FAULT_LATENCY,
             f.spec.extra_s if f.kind == "mocap_latency" else 0.0)
            for f in faults if f.kind in ("mocap_dropout", "mocap_latency")]
    return np.array(rows, dtype=np.float64).reshape(-1, MOCAP_FAULT_WIDTH)


@njit
def plant_row_at(k, ticks, rows, segment, p):
    """Switch ``p`` to the parameter vector in effect at tick ``k`` (segments advance in
    order; ``segment`` is the one in effect so far, −1 before tick 0); returns it."""
    while segment + 1 < ticks.shape[0] and ticks[segment + 1] <= k:
        segment += 1
        p[:] = rows[segment]
    return segment


@njit
def wind_at(k, wind, columns, p):
    """Write the wind at tick ``k`` (the sum of the active entries of ``wind``) into ``p``."""
    if wind.shape[0] == 0:
        return
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for i in range(wind.shape[0]):
        a = wind[i, W_START]
        b = wind[i, W_END]
        if a <= k < b:
            scale = 1.0
            if wind[i, W_SHAPE] == WIND_ONE_MINUS_COSINE:
                scale = 0.5 * (1.0 - math.cos(2.0 * math.pi * (k - a) / (b - a)))
            vx += scale * wind[i, W_X]
            vy += scale * wind[i, W_Y]
            vz += scale * wind[i, W_Z]
    if columns[0] >= 0:
        p[columns[0]] = vx
    if columns[1] >= 0:
        p[columns[1]] = vy
    if columns[2] >= 0:
        p[columns[2]] = vz


@dataclass(frozen=True)
class FaultTransition:
    """A fault starting or ending, at a tick: what the plant node publishes and a bag keeps."""

    tick: int
    name: str
    kind: str
    active: bool
    start_s: float
    end_s: float                     # inf: to the end of the run
    settings: Mapping[str, Any] = field(default_factory=dict)

    @property
    def settings_json(self) -> str:
        return json.dumps(dict(self.settings), sort_keys=True)


def timeline(faults: Sequence[Fault], dt: float, n_ticks: int) -> list[FaultTransition]:
    """Every start and end inside ticks 0..n_ticks−1, in tick order (ends before starts
    at one tick, then in the scenario's order). Mocap faults are placed at the first tick
    at or after their window's edges, as the others."""
    out = []
    for order, f in enumerate(faults):
        for edge, active in ((f.start_s, True), (f.end_s, False)):
            tick = _tick(edge, dt)
            if tick < n_ticks:
                out.append((int(tick), 0 if not active else 1, order,
                            FaultTransition(int(tick), f.name, f.kind, active, f.start_s, f.end_s, f.settings())))
    return [t for *_, t in sorted(out, key=lambda item: item[:3])]


def describe(faults: Sequence[Fault]) -> list[dict[str, Any]]:
    """The faults as plain data (bag metadata, reports)."""
    return [{"name": f.name, "kind": f.kind, "start_s": f.start_s,
             "end_s": None if math.isinf(f.end_s) else f.end_s, **f.settings()} for f in faults]

