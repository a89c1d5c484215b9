"""The four-bar robot's scenario files (config/scenarios/fourbar_*.yaml): what a four-bar flight is.

A scenario names ``robot: fourbar``, the plant parameter file, the regulator's design
settings, the perturbation of the hover it starts from (Vejdani et al. §6: nose down and
others, flapping_sil.analysis.fourbar_recovery.PERTURBATIONS), how many wingbeats to
fly, and the IMU (parameter file, samples per wingbeat, seed). :func:`load_fourbar_run`
makes the one run it describes: the limit cycle, the design and the start state — the
same numbers in every process that loads it, so the node graph and the batch loop fly
the same run; :func:`wingbeat_run` gives it to the robot-neutral graph
(flapping_sil.engine.wingbeat_run).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapping_sil.analysis.fourbar_control import Design, RegulatorWeights, design_regulator
from flapping_sil.analysis.perturbations import PerturbationSpec
from flapping_sil.analysis.fourbar_trim import HoverOrbit, TrimError, hover_orbit
from flapping_sil.config import ConfigError, build, param
from flapping_sil.engine.wingbeat_run import WingbeatRun, read_mocap, read_scenario
from flapping_sil.models import fourbar as fb
from flapping_sil.paths import resolve
from flapping_sil.sensors.imu import ImuParams, load_imu_params
from flapping_sil.sensors.mocap import MocapParams

__all__ = ["FourBarRun", "ROBOT", "identifiable_plant", "load_fourbar_run", "tunable_plant", "wingbeat_run"]

ROBOT = "fourbar"
TOP_KEYS = {"name", "description", "robot", "plant", "controller", "perturbation", "wingbeats", "imu", "mocap"}
#: The four-bar robot's motion capture unless a scenario names one: OptiTrack at 200 Hz, the
#: rate of the open Flappy hummingbird simulator's mocap (docs/fourbar.md).
DEFAULT_MOCAP = "sensors/mocap_optitrack.yaml"
#: Pieces of a wingbeat (two strokes of three segments each, §5.1).
PIECES_PER_WINGBEAT = 6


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
    weights: RegulatorWeights
    design: Design
    start: np.ndarray
    wingbeats: int
    perturbation: PerturbationSpec
    imu: ImuParams
    imu_samples_per_piece: int
    imu_seed: int
    mocap: MocapParams
    mocap_seed: int


def load_fourbar_run(path: str | Path) -> FourBarRun:
    """The run a four-bar scenario file describes (module docstring); ConfigError when the
    file or what it refers to is bad, or no hover limit cycle exists for its parameters."""
    f = read_scenario(path, ROBOT, TOP_KEYS, 40)
    plant = f.section("plant", {"params"})
    model = fb.load_model(resolve(plant.get("params", "fourbar/fourbar.yaml"), f.folder))
    weights = build(RegulatorWeights, f.section("controller"), f.source, "controller.")
    perturbation = build(PerturbationSpec, f.section("perturbation"), f.source, "perturbation.")
    imu_spec = build(ImuSpec, f.section("imu"), f.source, "imu.")
    imu = load_imu_params(resolve(imu_spec.params, f.folder))
    try:
        orbit = hover_orbit(model)
    except TrimError as exc:
        raise ConfigError(f.source, "plant.params", str(exc)) from None
    design = design_regulator(model, orbit, weights)
    mocap, mocap_seed = read_mocap(f, DEFAULT_MOCAP)
    return FourBarRun(f.name, model, orbit, weights, design, perturbation.apply(orbit.state, fb.S_X), f.wingbeats,
                      perturbation, imu, imu_spec.samples_per_piece, imu_spec.seed, mocap, mocap_seed)


def wingbeat_run(path: str | Path) -> WingbeatRun:
    """The four-bar scenario as the node graph, bags and CLI fly it."""
    from flapping_sil.analysis.fourbar_recovery import recovery
    from flapping_sil.autopilot.fourbar_regulator import FourBarGains, OncePerWingbeatRegulator, section_coordinates
    from flapping_sil.engine.fourbar_loop import FourBarPlantSide, RegulatedFlight, fly_regulated

    run = load_fourbar_run(path)

    class Regulator:
        def __init__(self, gains: FourBarGains) -> None:
            self.gains = gains
            self.regulator = OncePerWingbeatRegulator(gains)

        def step(self, body: np.ndarray, set_point: np.ndarray) -> np.ndarray:
            if np.any(np.asarray(set_point) != 0.0):
                raise ValueError(f"the four-bar robot's regulator holds hover only (§5.2), not a flight at "
                                 f"{np.asarray(set_point).tolist()} m/s")
            x = np.zeros(fb.N_STATE)
            x[fb.S_X:fb.S_X + 13] = body
            return self.regulator.step(section_coordinates(x, self.gains.attitude_star))

    def controller(gains_file: str | None) -> Regulator:
        return Regulator(FourBarGains.load(gains_file) if gains_file else run.design.gains)

    def batch() -> RegulatedFlight:
        return fly_regulated(run.model, run.design.gains, run.start, run.wingbeats, run.orbit.steps_per_piece)

    def describe(flight) -> str:
        g = run.design.gains
        r = recovery(RegulatedFlight(flight.sections, flight.inputs), run.orbit, g.u_min, g.u_max)
        settled = "not settled" if r.settled_wingbeat is None else f"settled after {r.settled_wingbeat} wingbeats"
        return (f"{len(flight.inputs)} wingbeats, {settled}, largest period change {100 * r.max_period_change:.2f} %, "
                f"final attitude error {np.degrees(r.final_attitude_error):.4f} deg, position error "
                f"{1e3 * r.final_position_error:.3f} mm" + (", durations saturated" if r.saturated else ""))

    return WingbeatRun(ROBOT, run.name, run.wingbeats, fb.INPUT_NAMES, fb.S_X, fb.N_STATE, run.orbit.control.copy(),
                       lambda: FourBarPlantSide(run.model, run.start, run.orbit.steps_per_piece, run.imu,
                                                run.imu_samples_per_piece, run.imu_seed),
                       controller, lambda k: np.zeros(3), fb.check_control, batch, describe,
                       PIECES_PER_WINGBEAT * run.imu_samples_per_piece, run.mocap, run.mocap_seed)


class _Tunable:
    """The four-bar regulator as ``flapping-sil tune`` searches it (analysis/wingbeat_tuning.py):
    the scenario's linearised map, an LQR per candidate's group scales (design_at), the
    batch loop, §6's measures (the durations' deviation, in seconds of the period)."""

    robot = ROBOT
    body_index = fb.S_X

    def __init__(self, run: FourBarRun) -> None:
        self.run = run
        self.scenario = run.name
        self.nominal = run.orbit.state.copy()
        self.start = run.start.copy()
        self.wingbeats = run.wingbeats
        self.shipped_scales = np.asarray(run.design.log_scales, dtype=float).copy()
        self.base_params = run.model.params

    def design(self, log_scales: np.ndarray):
        from flapping_sil.analysis.fourbar_control import DesignError, design_at
        from flapping_sil.analysis.wingbeat_tuning import DesignFailed

        d = self.run.design
        try:
            design = design_at(self.run.orbit, self.run.weights, d.a, d.b, log_scales)
        except DesignError as exc:
            raise DesignFailed(str(exc)) from None
        return design.gains, design.spectral_radius

    def fly(self, gains, starts: np.ndarray, wingbeats: int, params=None) -> tuple[np.ndarray, np.ndarray]:
        from flapping_sil.engine.fourbar_loop import fly_regulated_batch

        model = self.run.model if params is None else dataclasses.replace(self.run.model, params=params)
        return fly_regulated_batch(model, gains, starts, wingbeats, self.run.orbit.steps_per_piece)

    def load_gains(self, path: str | Path):
        from flapping_sil.autopilot.fourbar_regulator import FourBarGains

        return FourBarGains.load(path)

    def errors(self, gains, sections: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w0, v0 = self.nominal[fb.S_QW], self.nominal[fb.S_QX:fb.S_QZ + 1]
        w, v = sections[..., fb.S_QW], sections[..., fb.S_QX:fb.S_QZ + 1]
        # the angle of q0⁻¹ ⊗ q = (w0 w + v0·v, w0 v − w v0 − v0 × v), as recovery() measures it
        scalar = w0 * w + v @ v0
        vector = w0 * v - w[..., None] * v0 - np.cross(v0, v)
        attitude = 2.0 * np.arctan2(np.linalg.norm(vector, axis=-1), np.abs(scalar))
        position = np.linalg.norm(sections[..., fb.S_X:fb.S_Z + 1] - self.nominal[fb.S_X:fb.S_Z + 1], axis=-1)
        return attitude, position

    def command_deviation(self, gains, commands: np.ndarray) -> np.ndarray:
        return np.max(np.abs(commands - gains.u_star), axis=-1) / self.run.orbit.period


def tunable_plant(path: str | Path) -> _Tunable:
    """The scenario's regulator as ``flapping-sil tune`` searches it."""
    return _Tunable(load_fourbar_run(path))


