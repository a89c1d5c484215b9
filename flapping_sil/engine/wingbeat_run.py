"""Wingbeat-resolved robots in one node graph: what a once-per-wingbeat run is, whatever
the robot (the four-bar robot, the RoboBee).

Such a robot's controller acts once per wingbeat, on the body's state at the wingbeat's
start (the Poincaré section) and the pilot's set point for it (the commanded flight
velocity), and sends one command vector for the whole wingbeat
(flapping_sil/ActuatorControls, docs/messages.md). A robot brings a scenario loader
(flapping_sil/robots/) that returns a :class:`WingbeatRun`: its plant side (the body through one wingbeat under a
command, measured by its IMU), its controller, its command check and its batch loop. The
nodes, bags and CLI work on that and nothing robot-specific: a new robot adds its
module to :data:`ROBOTS`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np
from numpy.typing import NDArray

from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.frames import quaternion_to_euler
from flapping_sil.paths import resolve
from flapping_sil.sensors.mocap import MocapParams, load_mocap_params

__all__ = ["BODY_STATES", "Controller", "MocapSpec", "PlantSide", "ROBOTS", "ScenarioFile", "WingbeatFlight",
           "WingbeatRun", "WingbeatSamples", "fly_parts", "load_identifiable_plant", "load_tunable_plant",
           "load_wingbeat_run", "mocap_pose", "read_mocap", "read_scenario", "scenario_robot"]

FloatArray = NDArray[np.float64]

#: Wingbeat robot -> the module whose ``wingbeat_run(path)`` loads its scenarios.
ROBOTS = {"fourbar": "flapping_sil.robots.fourbar", "robobee": "flapping_sil.robots.robobee"}
#: The body's 13 states as every such plant holds them from its ``x`` index on (position,
#: qw qx qy qz, body velocity, body rate: flapping_sil.models.rigid_body).
BODY_STATES = 13


@dataclass(frozen=True)
class WingbeatSamples:
    """What the plant measures through one wingbeat: at each IMU sample (after the start),
    its time, the plant's state and the IMU's (gyro, accel)."""

    time: FloatArray         # (n,) s since the flight's start
    states: FloatArray       # (n, n_state)
    imu: FloatArray          # (n, 6)


@dataclass(frozen=True)
class WingbeatFlight:
    """The state at every section (first: the start) and the command of every wingbeat."""

    sections: FloatArray     # (wingbeats + 1, n_state)
    inputs: FloatArray       # (wingbeats, n_input)


class PlantSide(Protocol):
    """The plant node's numerics for one run."""

    x: FloatArray            # the state now (at a section)
    k: int                   # wingbeats flown
    time: float              # sim time now [s]

    def fly(self, u: FloatArray) -> WingbeatSamples:
        """Fly the next wingbeat under the command ``u``."""


class Controller(Protocol):
    def step(self, body: FloatArray, set_point: FloatArray) -> FloatArray:
        """The command for the wingbeat that starts at the body state ``body`` (13 states)
        with the flight velocity ``set_point`` commanded (world frame, m/s; ValueError if
        the robot cannot fly it)."""


@dataclass(frozen=True)
class WingbeatRun:
    """One scenario run of a wingbeat-resolved robot."""

    robot: str
    name: str
    wingbeats: int
    input_names: tuple[str, ...]
    body_index: int                                   # where the 13 body states start in the state
    n_state: int
    trim_command: FloatArray                          # flown when a command is refused before any valid one
    make_plant: Callable[[], PlantSide]
    make_controller: Callable[[str | None], Controller]   # a saved gains file, or None: the scenario's design
    set_point_at: Callable[[int], FloatArray]         # the pilot's set point for wingbeat k: world velocity [m/s]
    check_command: Callable[[FloatArray], FloatArray]  # ValueError when the plant cannot fly it
    fly_batch: Callable[[], WingbeatFlight]            # the robot's own closed loop, for comparison
    describe: Callable[[WingbeatFlight], str]          # the run's metrics, one line
    samples_per_wingbeat: int                         # IMU and ground-truth samples the plant sends per wingbeat
    mocap: MocapParams                                # the motion capture watching the flight
    mocap_seed: int

    def body(self, x: FloatArray) -> FloatArray:
        return np.asarray(x[self.body_index:self.body_index + BODY_STATES], dtype=float)

    def state_of_body(self, body: FloatArray) -> FloatArray:
        """A full state holding ``body`` (the rest zero: what a controller sees of a section)."""
        x = np.zeros(self.n_state)
        x[self.body_index:self.body_index + BODY_STATES] = body
        return x


def mocap_pose(body: FloatArray) -> FloatArray:
    """The motion capture's pose of the 13 body states: position, roll, pitch, yaw
    (flapping_sil.sensors.mocap, MOCAP_POSE_*)."""
    return np.array([body[0], body[1], body[2], *quaternion_to_euler(body[3:7])])


