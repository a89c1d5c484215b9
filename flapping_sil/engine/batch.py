"""The closed-loop batch engine: N runs × K control ticks, the same kernels as the nodes.

One control tick k at t_k = k/rate (lockstep order; the plant node follows it too):

1. plant outputs y_k at x_k (body rates, specific force, pose, flapping state);
2. IMU sample at t_k; on-board attitude estimator update;
3. mocap exposures in (t_{k−1}, t_k], measured from the pose interpolated between the
   two ticks, become available ``latency`` after exposure;
4. attitude source (truth | mocap | estimator) → autopilot (reference, PD, filter) on
   the pilot set point at t_k, or the open-loop dihedral set point; a set-point segment
   with an event ends at the tick the integrated gyro pitch reaches its threshold, and
   the profile continues from the next segment (the set-point read index jumps ahead);
   entering closed loop from open loop starts the reference at the measured attitude;
5. the robot's mixer → actuator command, applied now or one tick later
   (``command_delay_ticks``), held over the period while the plant integrates to t_{k+1}.

A run's faults (:mod:`flapping_sil.engine.faults`) act at the start of the tick: the
plant's parameter vector of the segment in effect and the wind before step 1, the IMU
faults on the sample of step 2, the mocap faults on its schedule before the loop.

Runs are independent: the batch loops over them in parallel (numba prange), each with
its own parameters, set points and noise, so a run's result does not depend on which
batch it is in. The IMU's normals are drawn in the kernel from the run's own stream
(:mod:`flapping_sil.sensors.rng`); the mocap's low-rate noise is pre-drawn with its
schedule. The loop runs in chunks of ticks, which drive the progress bar.
"""

from __future__ import annotations

import math
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Sequence

import numba
import numpy as np
from tqdm import tqdm

from flapping_sil.autopilot import estimator as est
from flapping_sil.autopilot import paparazzi as ap
from flapping_sil.autopilot.pd import PD_P_KD, schedule_speed, scheduled_gain
from flapping_sil.engine import faults as flt
from flapping_sil.engine.results import Results
from flapping_sil.engine.setpoints import MODE_OPEN_LOOP
from flapping_sil.frames import continuous_pitch, transported_pitch
from flapping_sil.models import plant as out
from flapping_sil.models import kernels
from flapping_sil.models.kernels import rk4_step
from flapping_sil.models.plant import Plant
from flapping_sil.sensors import imu as imu_mod
from flapping_sil.sensors import mocap as mocap_mod
from flapping_sil.sensors.rng import NormalStream

ATTITUDE_SOURCES = ("truth", "mocap", "estimator")

# Per-tick recorded channels beyond the plant's states and outputs.
CONTROL_SIGNALS = (
    "pitch_sp", "dihedral_sp", "freq_sp", "mode",
    "theta_ref", "q_ref", "a_ref", "cmd_raw", "cmd_filtered", "cmd_saturated",
    "theta_meas", "q_meas",
    "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z",
    "theta_est", "q_est",
)
(C_PITCH_SP, C_DIH_SP, C_FREQ_SP, C_MODE, C_THETA_REF, C_Q_REF, C_A_REF, C_CMD_RAW,
 C_CMD_FILT, C_CMD_SAT, C_THETA_MEAS, C_Q_MEAS, C_GYRO, _, _, C_ACCEL, _, _, C_THETA_EST,
 C_Q_EST) = range(len(CONTROL_SIGNALS))
# Set-point array layout.
SETPOINT_NAMES = ("pitch_sp", "dihedral_sp", "freq_sp", "mode")
SP_PITCH, SP_DIH, SP_FREQ, SP_MODE = range(4)
# Per-run loop-carried state: integer pointers and float carries.
PTR_NEXT_EXPOSURE, PTR_NEXT_ARRIVAL, PTR_SP_SHIFT, PTR_EVENT, PTR_FAULT_SEGMENT = range(5)
CARRY_MOCAP_PITCH, CARRY_GYRO_PITCH, CARRY_MODE, CARRY_TRUTH_PITCH = range(4)
# Event table layout: set-point tick range of the segment and its threshold [rad].
EV_START, EV_END, EV_THRESHOLD = range(3)