class _Identifiable:
    """The four-bar model as ``flapping-sil identify`` fits it to recorded wingbeats
    (analysis/wingbeat_identify.py): any float parameter freed, each wingbeat predicted by
    the batch loop's own wingbeat (engine/fourbar_loop.predict_wingbeats)."""

    robot = ROBOT
    free_fields = tuple(f.name for f in dataclasses.fields(fb.FourBarParams) if f.type in (float, "float"))
    #: freed when none is named: the pitch plane's pair (the stroke plane's height above the
    #: CoM and the pitch inertia, as l_z and I_yy for the Nimble): the inertia half to twice
    #: Table 1's, the height within ±1 cm (the wing is 7.5 cm long)
    default_free = {"inertia_yy": (2.5e-6, 1e-5), "shoulder_height": (-0.01, 0.01)}

    def __init__(self, run: FourBarRun) -> None:
        self.base = run.model.params
        self.steps_per_piece = run.orbit.steps_per_piece

    def predict(self, records, bodies: np.ndarray, commands: np.ndarray) -> np.ndarray:
        from flapping_sil.engine.fourbar_loop import predict_wingbeats

        params = np.array([fb.FourBarModel(r).as_array() for r in records])
        starts = np.zeros((bodies.shape[0], fb.N_STATE))
        starts[:, fb.S_X:fb.S_X + 13] = bodies              # at a section: drive phase 0
        return predict_wingbeats(params, starts, commands, self.steps_per_piece)[..., fb.S_X:fb.S_X + 13]


def identifiable_plant(path: str | Path) -> _Identifiable:
    """The scenario's model as ``flapping-sil identify`` fits it to recorded wingbeats."""
    return _Identifiable(load_fourbar_run(path))
