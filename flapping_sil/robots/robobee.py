"""The RoboBee's scenario files (config/scenarios/robobee_*.yaml) for the wingbeat graph.

A scenario names ``robot: robobee``, the plant parameter file, the set point (Clawson et
al. 2020 §V: forward speed V*, climb angle γ* and the direction of flight, along body x
or y; hover is 0, 0) or a schedule of them (``set_points``, each from a wingbeat on), the
regulator's weights, a perturbation of the first set point's orbit at the start, the
wingbeats and the IMU. The pilot commands each wingbeat's set point as a flight velocity
(:func:`flapping_sil.analysis.robobee_trim.flight_velocity`); the controller is the trim
map (one trim and regulator design per commanded velocity, :class:`TrimMap`) with the
regulator around it (flapping_sil.autopilot.robobee_regulator.ScheduledRegulator), acting
once per wingbeat; the plant steps in TICKS_PER_WINGBEAT control ticks (8 at 120 Hz), the
IMU measuring at each, as flapping_sil.engine.robobee_loop.fly_regulated flies it
(RoboBeePlantSide).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from flapping_sil.analysis.perturbations import PerturbationSpec
from flapping_sil.config import ConfigError, build, param
from flapping_sil.engine.robobee_loop import TICKS_PER_WINGBEAT, RoboBeePlantSide, fly_regulated
from flapping_sil.engine.wingbeat_run import WingbeatFlight, WingbeatRun, read_mocap, read_scenario
from flapping_sil.models import robobee as rb
from flapping_sil.paths import resolve
from flapping_sil.sensors.imu import load_imu_params

__all__ = ["ROBOT", "TrimMap", "check_command", "tunable_plant", "wingbeat_run"]

ROBOT = "robobee"
TOP_KEYS = {"name", "description", "robot", "plant", "set_point", "set_points", "controller", "perturbation",
            "wingbeats", "imu", "mocap"}
#: The RoboBee's motion capture unless a scenario names one (a Vicon system, as the paper's
#: flights had, §IX; its rate and latency are assumptions: config/sensors/mocap_vicon_robobee.yaml).
DEFAULT_MOCAP = "sensors/mocap_vicon_robobee.yaml"


@dataclass(frozen=True)
class SetPointSpec:
    speed: float = param(0.0, unit="m/s", lo=0.0, hi=3.0, doc="V*: flight speed (Eq. 47, 53)")
    climb_deg: float = param(0.0, unit="deg", lo=-90.0, hi=90.0, doc="γ*: climb angle (Eq. 51-54)")
    direction: str = param("longitudinal", choices=("longitudinal", "lateral"),
                           doc="flight along body x (forward) or body y (sideways, to the left)")
    from_wingbeat: int = param(0, lo=0, hi=100000, doc="the wingbeat the set point is commanded from (set_points)")

    @property
    def velocity(self) -> np.ndarray:
        from flapping_sil.analysis.robobee_trim import flight_velocity

        return flight_velocity(self.speed, self.climb_deg, self.direction)


@dataclass(frozen=True)
class ImuSpec:
    params: str = param("sensors/imu_mpu6000.yaml", doc="IMU parameter file")
    seed: int = param(1, lo=0, hi=2**63 - 1, doc="seed of the IMU noise")


def check_command(u: np.ndarray) -> np.ndarray:
    """The four inputs of Eq. (13) as floats, if finite (the plant clips them to its range)."""
    u = np.ascontiguousarray(u, dtype=float)
    if u.shape != (len(rb.INPUT_NAMES),) or not np.all(np.isfinite(u)):
        raise ValueError(f"the RoboBee's command is {len(rb.INPUT_NAMES)} finite inputs "
                         f"({', '.join(rb.INPUT_NAMES)}), got {u!r}")
    return u


class TrimMap:
    """The trim map as a controller sees it: the regulator's gains for a commanded flight
    velocity, from the trim at that velocity and the regulator designed around it, each
    computed once (the scenario's own set points ahead of the flight, any other velocity
    when first commanded)."""

    def __init__(self, model: rb.RoboBeeModel, weights, first) -> None:
        self.model = model
        self.weights = weights
        self.first = first                       # the first set point: the start's orbit, the solver's guess
        self._gains: dict[tuple[float, ...], object] = {}

    def add(self, spec: SetPointSpec) -> None:
        """Solve and design the set point ``spec`` (TrimError if it has no trim)."""
        from flapping_sil.analysis.robobee_trim import lateral_set_point, longitudinal_set_point

        key = _key(spec.velocity)
        if key not in self._gains:
            solve = lateral_set_point if spec.direction == "lateral" else longitudinal_set_point
            sp = self.first if key == _key(self.first.velocity_world) else \
                solve(self.model, spec.speed, spec.climb_deg, guess=self.first)
            self._design(key, sp)

    def gains(self, velocity: np.ndarray):
        """The gains of the set point flying at ``velocity`` [m/s, world frame]; ValueError if
        the map holds no such set point (a direction it does not fly, or no trim)."""
        from flapping_sil.analysis.robobee_trim import TrimError, set_point_of_velocity

        key = _key(velocity)
        if key not in self._gains:
            try:
                self._design(key, set_point_of_velocity(self.model, np.array(key), guess=self.first))
            except TrimError as exc:
                raise ValueError(f"no trim at {list(key)} m/s: {exc}") from None
        return self._gains[key]

    def _design(self, key: tuple[float, ...], set_point) -> None:
        from flapping_sil.analysis.robobee_control import design_regulator

        self._gains[key] = design_regulator(self.model, set_point, self.weights).gains


def _key(velocity: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(velocity, dtype=float).reshape(3))


def _schedule(f, source: str) -> list[SetPointSpec]:
    """The scenario's set points, ordered: ``set_point`` (one, from wingbeat 0) or
    ``set_points`` (a list, the first from wingbeat 0)."""
    if "set_point" in f.data and "set_points" in f.data:
        raise ConfigError(source, "set_points", "give set_point (one) or set_points (a schedule), not both")
    if "set_points" not in f.data:
        spec = build(SetPointSpec, f.section("set_point"), source, "set_point.")
        if spec.from_wingbeat:
            raise ConfigError(source, "set_point.from_wingbeat", "a single set point holds from wingbeat 0")
        return [spec]
    items = f.data["set_points"]
    if not isinstance(items, list) or not items:
        raise ConfigError(source, "set_points", f"expected a list of set points, got {items!r}")
    specs = [build(SetPointSpec, item, source, f"set_points[{i}].") for i, item in enumerate(items)]
    starts = [s.from_wingbeat for s in specs]
    if starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])):
        raise ConfigError(source, "set_points", f"from_wingbeat must start at 0 and increase, got {starts}")
    return specs


@dataclass(frozen=True)
class _Scenario:
    """What a RoboBee scenario file holds, its first set point solved."""

    source: str
    name: str
    wingbeats: int
    model: rb.RoboBeeModel
    schedule: list[SetPointSpec]
    weights: object                    # analysis.robobee_control.RegulatorWeights
    set_point: object                  # analysis.robobee_trim.SetPoint: the first
    start: np.ndarray
    imu_spec: ImuSpec
    imu: object
    mocap: object
    mocap_seed: int


def _read(path: str | Path) -> _Scenario:
    from flapping_sil.analysis.robobee_control import RegulatorWeights
    from flapping_sil.analysis.robobee_trim import TrimError, lateral_set_point, longitudinal_set_point

    f = read_scenario(path, ROBOT, TOP_KEYS, 60)
    plant = f.section("plant", {"params"})
    model = rb.load_model(resolve(plant.get("params", "robobee/robobee.yaml"), f.folder))
    schedule = _schedule(f, f.source)
    weights = build(RegulatorWeights, f.section("controller"), f.source, "controller.")
    perturbation = build(PerturbationSpec, f.section("perturbation"), f.source, "perturbation.")
    imu_spec = build(ImuSpec, f.section("imu"), f.source, "imu.")
    imu = load_imu_params(resolve(imu_spec.params, f.folder))
    mocap, mocap_seed = read_mocap(f, DEFAULT_MOCAP)
    first = schedule[0]
    solve = lateral_set_point if first.direction == "lateral" else longitudinal_set_point
    try:
        set_point = solve(model, first.speed, first.climb_deg)
    except TrimError as exc:
        raise ConfigError(f.source, "set_points[0]" if "set_points" in f.data else "set_point", str(exc)) from None
    return _Scenario(f.source, f.name, f.wingbeats, model, schedule, weights, set_point,
                     perturbation.apply(set_point.state, rb.S_X), imu_spec, imu, mocap, mocap_seed)


def wingbeat_run(path: str | Path) -> WingbeatRun:
    """The RoboBee scenario as the node graph, bags and CLI fly it (module docstring)."""
    from flapping_sil.analysis.robobee_trim import TrimError
    from flapping_sil.autopilot.robobee_regulator import RegulatorGains, ScheduledRegulator, WingbeatRegulator

    sc = _read(path)
    name, wingbeats, model, schedule, weights, set_point, start = (sc.name, sc.wingbeats, sc.model, sc.schedule,
                                                                   sc.weights, sc.set_point, sc.start)
    imu, imu_spec, mocap, mocap_seed = sc.imu, sc.imu_spec, sc.mocap, sc.mocap_seed
    steps = set_point.steps_per_period
    starts = [s.from_wingbeat for s in schedule]
    velocities = [s.velocity for s in schedule]

    def set_point_at(k: int) -> np.ndarray:
        return velocities[int(np.searchsorted(starts, k, side="right")) - 1].copy()

    @cache
    def trim_map() -> TrimMap:
        """Every set point of the schedule solved and designed (the nodes that do not
        control never ask: a plant or pilot starts without the designs)."""
        trims = TrimMap(model, weights, set_point)
        for i, spec in enumerate(schedule):
            try:
                trims.add(spec)
            except TrimError as exc:
                raise ConfigError(sc.source, f"set_points[{i}]", str(exc)) from None
        return trims

    class Controller:
        def __init__(self, gains_file: str | None) -> None:
            self.saved = RegulatorGains.load(gains_file) if gains_file else None
            self.trims = None if self.saved else trim_map()
            self.regulator: ScheduledRegulator | None = None

        def step(self, body: np.ndarray, velocity: np.ndarray) -> np.ndarray:
            gains = self.saved if self.saved is not None else self.trims.gains(velocity)
            if self.saved is not None and _key(velocity) != _key(gains.velocity_world):
                raise ValueError(f"the saved gains fly at {gains.velocity_world.tolist()} m/s, not the commanded "
                                 f"{np.asarray(velocity).tolist()} m/s")
            if self.regulator is None:
                self.regulator = ScheduledRegulator(gains)
            x = np.zeros(rb.N_STATE)
            x[rb.S_X:rb.S_X + 13] = body
            return self.regulator.step(x, gains)

    def batch() -> WingbeatFlight:
        trims = trim_map()
        flight = fly_regulated(model, trims.gains(set_point_at(0)), start, wingbeats, TICKS_PER_WINGBEAT, steps,
                               schedule=lambda k: trims.gains(set_point_at(k)))
        return WingbeatFlight(flight.states[::TICKS_PER_WINGBEAT], flight.inputs)

    def reference(end: int) -> tuple[np.ndarray, RegulatorGains]:
        """The moving reference point's body coordinates at the start of wingbeat ``end``
        and the gains then: the regulator's references, switched as in flight."""
        trims = trim_map()
        commanded = trims.gains(set_point_at(0))
        regulator = WingbeatRegulator(commanded)
        for k in range(end):
            gains = trims.gains(set_point_at(k))
            if gains is not commanded:
                regulator.k = k
                regulator.switch_to(gains)
                commanded = gains
        return regulator.reference(end), regulator.gains

    def describe(flight: WingbeatFlight) -> str:
        from flapping_sil.autopilot.robobee_regulator import body_coordinates

        end = len(flight.inputs)
        ref, g = reference(end)
        body = body_coordinates(flight.sections[end], g.attitude_star)
        position = float(np.linalg.norm(body[:3] - ref[:3]))
        attitude = float(np.degrees(np.linalg.norm(body[3:5] - ref[3:5])))
        u_a = np.array([trim_map().gains(set_point_at(k)).u_star[rb.U_A] for k in range(end)])
        change = float(np.max(np.abs(flight.inputs[:, rb.U_A] / u_a - 1.0)))
        commanded = ", then ".join(("hover" if s.speed == 0.0 else f"{s.speed:g} m/s {s.direction}, γ* = "
                                    f"{s.climb_deg:g}°") + f" from wingbeat {s.from_wingbeat}" for s in schedule)
        return (f"{end} wingbeats ({commanded}): final position error {1e3 * position:.3f} mm from the moving "
                f"reference, roll/pitch error {attitude:.4f} deg, largest amplitude-input change {100 * change:.2f} %")

    return WingbeatRun(ROBOT, name, wingbeats, rb.INPUT_NAMES, rb.S_X, rb.N_STATE, set_point.cmd.copy(),
                       lambda: RoboBeePlantSide(model, start, steps, imu, imu_spec.seed), Controller, set_point_at,
                       check_command, batch, describe, TICKS_PER_WINGBEAT, mocap, mocap_seed)