@dataclass(frozen=True)
class RunSpec:
    """Everything one closed-loop run needs; ``metadata`` travels to the results."""

    plant: Plant
    autopilot: Any                     # flapping_sil.autopilot.paparazzi.AutopilotParams
    imu: imu_mod.ImuParams
    mocap: mocap_mod.MocapParams
    setpoints: Mapping[str, np.ndarray]  # pitch_sp, dihedral_sp, freq_sp, mode on the tick grid
    initial_state: np.ndarray
    seed: int
    metadata: Mapping[str, Any] = field(default_factory=dict)
    # (start, end, threshold [rad]) in run time [s]: set-point segments that end early
    # when the integrated gyro pitch reaches the threshold.
    events: Sequence[tuple[float, float, float]] = ()
    faults: Sequence[flt.Fault] = ()      # injected faults (flapping_sil.engine.faults)
    # K_D scheduled over the body speed |(u, w)| (speeds [m/s] increasing, K_D [s]), as the
    # scheduled_pd controller flies it: the PD's K_D set every tick; None: the fixed K_D
    kd_schedule: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class EngineSettings:
    """Settings shared by every run of a batch."""

    control_rate_hz: float = 512.0
    substeps: int = 1
    command_delay_ticks: int = 0
    record_every: int = 1
    chunk_ticks: int = 512
    # numpy asks Linux for transparent huge pages for every array of 4 MB or more. On a
    # VM such as the CI machine the first touch of a huge page costs far more than that
    # of 512 small ones (480 MB: 1.2-5.5 s against 0.25 s, measured), and a batch's arrays
    # are written once: so by default the engine's own arrays are made without that advice.
    huge_pages: bool = False

    def __post_init__(self) -> None:
        if not (self.control_rate_hz > 0 and math.isfinite(self.control_rate_hz)):
            raise ValueError(f"control_rate_hz must be positive, got {self.control_rate_hz}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")
        if self.command_delay_ticks not in (0, 1):
            raise ValueError(f"command_delay_ticks must be 0 or 1, got {self.command_delay_ticks}")
        if self.record_every < 1 or self.chunk_ticks < 1:
            raise ValueError("record_every and chunk_ticks must be >= 1")


def run_seeds(seed: int) -> tuple[NormalStream, np.random.Generator]:
    """The IMU's normal stream and the mocap's generator of a run (independent children
    of one seed). The IMU's normals are drawn inside the kernels (high rate), the mocap's
    with numpy when its schedule is made (low rate)."""
    imu_seq, mocap_seq = np.random.SeedSequence(seed).spawn(2)
    return NormalStream(imu_seq), np.random.default_rng(mocap_seq)


def simulate(runs: Sequence[RunSpec], n_ticks: int, settings: EngineSettings = EngineSettings(),
             progress: bool | None = None) -> Results:
    """Fly every run for ``n_ticks`` control ticks; return the recorded signals."""
    with _page_advice(settings.huge_pages):
        return _simulate(runs, n_ticks, settings, progress)


@contextmanager
def _page_advice(huge: bool) -> Iterator[None]:
    """numpy's huge-page advice for the arrays allocated inside (process-wide while it lasts)."""
    setter = getattr(np._core.multiarray, "_set_madvise_hugepage", None)
    if setter is None:                 # a numpy without the switch: its default
        yield
        return
    previous = setter(huge)
    try:
        yield
    finally:
        setter(previous)