def scenario_robot(path: str | Path) -> str:
    """The ``robot`` a scenario file names (``nimble`` when it names none)."""
    data = load_yaml(path)
    robot = data.get("robot", "nimble")
    if not isinstance(robot, str):
        raise ConfigError(str(path), "robot", f"expected a robot name, got {robot!r}")
    return robot


@dataclass(frozen=True)
class ScenarioFile:
    """What every wingbeat robot's scenario file has: its source, folder, name, wingbeats,
    and the mapping of each section the robot reads (:meth:`section`)."""

    source: str
    folder: Path
    name: str
    wingbeats: int
    data: dict

    def section(self, key: str, known: set[str] | None = None) -> dict:
        """The mapping under ``key`` (empty when absent); ``known``: the keys it may hold."""
        value = self.data.get(key, {})
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise ConfigError(self.source, key, f"expected a mapping, got {type(value).__name__}")
        if known is not None and set(value) - known:
            raise ConfigError(self.source, f"{key}.{sorted(set(value) - known)[0]}",
                              f"unknown key (known keys: {', '.join(sorted(known))})")
        return value


@dataclass(frozen=True)
class MocapSpec:
    params: str = param("sensors/mocap_optitrack.yaml", doc="motion-capture parameter file (MocapParams)")
    seed: int = param(2, lo=0, hi=2**63 - 1, doc="seed of the motion capture's noise and dropouts")


def read_mocap(f: ScenarioFile, default_params: str) -> tuple[MocapParams, int]:
    """The scenario's ``mocap`` section (the robot's default parameter file unless named)."""
    spec = build(MocapSpec, {"params": default_params, **f.section("mocap", {"params", "seed"})}, f.source, "mocap.")
    return load_mocap_params(resolve(spec.params, f.folder)), spec.seed


def read_scenario(path: str | Path, robot: str, top_keys: set[str], default_wingbeats: int) -> ScenarioFile:
    """Read ``robot``'s scenario file: its top-level keys, ``robot``, ``name`` and ``wingbeats``
    checked; the rest for the robot's loader."""
    source = str(path)
    data = load_yaml(path)
    unknown = set(data) - top_keys
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], f"unknown key (known keys: {', '.join(sorted(top_keys))})")
    if data.get("robot") != robot:
        raise ConfigError(source, "robot", f"this loader reads robot: {robot} scenarios, got {data.get('robot')!r}")
    wingbeats = data.get("wingbeats", default_wingbeats)
    if isinstance(wingbeats, bool) or not isinstance(wingbeats, int) or not 1 <= wingbeats <= 100000:
        raise ConfigError(source, "wingbeats", f"expected a whole number of wingbeats in [1, 100000], got {wingbeats!r}")
    return ScenarioFile(source, Path(path).resolve().parent, str(data.get("name", Path(path).stem)), wingbeats, data)


def _robot_module(path: str | Path):
    robot = scenario_robot(path)
    if robot not in ROBOTS:
        raise ConfigError(str(path), "robot", f"{robot!r} is not a wingbeat-resolved robot "
                                              f"({', '.join(sorted(ROBOTS))})")
    return importlib.import_module(ROBOTS[robot])


def load_wingbeat_run(path: str | Path) -> WingbeatRun:
    """The run a wingbeat robot's scenario file describes (ConfigError if it is none)."""
    return _robot_module(path).wingbeat_run(path)


def load_tunable_plant(path: str | Path):
    """The regulator of a wingbeat robot's scenario as ``flapping-sil tune`` searches it
    (its module's ``tunable_plant``: analysis/wingbeat_tuning.TunablePlant)."""
    return _robot_module(path).tunable_plant(path)


def load_identifiable_plant(path: str | Path):
    """The model of a wingbeat robot's scenario as ``flapping-sil identify`` fits it to recorded
    wingbeats (its module's ``identifiable_plant``: analysis/wingbeat_identify.WingbeatPredictor);
    ConfigError for a robot whose module has none."""
    module = _robot_module(path)
    if not hasattr(module, "identifiable_plant"):
        raise ConfigError(str(path), "robot", f"identification from wingbeat bags is not available for the "
                                              f"{scenario_robot(path)} (robots with it: "
                                              + ", ".join(r for r, m in sorted(ROBOTS.items())
                                                          if hasattr(importlib.import_module(m), "identifiable_plant"))
                                              + ")")
    return module.identifiable_plant(path)


def fly_parts(run: WingbeatRun) -> WingbeatFlight:
    """The graph's parts — plant side, pilot and controller, the controller seeing only the
    body and the set point at each section, as over the topics — in one process; equals ``run.fly_batch()`` bit
    for bit (tested per robot)."""
    plant = run.make_plant()
    controller = run.make_controller(None)
    sections = [plant.x.copy()]
    inputs = []
    for k in range(run.wingbeats):
        u = controller.step(run.body(plant.x), run.set_point_at(k))
        inputs.append(u)
        plant.fly(u)
        sections.append(plant.x.copy())
    return WingbeatFlight(np.array(sections), np.array(inputs))