class _Tunable:
    """The RoboBee's regulator at a scenario's set point as ``flapping-sil tune`` searches
    it (analysis/wingbeat_tuning.py): the wingbeat map linearised once, a design per
    candidate's group scales (Bryson's deviations divided by 10^(z/2), so Q scales by
    10^z), the batch loop, errors from the moving reference point, the command's
    deviation as a share of each regulated input's range."""

    robot = ROBOT
    body_index = rb.S_X

    def __init__(self, sc: _Scenario) -> None:
        from flapping_sil.analysis.robobee_control import linearise

        if len(sc.schedule) != 1:
            raise ConfigError(sc.source, "set_points", "tune designs one set point's regulator: give one set_point")
        self.sc = sc
        self.scenario = sc.name
        self.nominal = sc.set_point.state.copy()
        self.start = sc.start.copy()
        self.wingbeats = sc.wingbeats
        self.shipped_scales = np.zeros(4)
        self.base_params = sc.model.params
        self.linearisation = linearise(sc.model, sc.set_point)

    def design(self, log_scales: np.ndarray):
        from dataclasses import replace

        from flapping_sil.analysis.robobee_control import DesignError, design_regulator
        from flapping_sil.analysis.wingbeat_tuning import GROUPS, DesignFailed

        w = self.sc.weights
        scaled = replace(w, **{g: getattr(w, g) / 10.0 ** (0.5 * z) for g, z in zip(GROUPS, log_scales)})
        try:
            d = design_regulator(self.sc.model, self.sc.set_point, scaled, self.linearisation)
        except DesignError as exc:
            raise DesignFailed(str(exc)) from None
        return d.gains, float(np.max(np.abs(d.closed_loop_eigenvalues)))

    def fly(self, gains, starts: np.ndarray, wingbeats: int, params=None) -> tuple[np.ndarray, np.ndarray]:
        from dataclasses import replace

        from flapping_sil.engine.robobee_loop import fly_regulated_batch

        model = self.sc.model if params is None else replace(self.sc.model, params=params)
        return fly_regulated_batch(model, gains, starts, wingbeats, TICKS_PER_WINGBEAT,
                                   self.sc.set_point.steps_per_period)

    def load_gains(self, path: str | Path):
        from flapping_sil.autopilot.robobee_regulator import RegulatorGains

        return RegulatorGains.load(path)

    def errors(self, gains, sections: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from flapping_sil.autopilot.robobee_regulator import WingbeatRegulator, body_coordinates

        reference = WingbeatRegulator(gains)
        attitude = np.empty(sections.shape[:2])
        position = np.empty(sections.shape[:2])
        for k in range(sections.shape[1]):
            ref = reference.reference(k)
            for r in range(sections.shape[0]):
                body = body_coordinates(sections[r, k], gains.attitude_star) - ref
                attitude[r, k] = np.linalg.norm(body[3:5])        # roll and pitch: yaw is not regulated
                position[r, k] = np.linalg.norm(body[:3])
        return attitude, position

    def command_deviation(self, gains, commands: np.ndarray) -> np.ndarray:
        span = gains.u_max - gains.u_min
        held = span > 0.0
        return np.max(np.abs(commands - gains.u_star)[..., held] / span[held], axis=-1)


def tunable_plant(path: str | Path) -> _Tunable:
    """The scenario's regulator as ``flapping-sil tune`` searches it."""
    return _Tunable(_read(path))