def _simulate(runs: Sequence[RunSpec], n_ticks: int, settings: EngineSettings, progress: bool | None) -> Results:
    if not runs:
        raise ValueError("simulate() needs at least one run")
    plant0 = runs[0].plant
    n_runs = len(runs)
    dt = 1.0 / settings.control_rate_hz
    duration = n_ticks * dt
    n_events = max(len(r.events) for r in runs)
    events = np.full((n_runs, max(n_events, 1), 3), np.inf)
    n_sp = n_ticks
    if plant0.kind not in kernels.KINDS:
        raise ValueError(f"plant {plant0.name!r} has no compiled kernels: register it in flapping_sil.models.kernels")
    for i, r in enumerate(runs):
        if r.plant.kind != plant0.kind:
            raise ValueError("all runs of one batch must use the same plant model")
        for j, (start, end, threshold) in enumerate(r.events):
            events[i, j] = (tick_at(start, dt), tick_at(end, dt), threshold)
        # an event that fires early makes the run read set points further ahead
        need = n_ticks + int(sum(events[i, j, EV_END] - events[i, j, EV_START] for j in range(len(r.events))))
        n_sp = max(n_sp, need)
        for name in ("pitch_sp", "dihedral_sp", "freq_sp", "mode"):
            if len(r.setpoints[name]) < need:
                raise ValueError(f"run {r.metadata}: set point '{name}' has {len(r.setpoints[name])} "
                                 f"samples, fewer than the {need} ticks the run may read")

    plant_p = np.stack([r.plant.params for r in runs])
    ap_p = np.stack([r.autopilot.as_array() for r in runs])
    est_p = np.stack([r.autopilot.estimator.as_array() for r in runs])
    imu_p = np.stack([r.imu.as_array() for r in runs])
    mocap_p = np.stack([r.mocap.as_array() for r in runs])
    source = np.array([ATTITUDE_SOURCES.index(r.autopilot.attitude_source) for r in runs], dtype=np.int64)
    # Runs holding the same set-point arrays (the seeds or repeats of one variant) share
    # one table: 1000 runs of one profile need 32 KB here, not 130 MB.
    table_of: dict[tuple[int, ...], int] = {}
    sp_row = np.empty(n_runs, dtype=np.int64)
    profiles: list[RunSpec] = []
    for i, r in enumerate(runs):
        key = tuple(id(r.setpoints[name]) for name in SETPOINT_NAMES)
        if key not in table_of:
            table_of[key] = len(profiles)
            profiles.append(r)
        sp_row[i] = table_of[key]
    sp = np.empty((len(profiles), n_sp, 4))
    for i, r in enumerate(profiles):
        for col, name in enumerate(SETPOINT_NAMES):
            values = np.asarray(r.setpoints[name], dtype=float)
            sp[i, :, col] = values[:n_sp] if len(values) >= n_sp else np.resize(values, n_sp)

    x = np.stack([np.asarray(r.initial_state, dtype=float) for r in runs])
    ap_state = np.stack([ap.autopilot_initial_state(r.autopilot, float(r.initial_state[_pitch_index(r.plant)]))
                         for r in runs])
    est_state = np.stack([est.initial_state(float(r.initial_state[_pitch_index(r.plant)]))
                          for r in runs])
    generators = [run_seeds(r.seed) for r in runs]
    imu_state = np.stack([imu_mod.initial_state(r.imu, imu_mod.draw_initial_normals(g[0]))
                          for r, g in zip(runs, generators)])
    # each run's IMU stream, advanced in place by the kernels (init normals already drawn)
    imu_rng = np.stack([g[0].state for g in generators])
    n_exp = max(len(mocap_mod.exposure_times(r.mocap, duration)) for r in runs)
    exposure = np.full((n_runs, n_exp), np.inf)
    arrival = np.full((n_runs, n_exp), np.inf)
    dropped = np.ones((n_runs, n_exp), dtype=np.bool_)
    # the large per-exposure arrays are written once each (first touch is what costs
    # here), and each run's schedule is dropped once copied
    mocap_noise = np.empty((n_runs, n_exp, mocap_mod.MOCAP_N_NOISE))
    compiled = [flt.compile_faults(r.faults, r.plant, dt) for r in runs]
    for i, (r, g) in enumerate(zip(runs, generators)):
        s = mocap_mod.apply_mocap_faults(mocap_mod.mocap_schedule(r.mocap, duration, g[1]), compiled[i].mocap)
        j = len(s.exposure_times)
        exposure[i, :j], arrival[i, :j], dropped[i, :j], mocap_noise[i, :j] = (
            s.exposure_times, s.arrival_times, s.dropped, s.noise)
        mocap_noise[i, j:] = 0.0
    mocap_out = np.empty((n_runs, n_exp, mocap_mod.MOCAP_N_OUT))      # the kernel writes every row it reaches

    n_rec = (n_ticks + settings.record_every - 1) // settings.record_every
    n_state, n_y = plant0.n_state, plant0.n_output
    rec = np.empty((n_runs, n_rec, n_state + n_y + plant0.n_input + len(CONTROL_SIGNALS)))
    # Loop-carried per-run state beyond the components' (layouts PTR_*, CARRY_*).
    y_prev = np.empty((n_runs, n_y))
    # The command held before the first tick: the initial dihedral, the first thrust set point.
    cmd_pending = np.empty((n_runs, plant0.n_input))
    dih = plant0.state_names.index("dihedral")
    for i in range(n_runs):
        plant0.mix(float(x[i, dih]), float(sp[sp_row[i], 0, SP_FREQ]), cmd_pending[i])
    # the fault tables of every run, padded to the longest (a padded row never acts)
    f_ticks = _stacked([c.plant_ticks for c in compiled], np.iinfo(np.int64).max, np.int64)
    f_rows = _stacked([c.plant_rows for c in compiled], 0.0)
    f_wind = _stacked([c.wind for c in compiled], np.inf)
    f_wind_cols = np.stack([c.wind_columns for c in compiled])
    f_imu = _stacked([c.imu for c in compiled], np.inf)
    imu_held = np.zeros((n_runs, imu_mod.IMU_N_OUT))
    # K_D schedules: (speed, K_D) rows per run and how many (0: fixed K_D)
    kd_count = np.array([0 if r.kd_schedule is None else len(r.kd_schedule[0]) for r in runs], dtype=np.int64)
    kd_table = np.zeros((n_runs, max(1, int(kd_count.max())), 2))
    for i, r in enumerate(runs):
        if r.kd_schedule is not None:
            speeds, gains = (np.asarray(a, dtype=float) for a in r.kd_schedule)
            if speeds.shape != gains.shape or speeds.ndim != 1 or not speeds.size or np.any(np.diff(speeds) <= 0):
                raise ValueError(f"run {r.metadata}: kd_schedule needs as many K_D as speeds, speeds increasing")
            kd_table[i, :speeds.size, 0], kd_table[i, :speeds.size, 1] = speeds, gains
    pointers = np.zeros((n_runs, 5), dtype=np.int64)
    pointers[:, PTR_FAULT_SEGMENT] = -1
    carry = np.zeros((n_runs, 4))
    carry[:, CARRY_MOCAP_PITCH] = x[:, _pitch_index(plant0)]
    carry[:, CARRY_GYRO_PITCH] = x[:, _pitch_index(plant0)]
    carry[:, CARRY_MODE] = sp[sp_row, 0, SP_MODE]
    carry[:, CARRY_TRUTH_PITCH] = x[:, _pitch_index(plant0)]

    bar = _progress(n_ticks * n_runs, progress)
    k0 = 0
    while k0 < n_ticks:
        k1 = min(n_ticks, k0 + settings.chunk_ticks)
        _run_chunk(plant0.kind, k0, k1, dt, settings.substeps, settings.command_delay_ticks, settings.record_every,
               x, plant_p, ap_state, ap_p, est_state, est_p, source, imu_state, imu_p, imu_rng,
               exposure, arrival, dropped, mocap_noise, mocap_p, mocap_out, sp, sp_row, events,
               y_prev, cmd_pending, pointers, carry, rec, f_ticks, f_rows, f_wind, f_wind_cols, f_imu, imu_held,
               kd_table, kd_count)
        if bar is not None:
            bar.update((k1 - k0) * n_runs)
        k0 = k1
    if bar is not None:
        bar.close()
    for i in range(n_runs):                      # exposures after the last tick: no measurement
        mocap_out[i, pointers[i, PTR_NEXT_EXPOSURE]:] = np.nan

    names = (tuple(plant0.state_names) + tuple(f"y_{n}" for n in plant0.output_names)
             + tuple(f"cmd_{n}" for n in plant0.input_names) + CONTROL_SIGNALS)
    time = np.arange(n_rec) * settings.record_every * dt
    mocap = {"stamp": exposure, "arrival": arrival, "valid": ~dropped & np.isfinite(exposure),
             "measurement": mocap_out}
    return Results(time=time, names=names, data=rec, mocap=mocap,
                   metadata=[dict(r.metadata, seed=r.seed) for r in runs], settings=settings)


