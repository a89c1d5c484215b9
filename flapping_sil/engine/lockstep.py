"""The batch engine's control tick, split into the parts the ROS nodes own.

The node graph runs the same tick as :mod:`flapping_sil.engine.batch`, but each part
lives in a different process: the plant (dynamics, IMU), the mocap, the pilot (set
points, including segments that end on an event) and the autopilot (attitude source,
estimator, reference, PD, filter, mixer). These classes are those parts as plain Python
over the same numba kernels, so a node is only message wiring around one of them, and
:func:`fly` — the parts called in tick order in one process — must reproduce the batch
engine bit for bit (tested). Tick k, time t_k = k·dt:

    plant.outputs()            -> y_k, imu_k        (published: /imu, /ground_truth)
    mocap.push(t_k, y_k)       -> samples arrived   (published: /mocap/odometry)
    pilot.setpoint(k, imu_k)   -> set point k       (published: /pilot/setpoint)
    autopilot.step(...)        -> command k         (published: /autopilot/actuator_cmd)
    plant.advance(command k)   -> x_{k+1}
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from flapping_sil.autopilot import estimator as est
from flapping_sil.autopilot import paparazzi as ap
from flapping_sil.engine import faults as flt
from flapping_sil.engine.batch import ATTITUDE_SOURCES, EngineSettings, RunSpec, run_seeds, tick_at
from flapping_sil.engine.setpoints import MODE_OPEN_LOOP
from flapping_sil.frames import continuous_pitch, transported_pitch
from flapping_sil.models import plant as out
from flapping_sil.models.integrators import new_work
from flapping_sil.models.kernels import rk4_step
from flapping_sil.sensors import imu as imu_mod
from flapping_sil.sensors.mocap import MOCAP_OUT_PITCH, MOCAP_OUT_QW, MOCAP_OUT_QY, MocapSample, MocapStream


class PlantSide:
    """Dynamics and IMU of one run (the plant node's numerics)."""

    def __init__(self, run: RunSpec, settings: EngineSettings) -> None:
        self.plant = run.plant
        self.dt = 1.0 / settings.control_rate_hz
        self.substeps = settings.substeps
        self.delay = settings.command_delay_ticks
        self.x = np.array(run.initial_state, dtype=float)
        # the parameter vector this run flies, changed by its faults as it goes
        self.faults = flt.compile_faults(run.faults, run.plant, self.dt)
        self.p = self.plant.params.copy()
        self._segment = -1
        self._imu_held = np.zeros(imu_mod.IMU_N_OUT)
        imu_rng, _ = run_seeds(run.seed)
        self.imu = imu_mod.ImuStream(run.imu, imu_rng)
        self.k = 0
        self._work = new_work(self.plant.n_state)
        self._xdot = np.empty(self.plant.n_state)
        self._y_scratch = np.empty(self.plant.n_output)
        # The command held before the first tick: initial dihedral, first thrust set point.
        self.held = np.empty(self.plant.n_input)
        self.plant.mix(float(self.x[self.plant.state_names.index("dihedral")]),
                       float(run.setpoints["freq_sp"][0]), self.held)
        self._pending = self.held.copy()
        # compile (or load from numba's cache) the step now, not on the first tick, where
        # a node would spend seconds in it with the graph waiting
        rk4_step(self.plant.kind, self.x.copy(), self.held, self.plant.params, self.dt, 1, new_work(self.plant.n_state),
                 np.empty(self.plant.n_output))

    @property
    def time(self) -> float:
        return self.k * self.dt

    def outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """(y_k, imu_k): plant outputs and one IMU sample at the current tick."""
        f = self.faults
        self._segment = flt.plant_row_at(self.k, f.plant_ticks, f.plant_rows, self._segment, self.p)
        flt.wind_at(self.k, f.wind, f.wind_columns, self.p)
        y = np.empty(self.plant.n_output)
        self.plant.evaluate(self.x, self._pending, self.p, self._xdot, y)
        imu = self.imu.sample(y[out.OUT_RATE_P:out.OUT_RATE_R + 1], y[out.OUT_FORCE_X:out.OUT_FORCE_Z + 1],
                              y[out.OUT_FLAP_FREQ], y[out.OUT_FLAP_PHASE], self.dt)
        imu_mod.imu_apply_faults(self.k, f.imu, imu, self._imu_held)
        return y, imu

    def advance(self, command: np.ndarray) -> np.ndarray:
        """Integrate to the next tick with ``command`` (or the previous one, with the
        one-tick delay); returns the command actually applied."""
        command = np.asarray(command, dtype=float)
        applied = command.copy() if self.delay == 0 else self._pending.copy()
        self._pending = command.copy() if self.delay == 1 else applied
        rk4_step(self.plant.kind, self.x, applied, self.p, self.dt, self.substeps, self._work, self._y_scratch)
        self.k += 1
        return applied


class MocapSide:
    """Motion capture of one run (the mocap node's numerics)."""

    def __init__(self, run: RunSpec) -> None:
        _, mocap_rng = run_seeds(run.seed)
        self.stream = MocapStream(run.mocap, mocap_rng, flt.mocap_table(run.faults))

    def push(self, t: float, y: np.ndarray) -> list[MocapSample]:
        return self.stream.push(t, y[out.OUT_POS_X:out.OUT_YAW + 1])


class PilotSide:
    """Set points of one run, with segments that end when the integrated gyro pitch
    reaches a threshold (the pilot node's numerics)."""

    def __init__(self, run: RunSpec, settings: EngineSettings, initial_pitch: float) -> None:
        self.dt = 1.0 / settings.control_rate_hz
        self.sp = run.setpoints
        self.events = [(tick_at(s, self.dt), tick_at(e, self.dt), th) for s, e, th in run.events]
        self.shift = 0
        self.next_event = 0
        self.gyro_pitch = initial_pitch

    def setpoint(self, k: int, gyro_q: float) -> dict[str, float]:
        self.gyro_pitch += gyro_q * self.dt
        idx = k + self.shift
        e = self.next_event
        while e < len(self.events) and idx >= self.events[e][1]:
            e += 1
        if e < len(self.events) and idx >= self.events[e][0]:
            start, end, threshold = self.events[e]
            if (threshold > 0 and self.gyro_pitch >= threshold) or (threshold < 0 and self.gyro_pitch <= threshold):
                self.shift += int(end) - idx
                idx = int(end)
                e += 1
        self.next_event = e
        return {name: float(self.sp[name][idx]) for name in ("pitch_sp", "dihedral_sp", "freq_sp", "mode")}


class AutopilotSide:
    """Attitude source, estimator and the Paparazzi loop of one run (the autopilot node)."""

    def __init__(self, run: RunSpec, settings: EngineSettings) -> None:
        self.params = run.autopilot
        self.dt = 1.0 / settings.control_rate_hz
        theta0 = float(run.initial_state[run.plant.state_names.index("theta")])
        self.mix = run.plant.mix
        self.n_input = run.plant.n_input
        self.state = ap.autopilot_initial_state(self.params, theta0)
        self.p = self.params.as_array()
        self.est_state = est.initial_state(theta0)
        self.est_p = self.params.estimator.as_array()
        self.source = ATTITUDE_SOURCES.index(self.params.attitude_source)
        self.mocap_pitch = theta0
        self.mode = float(run.setpoints["mode"][0])
        self.out = np.empty(ap.AUTOPILOT_OUT_SIZE)
        self.est_out = np.empty(est.EST_N_OUT)

    def step(self, y: np.ndarray, imu: np.ndarray, mocap: Sequence[MocapSample],
             setpoint: dict[str, float]) -> tuple[np.ndarray, dict[str, float]]:
        """Command for this tick from the truth ``y`` (used in truth mode only), the IMU
        sample, the mocap samples that arrived and the pilot set point."""
        gyro_q = float(imu[imu_mod.IMU_OUT_GYRO + 1])
        est.estimator_step(self.est_state, self.est_p, gyro_q, float(imu[imu_mod.IMU_OUT_ACCEL]),
                           float(imu[imu_mod.IMU_OUT_ACCEL + 2]), self.dt, self.est_out)
        for sample in mocap:
            self.mocap_pitch = float(sample.measurement[MOCAP_OUT_PITCH])
        if self.source == 0:
            theta_m, q_m = float(y[out.OUT_PITCH]), float(y[out.OUT_RATE_Q])
        elif self.source == 1:
            theta_m, q_m = self.mocap_pitch, gyro_q
        else:
            theta_m, q_m = float(self.est_out[est.EST_OUT_THETA]), float(self.est_out[est.EST_OUT_Q])
        mode = setpoint["mode"]
        if mode != MODE_OPEN_LOOP and self.mode == MODE_OPEN_LOOP:
            ap.autopilot_enter(self.state, theta_m)
        self.mode = mode
        ap.autopilot_step(self.state, self.p, setpoint["pitch_sp"], theta_m, q_m, self.dt, self.out)
        pitch_cmd = setpoint["dihedral_sp"] if mode == MODE_OPEN_LOOP else float(self.out[ap.AP_OUT_CMD])
        command = np.empty(self.n_input)
        self.mix(pitch_cmd, setpoint["freq_sp"], command)
        status = {"theta_ref": float(self.out[ap.AP_OUT_THETA_REF]), "q_ref": float(self.out[ap.AP_OUT_Q_REF]),
                  "a_ref": float(self.out[ap.AP_OUT_A_REF]), "cmd_raw": float(self.out[ap.AP_OUT_RAW_CMD]),
                  "cmd_filtered": float(self.out[ap.AP_OUT_CMD]), "cmd_saturated": float(self.out[ap.AP_OUT_SATURATED]),
                  "theta_meas": theta_m, "q_meas": q_m, "theta_est": float(self.est_out[est.EST_OUT_THETA]),
                  "q_est": float(self.est_out[est.EST_OUT_Q])}
        return command, status


@dataclass
class LockstepTrace:
    """What :func:`fly` recorded per tick (the signals the node graph publishes)."""

    states: np.ndarray      # (n_ticks, n_state) at the start of each tick
    outputs: np.ndarray     # (n_ticks, n_output)
    imu: np.ndarray         # (n_ticks, 6)
    commands: np.ndarray    # (n_ticks, n_input) applied over each tick
    status: dict[str, np.ndarray]


def fly(run: RunSpec, n_ticks: int, settings: EngineSettings = EngineSettings()) -> LockstepTrace:
    """The node-graph tick order, in one process: the reference the nodes must match."""
    plant = PlantSide(run, settings)
    mocap = MocapSide(run)
    pilot = PilotSide(run, settings, float(plant.x[run.plant.state_names.index("theta")]))
    autopilot = AutopilotSide(run, settings)
    states = np.empty((n_ticks, run.plant.n_state))
    outputs = np.empty((n_ticks, run.plant.n_output))
    imus = np.empty((n_ticks, imu_mod.IMU_N_OUT))
    commands = np.empty((n_ticks, run.plant.n_input))
    status: dict[str, list[float]] = {}
    # what the subscribers decode from the quaternions of /ground_truth and /mocap/odometry
    theta0 = float(plant.x[run.plant.state_names.index("theta")])
    truth_pitch = mocap_pitch = theta0
    for k in range(n_ticks):
        states[k] = plant.x
        y, imu = plant.outputs()
        sent = y.copy()
        sent[out.OUT_PITCH] = truth_pitch = transported_pitch(y[out.OUT_PITCH], truth_pitch)
        arrived = []
        for sample in mocap.push(plant.time, sent):
            m = sample.measurement.copy()
            m[MOCAP_OUT_PITCH] = mocap_pitch = continuous_pitch(m[MOCAP_OUT_QW], m[MOCAP_OUT_QY], mocap_pitch)
            arrived.append(sample._replace(measurement=m))
        setpoint = pilot.setpoint(k, float(imu[imu_mod.IMU_OUT_GYRO + 1]))
        command, st = autopilot.step(sent, imu, arrived, setpoint)
        for name, value in {**st, **setpoint}.items():
            status.setdefault(name, []).append(value)
        outputs[k], imus[k] = y, imu
        commands[k] = plant.advance(command)
    return LockstepTrace(states, outputs, imus, commands, {n: np.array(v) for n, v in status.items()})
