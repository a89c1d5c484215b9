"""The RoboBee's scenario files (config/scenarios/robobee_*.yaml) for the wingbeat graph.

A scenario names ``robot: robobee``, the plant parameter file, the set point (Clawson et
al. 2020 §V: forward speed V* and climb angle γ*; hover is 0, 0), the regulator's weights,
a perturbation of the set point's orbit at the start, the wingbeats and the IMU. The
regulator acts once per wingbeat (flapping_sil.autopilot.robobee_regulator); the plant
steps in TICKS_PER_WINGBEAT control ticks (8 at 120 Hz), the IMU measuring at each, as
flapping_sil.engine.robobee_loop.fly_regulated flies it (RoboBeePlantSide).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapping_sil.analysis.perturbations import PerturbationSpec
from flapping_sil.config import ConfigError, build, param
from flapping_sil.engine.robobee_loop import TICKS_PER_WINGBEAT, RoboBeePlantSide, fly_regulated
from flapping_sil.engine.wingbeat_run import WingbeatFlight, WingbeatRun, read_scenario
from flapping_sil.models import robobee as rb
from flapping_sil.paths import resolve
from flapping_sil.sensors.imu import load_imu_params

__all__ = ["ROBOT", "check_command", "wingbeat_run"]

ROBOT = "robobee"
TOP_KEYS = {"name", "description", "robot", "plant", "set_point", "controller", "perturbation", "wingbeats", "imu"}


@dataclass(frozen=True)
class SetPointSpec:
    speed: float = param(0.0, unit="m/s", lo=0.0, hi=3.0, doc="V*: forward speed along body x (Eq. 47)")
    climb_deg: float = param(0.0, unit="deg", lo=-90.0, hi=90.0, doc="γ*: climb angle (Eq. 51-52)")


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


def wingbeat_run(path: str | Path) -> WingbeatRun:
    """The RoboBee scenario as the node graph, bags and CLI fly it (module docstring)."""
    from flapping_sil.analysis.robobee_control import RegulatorWeights, design_regulator
    from flapping_sil.analysis.robobee_trim import TrimError, longitudinal_set_point
    from flapping_sil.autopilot.robobee_regulator import RegulatorGains, WingbeatRegulator, body_coordinates

    f = read_scenario(path, ROBOT, TOP_KEYS, 60)
    name, wingbeats = f.name, f.wingbeats
    plant = f.section("plant", {"params"})
    model = rb.load_model(resolve(plant.get("params", "robobee/robobee.yaml"), f.folder))
    sp_spec = build(SetPointSpec, f.section("set_point"), f.source, "set_point.")
    weights = build(RegulatorWeights, f.section("controller"), f.source, "controller.")
    perturbation = build(PerturbationSpec, f.section("perturbation"), f.source, "perturbation.")
    imu_spec = build(ImuSpec, f.section("imu"), f.source, "imu.")
    imu = load_imu_params(resolve(imu_spec.params, f.folder))
    try:
        set_point = longitudinal_set_point(model, sp_spec.speed, sp_spec.climb_deg)
    except TrimError as exc:
        raise ConfigError(f.source, "set_point", str(exc)) from None
    design = design_regulator(model, set_point, weights)
    start = perturbation.apply(set_point.state, rb.S_X)
    steps = set_point.steps_per_period

    class Regulator:
        def __init__(self, gains: RegulatorGains) -> None:
            self.gains = gains
            self.regulator = WingbeatRegulator(gains)

        def step(self, body: np.ndarray) -> np.ndarray:
            x = np.zeros(rb.N_STATE)
            x[rb.S_X:rb.S_X + 13] = body
            return self.regulator.step(body_coordinates(x, self.gains.attitude_star))

    def controller(gains_file: str | None) -> Regulator:
        return Regulator(RegulatorGains.load(gains_file) if gains_file else design.gains)

    def batch() -> WingbeatFlight:
        flight = fly_regulated(model, design.gains, start, wingbeats, TICKS_PER_WINGBEAT, steps)
        return WingbeatFlight(flight.states[::TICKS_PER_WINGBEAT], flight.inputs)

    def describe(flight: WingbeatFlight) -> str:
        g = design.gains
        end = len(flight.inputs)
        body = body_coordinates(flight.sections[end], g.attitude_star)
        reference = g.body_star.copy()
        reference[:3] += end * g.period * g.velocity_world
        position = float(np.linalg.norm(body[:3] - reference[:3]))
        attitude = float(np.degrees(np.linalg.norm(body[3:5] - reference[3:5])))
        change = float(np.max(np.abs(flight.inputs[:, rb.U_A] / g.u_star[rb.U_A] - 1.0)))
        return (f"{end} wingbeats at V* = {set_point.speed:g} m/s, γ* = {set_point.climb_deg:g}°: final position "
                f"error {1e3 * position:.3f} mm, roll/pitch error {attitude:.4f} deg, largest amplitude-input "
                f"change {100 * change:.2f} %")

    return WingbeatRun(ROBOT, name, wingbeats, rb.INPUT_NAMES, rb.S_X, rb.N_STATE, set_point.cmd.copy(),
                       lambda: RoboBeePlantSide(model, start, steps, imu, imu_spec.seed), controller,
                       check_command, batch, describe)