def _stacked(tables: Sequence[np.ndarray], fill: float, dtype=np.float64) -> np.ndarray:
    """Per-run tables (rows × ...) as one array, each padded with ``fill`` rows."""
    n = max(1, max(t.shape[0] for t in tables))
    out = np.full((len(tables), n) + tables[0].shape[1:], fill, dtype=dtype)
    for i, t in enumerate(tables):
        out[i, :t.shape[0]] = t
    return out


def tick_at(t: float, dt: float) -> int:
    """Index of the first control tick at or after time ``t``."""
    return max(0, math.ceil(t / dt - 1e-9))


def _pitch_index(plant: Plant) -> int:
    return plant.state_names.index("theta")


def _progress(total: int, enabled: bool | None):
    """A tqdm bar for long batches (auto: only when attached to a terminal)."""
    if enabled is False or (enabled is None and not sys.stderr.isatty()):
        return None
    return tqdm(total=total, unit="run-tick", unit_scale=True, desc="simulating", leave=False)


@numba.njit(parallel=True, nogil=True, cache=True)
def _run_chunk(kind, k0, k1, dt, n_sub, delay, record_every,
               x, plant_p, ap_state, ap_p, est_state, est_p, source, imu_state, imu_p, imu_rng,
               exposure, arrival, dropped, mocap_noise, mocap_p, mocap_out, sp, sp_row, events,
               y_prev, cmd_pending, pointers, carry, rec, f_ticks, f_rows, f_wind, f_wind_cols, f_imu, imu_held,
               kd_table, kd_count):
    """Ticks k0..k1-1 of every run, in parallel over runs."""
    cfg = (dt, n_sub, delay, record_every)
    for r in numba.prange(x.shape[0]):
        scratch = _new_scratch(x.shape[1], y_prev.shape[1], cmd_pending.shape[1])
        # The run's rows, taken once per chunk: a view made inside the tick would cost an
        # atomic reference-count update on the shared parent array, both threads hammering
        # the same cache line, every tick (measured: a third of the loop's time).
        rows = (x[r], plant_p[r], ap_state[r], ap_p[r], est_state[r], est_p[r], imu_state[r], imu_p[r],
                imu_rng[r], mocap_p[r], y_prev[r], cmd_pending[r],
                f_ticks[r], f_rows[r], f_wind[r], f_wind_cols[r], f_imu[r], imu_held[r],
                kd_table[r, :, 0], kd_table[r, :, 1], kd_count[r])
        _ticks(kind, k0, k1, r, cfg, rows, source, exposure, arrival, dropped, mocap_noise, mocap_out,
               sp[sp_row[r]], events, pointers, carry, rec, scratch)


@numba.njit
def _new_scratch(n_state, n_y, n_cmd):
    """Per-run scratch: work (5, n_state), y, y_scratch, cmd, ap_out, est_out, imu_out,
    mocap measurement, new command, the IMU sample's normals, the views the IMU and the
    output evaluation use every tick (made once, see _run_chunk), and the pose the mocap
    sees."""
    work = np.empty((5, n_state))
    y = np.empty(n_y)
    return (work, y, np.empty(n_y), np.empty(n_cmd),
            np.empty(ap.AUTOPILOT_OUT_SIZE), np.empty(est.EST_N_OUT), np.empty(imu_mod.IMU_N_OUT),
            np.empty(mocap_mod.MOCAP_N_OUT), np.empty(n_cmd), np.empty(imu_mod.IMU_N_NOISE),
            y[out.OUT_RATE_P:out.OUT_RATE_R + 1], y[out.OUT_FORCE_X:out.OUT_FORCE_Z + 1], work[0],
            np.empty(out.OUT_YAW - out.OUT_POS_X + 1))


@numba.njit(inline="always", cache=True)
def _ticks(kind, k0, k1, r, cfg, rows, source, exposure, arrival, dropped, mocap_noise, mocap_out, sp, events,
           pointers, carry, rec, scratch):
    """Control ticks k0..k1-1 of run ``r`` (module docstring, steps 1-5) on its set-point
    table ``sp`` (ticks × SP_*). The loop is in here, not around a call, so the arrays
    are bound once per chunk, not once per tick."""
    dt, n_sub, delay, record_every = cfg
    (x, p, ap_state, ap_p, est_state, est_p, imu_state, imu_p, imu_rng, mocap_p, y_prev, cmd_pending,
     f_ticks, f_rows, f_wind, f_wind_cols, f_imu, imu_held, kd_speeds, kd_gains, kd_n) = rows
    (work, y, y_scratch, cmd, ap_out, est_out, imu_out, mocap_meas, cmd_new, imu_z,
     y_rates, y_force, xdot, pose) = scratch
    for k in range(k0, k1):
        t = k * dt

        # 0. the plant faults in effect over this tick, and the wind
        pointers[r, PTR_FAULT_SEGMENT] = flt.plant_row_at(k, f_ticks, f_rows, pointers[r, PTR_FAULT_SEGMENT], p)
        flt.wind_at(k, f_wind, f_wind_cols, p)

        # 1. plant outputs at t_k (independent of the command being applied); the pitch
        # the mocap and a truth-fed autopilot read crosses a topic as a quaternion.
        kernels.evaluate(kind, x, cmd_pending, p, xdot, y)
        pitch_sent = transported_pitch(y[out.OUT_PITCH], carry[r, CARRY_TRUTH_PITCH])
        carry[r, CARRY_TRUTH_PITCH] = pitch_sent
        pose[:] = y[out.OUT_POS_X:out.OUT_YAW + 1]
        pose[out.OUT_PITCH - out.OUT_POS_X] = pitch_sent
        if k == 0:
            y_prev[:] = y
            y_prev[out.OUT_PITCH] = pitch_sent

        # 2. IMU sample and on-board estimate.
        imu_mod.imu_sample_drawn(imu_state, imu_rng, imu_z, y_rates, y_force, y[out.OUT_FLAP_FREQ],
                                 y[out.OUT_FLAP_PHASE], dt, imu_p, imu_out)
        imu_mod.imu_apply_faults(k, f_imu, imu_out, imu_held)
        est.estimator_step(est_state, est_p, imu_out[imu_mod.IMU_OUT_GYRO + 1],
                           imu_out[imu_mod.IMU_OUT_ACCEL], imu_out[imu_mod.IMU_OUT_ACCEL + 2], dt, est_out)

        # 3. mocap exposures in (t_{k-1}, t_k], and the newest sample that has arrived.
        j = pointers[r, PTR_NEXT_EXPOSURE]
        t_prev = (k - 1) * dt if k > 0 else t
        while j < exposure.shape[1] and exposure[r, j] <= t:
            mocap_mod.mocap_measure(y_prev[out.OUT_POS_X:out.OUT_YAW + 1], pose,
                                    t_prev, t, exposure[r, j], mocap_noise[r, j], mocap_p, mocap_meas)
            if dropped[r, j]:
                mocap_out[r, j, :] = np.nan
            else:
                mocap_out[r, j, :] = mocap_meas
            j += 1
        pointers[r, PTR_NEXT_EXPOSURE] = j
        a = pointers[r, PTR_NEXT_ARRIVAL]
        while a < j and arrival[r, a] <= t:
            if not dropped[r, a]:
                carry[r, CARRY_MOCAP_PITCH] = continuous_pitch(mocap_out[r, a, mocap_mod.MOCAP_OUT_QW],
                                                               mocap_out[r, a, mocap_mod.MOCAP_OUT_QY],
                                                               carry[r, CARRY_MOCAP_PITCH])
            a += 1
        pointers[r, PTR_NEXT_ARRIVAL] = a

        # 4. set point (with early-ending segments), attitude source and autopilot.
        carry[r, CARRY_GYRO_PITCH] += imu_out[imu_mod.IMU_OUT_GYRO + 1] * dt
        idx = k + pointers[r, PTR_SP_SHIFT]
        e = pointers[r, PTR_EVENT]
        while e < events.shape[1] and idx >= events[r, e, EV_END]:
            e += 1                                  # segment over without its event
        if e < events.shape[1] and idx >= events[r, e, EV_START]:
            threshold = events[r, e, EV_THRESHOLD]
            turned = carry[r, CARRY_GYRO_PITCH]
            if (threshold > 0.0 and turned >= threshold) or (threshold < 0.0 and turned <= threshold):
                pointers[r, PTR_SP_SHIFT] += int(events[r, e, EV_END]) - idx
                idx = int(events[r, e, EV_END])
                e += 1
        pointers[r, PTR_EVENT] = e
        if source[r] == 0:
            theta_m = pitch_sent
            q_m = y[out.OUT_RATE_Q]
        elif source[r] == 1:
            theta_m = carry[r, CARRY_MOCAP_PITCH]
            q_m = imu_out[imu_mod.IMU_OUT_GYRO + 1]
        else:
            theta_m = est_out[est.EST_OUT_THETA]
            q_m = est_out[est.EST_OUT_Q]
        mode = sp[idx, SP_MODE]
        if mode != MODE_OPEN_LOOP and carry[r, CARRY_MODE] == MODE_OPEN_LOOP:
            ap.autopilot_enter(ap_state, theta_m)
        carry[r, CARRY_MODE] = mode
        if kd_n > 0:              # scheduled_pd: K_D at this tick's true speed
            ap_p[ap.AP_P_PD + PD_P_KD] = scheduled_gain(schedule_speed(y[out.OUT_VEL_U], y[out.OUT_VEL_W]),
                                                        kd_speeds, kd_gains, kd_n)
        ap.autopilot_step(ap_state, ap_p, sp[idx, SP_PITCH], theta_m, q_m, dt, ap_out)
        pitch_cmd = sp[idx, SP_DIH] if mode == MODE_OPEN_LOOP else ap_out[ap.AP_OUT_CMD]

        # 5. mixer and the command applied over [t_k, t_{k+1}).
        kernels.mix(kind, pitch_cmd, sp[idx, SP_FREQ], cmd_new)
        if delay == 0:
            cmd[:] = cmd_new
        else:
            cmd[:] = cmd_pending
        if k % record_every == 0:
            row = rec[r, k // record_every]
            n_s = x.shape[0]
            n_y = y.shape[0]
            n_c = cmd.shape[0]
            row[:n_s] = x
            row[n_s:n_s + n_y] = y
            row[n_s + n_y:n_s + n_y + n_c] = cmd
            c = row[n_s + n_y + n_c:]
            c[C_PITCH_SP] = sp[idx, SP_PITCH]
            c[C_DIH_SP] = sp[idx, SP_DIH]
            c[C_FREQ_SP] = sp[idx, SP_FREQ]
            c[C_MODE] = mode
            c[C_THETA_REF] = ap_out[ap.AP_OUT_THETA_REF]
            c[C_Q_REF] = ap_out[ap.AP_OUT_Q_REF]
            c[C_A_REF] = ap_out[ap.AP_OUT_A_REF]
            c[C_CMD_RAW] = ap_out[ap.AP_OUT_RAW_CMD]
            c[C_CMD_FILT] = ap_out[ap.AP_OUT_CMD]
            c[C_CMD_SAT] = ap_out[ap.AP_OUT_SATURATED]
            c[C_THETA_MEAS] = theta_m
            c[C_Q_MEAS] = q_m
            for i in range(3):
                c[C_GYRO + i] = imu_out[imu_mod.IMU_OUT_GYRO + i]
                c[C_ACCEL + i] = imu_out[imu_mod.IMU_OUT_ACCEL + i]
            c[C_THETA_EST] = est_out[est.EST_OUT_THETA]
            c[C_Q_EST] = est_out[est.EST_OUT_Q]
        cmd_pending[:] = cmd_new if delay == 1 else cmd
        y_prev[:] = y
        y_prev[out.OUT_PITCH] = pitch_sent
        rk4_step(kind, x, cmd, p, dt, n_sub, work, y_scratch)

