"""OptiTrack-like motion capture: pose samples at fixed exposure times, late and sometimes lost.

Timing. Exposure ``j`` (mid-exposure, what NatNet's ``CameraMidExposureTimestamp``
marks) happens at ``t_j = phase_s + j / rate_hz`` (j = 0, 1, …); its sample is stamped
with ``t_j`` and becomes available at ``t_j + latency_s``. Samples are measured from the
true pose linearly interpolated between the two control ticks that bracket ``t_j``.

Measurement. Pose = world position (x, y, z) and attitude as Euler angles
(roll φ, pitch θ, yaw ψ; body-to-world R = Rz(ψ)·Ry(θ)·Rx(φ)), i.e. the plant outputs
``OUT_POS_X … OUT_YAW`` (layout ``MOCAP_POSE_*``). Each sample adds independent
Gaussian noise: ``position_noise_std`` to x, y, z and ``attitude_noise_std`` to φ, θ, ψ,
then gives the orientation quaternion of the *noisy* angles as well, so the Euler
and quaternion outputs agree exactly. The pitch channel keeps the true θ's branch
(unwrapped: a 360° flip reads 2π, the quaternion then flips sign, which is the same
rotation). Additive Euler-angle noise is isotropic only away from θ = ±90°; near
there roll and yaw noise turn about nearly the same axis. For a longitudinal
flight (φ = ψ = 0) the θ channel is exact to first order either way.

No twist. OptiTrack/NatNet deliver pose only; the velocity the Nimble gets from the
mocap is differentiated downstream (Paparazzi's natnet2ivy), and the 30 Hz datalink
stage belongs there too. So this sensor gives no velocity; a node publishing
nav_msgs/Odometry should fill the twist from its own differencing stage (or leave it
zero and say so in its covariance), never from the true state.

Dropouts: a Gilbert–Elliott channel in its Gilbert form — two-state Markov chain,
Good (sample delivered) and Bad (sample lost). With stationary loss fraction
π = ``dropout_probability`` and mean burst (run of lost samples) length
L = ``mean_burst_length``::

    p_bg = P(Bad → Good)  = 1 / L                  (bursts are geometric with mean L)
    p_gb = P(Good → Bad)  = π p_bg / (1 − π) = π / (L (1 − π))   (so π = p_gb/(p_gb+p_bg))

which needs p_gb ≤ 1, i.e. π ≤ L / (1 + L). The chain starts in its stationary
distribution (sample 0 lost with probability π).

Randomness: ``MOCAP_N_NOISE`` = 7 standard normals per exposure, from the mocap's own
Generator, columns ``[x, y, z, roll, pitch, yaw, dropout]``. The chain consumes the last
one through the normal CDF Φ: a transition of probability P happens when z < Φ⁻¹(P)
(P(z < Φ⁻¹(P)) = P exactly), so every random number is a standard normal and a block
of (J, 7) equals J per-sample draws. Dropped samples still consume their 7 normals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import NamedTuple

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import ConfigError, build, load_yaml, param
from flapping_sil.sensors.noise import check_fields, draw_standard_normals, require_generator

__all__ = [
    "MocapParams", "MocapSchedule", "MocapSample", "MocapStream", "apply_mocap_faults", "load_mocap_params",
    "mocap_fault_effect",
    "gilbert_elliott_transitions", "noise_per_sample", "exposure_time", "mocap_schedule",
    "mocap_measure", "mocap_measure_schedule", "white_noise_std",
]

# Parameter vector layout (MocapParams.as_array).
(MOCAP_P_RATE, MOCAP_P_LATENCY, MOCAP_P_PHASE, MOCAP_P_POS_STD, MOCAP_P_ATT_STD,
 MOCAP_P_DROP_PROB, MOCAP_P_BURST, MOCAP_P_GOOD_TO_BAD, MOCAP_P_BAD_TO_GOOD) = range(9)
MOCAP_N_PARAMS = 9

# True-pose input layout (= plant outputs OUT_POS_X .. OUT_YAW).
MOCAP_POSE_X, MOCAP_POSE_Y, MOCAP_POSE_Z = 0, 1, 2
MOCAP_POSE_ROLL, MOCAP_POSE_PITCH, MOCAP_POSE_YAW = 3, 4, 5
MOCAP_N_POSE = 6

# Measurement output layout.
MOCAP_OUT_X, MOCAP_OUT_Y, MOCAP_OUT_Z = 0, 1, 2            # world position [m]
MOCAP_OUT_ROLL, MOCAP_OUT_PITCH, MOCAP_OUT_YAW = 3, 4, 5   # Euler angles (ZYX) [rad]
MOCAP_OUT_QX, MOCAP_OUT_QY, MOCAP_OUT_QZ, MOCAP_OUT_QW = 6, 7, 8, 9  # geometry_msgs order
MOCAP_N_OUT = 10

# Fault windows (flapping_sil.engine.faults): start, end [s of exposure time], kind, extra latency [s].
MOCAP_FAULT_DROPOUT = 0
MOCAP_FAULT_LATENCY = 1
MOCAP_FAULT_WIDTH = 4

# Standard normals per exposure (columns of MocapSchedule.noise).
MOCAP_Z_POS = 0        # 0..2: position x, y, z
MOCAP_Z_ATT = 3        # 3..5: roll, pitch, yaw
MOCAP_Z_DROPOUT = 6    # Gilbert-Elliott chain
MOCAP_N_NOISE = 7


def gilbert_elliott_transitions(dropout_probability: float, mean_burst_length: float) -> tuple[float, float]:
    """(p_gb, p_bg) of the two-state chain with stationary loss π and mean burst L.

    p_bg = 1/L, p_gb = π / (L (1 − π)); ValueError if π ∉ [0, 1), L < 1 or p_gb > 1.
    """
    pi, burst = float(dropout_probability), float(mean_burst_length)
    if not 0.0 <= pi < 1.0:
        raise ValueError(f"dropout_probability must be in [0, 1), got {pi!r}")
    if not burst >= 1.0:
        raise ValueError(f"mean_burst_length must be >= 1 sample, got {burst!r}")
    p_bg = 1.0 / burst
    p_gb = pi / (burst * (1.0 - pi))
    if p_gb > 1.0 + 1e-12:  # the boundary π = L/(1+L) itself is allowed (rounding)
        raise ValueError(
            f"dropout_probability {pi} with mean_burst_length {burst} needs "
            f"P(good->bad) = {p_gb:.4g} > 1; need dropout_probability <= L/(1+L) = "
            f"{burst / (1.0 + burst):.4g}")
    return min(p_gb, 1.0), p_bg


@dataclass(frozen=True)
class MocapParams:
    """Motion-capture timing, noise and dropout model, SI units (defaults: Cyberzoo)."""

    rate_hz: float = param(
        200.0, unit="Hz", lo=0.0, lo_open=True, hi=10000.0,
        doc="exposure rate (TU Delft Cyberzoo OptiTrack: 200 Hz; large hall: 120 Hz)")
    latency_s: float = param(
        0.006, unit="s", lo=0.0, hi=1.0,
        doc="mid-exposure to availability: ~1 frame of camera latency (5 ms at 200 Hz) "
            "+ ~1 ms solve/stream/network (assumption)")
    phase_s: float = param(
        0.0, unit="s", lo=0.0, hi=3600.0,
        doc="time of the first exposure after the run start")
    position_noise_std: float = param(
        2.0e-4, unit="m", lo=0.0, hi=1.0,
        doc="white noise std per position axis (assumption: 0.2 mm, well-calibrated volume)")
    attitude_noise_std: float = param(
        1.0e-3, unit="rad", lo=0.0, hi=1.0,
        doc="white noise std per Euler angle (assumption: ~0.06 deg for a ~0.1 m marker set)")
    dropout_probability: float = param(
        0.01, unit="", lo=0.0, hi=1.0, hi_open=True,
        doc="stationary fraction of lost samples pi (Gilbert-Elliott); needs pi <= L/(1+L)")
    mean_burst_length: float = param(
        3.0, unit="samples", lo=1.0, hi=1.0e6,
        doc="mean number of consecutive lost samples L (>= 1)")

    def __post_init__(self) -> None:
        check_fields(self)

    def validate(self, source: str, prefix: str = "") -> tuple[float, float]:
        """Cross-field check (called by config.build): the chain must be realisable.

        Returns (p_gb, p_bg); raises ConfigError on ``dropout_probability`` otherwise.
        """
        try:
            return gilbert_elliott_transitions(self.dropout_probability, self.mean_burst_length)
        except ValueError as exc:
            raise ConfigError(source, f"{prefix}dropout_probability", str(exc)) from None

    @property
    def period_s(self) -> float:
        """Exposure interval 1/rate_hz [s]."""
        return 1.0 / self.rate_hz

    @property
    def transition_probabilities(self) -> tuple[float, float]:
        """(p_gb, p_bg) = (P(good→bad), P(bad→good)) per sample (ConfigError if infeasible)."""
        return self.validate(type(self).__name__)

    def as_array(self) -> np.ndarray:
        """Float64 parameter vector, indexed by the ``MOCAP_P_*`` constants."""
        p_gb, p_bg = self.transition_probabilities
        return np.array([
            self.rate_hz, self.latency_s, self.phase_s, self.position_noise_std,
            self.attitude_noise_std, self.dropout_probability, self.mean_burst_length,
            p_gb, p_bg,
        ], dtype=np.float64)


def load_mocap_params(path: str | Path) -> MocapParams:
    """Read a :class:`MocapParams` YAML file (flat mapping of field names, SI units).

    Unknown keys and invalid values raise :class:`flapping_sil.config.ConfigError`
    naming the file and key.
    """
    return build(MocapParams, load_yaml(path), str(path))


def noise_per_sample(params: MocapParams | None = None) -> int:
    """Standard normals one exposure consumes (7, whatever the parameters)."""
    return MOCAP_N_NOISE


def white_noise_std(params: MocapParams) -> tuple[float, float]:
    """(position std [m], attitude std [rad]) — for the pose covariance of a message."""
    return params.position_noise_std, params.attitude_noise_std


def exposure_time(params: MocapParams, j: int) -> float:
    """Mid-exposure time of exposure ``j``: phase_s + j / rate_hz (the one formula used)."""
    return params.phase_s + j / params.rate_hz


def _chain_thresholds(params: MocapParams) -> tuple[float, float, float]:
    """Φ⁻¹ of (π, p_gb, p_bg): z below the threshold means 'lost at start', 'go bad', 'recover'."""
    p_gb, p_bg = params.transition_probabilities
    return _probit(params.dropout_probability), _probit(p_gb), _probit(p_bg)


def _probit(p: float) -> float:
    """Φ⁻¹(p), ±inf at 0 and 1 (the standard library's; scipy.special would add 0.3 s to
    every mocap node's start-up for three numbers)."""
    if p <= 0.0:
        return -math.inf
    if p >= 1.0:
        return math.inf
    return NormalDist().inv_cdf(p)


@njit
def _chain_step(first, was_lost, z, c_start, c_gb, c_bg):
    """Next state (True = lost) of the Gilbert chain driven by one standard normal."""
    if first:
        return z < c_start
    if was_lost:
        return not (z < c_bg)
    return z < c_gb


@njit
def _chain_run(z, c_start, c_gb, c_bg, lost):
    was_lost = False
    for j in range(z.shape[0]):
        was_lost = _chain_step(j == 0, was_lost, z[j], c_start, c_gb, c_bg)
        lost[j] = was_lost


class MocapSchedule(NamedTuple):
    """Precomputed exposure timing, dropouts and normals of one run (read-only arrays).

    exposure_times (J,) mid-exposure stamps; arrival_times (J,) = exposure + latency;
    dropped (J,) bool; noise (J, 7) standard normals (columns ``MOCAP_Z_*``).
    """

    exposure_times: np.ndarray
    arrival_times: np.ndarray
    dropped: np.ndarray
    noise: np.ndarray


def exposure_times(params: MocapParams, duration_s: float) -> np.ndarray:
    """The exposure times ``≤ duration_s`` of a run starting at t = 0 (no randomness)."""
    duration_s = float(duration_s)
    if not (math.isfinite(duration_s) and duration_s >= 0.0):
        raise ValueError(f"duration_s must be finite and >= 0, got {duration_s!r}")
    if duration_s >= params.phase_s:
        n_max = int(math.floor((duration_s - params.phase_s) * params.rate_hz)) + 2
    else:
        n_max = 0
    times = params.phase_s + np.arange(n_max, dtype=np.int64) / params.rate_hz
    return np.ascontiguousarray(times[times <= duration_s])


def mocap_schedule(params: MocapParams, duration_s: float, rng: np.random.Generator) -> MocapSchedule:
    """All exposures with ``exposure_time ≤ duration_s`` of a run starting at t = 0.

    Draws ``(J, 7)`` standard normals from ``rng`` (the mocap's own generator) in one
    block; the dropout chain is run on column ``MOCAP_Z_DROPOUT``.
    """
    require_generator(rng)
    times = exposure_times(params, duration_s)
    n = times.shape[0]
    noise = draw_standard_normals(rng, n, MOCAP_N_NOISE)
    dropped = np.zeros(n, dtype=np.bool_)
    c_start, c_gb, c_bg = _chain_thresholds(params)
    _chain_run(np.ascontiguousarray(noise[:, MOCAP_Z_DROPOUT]), c_start, c_gb, c_bg, dropped)
    arrivals = times + params.latency_s
    for arr in (times, arrivals, dropped, noise):
        arr.flags.writeable = False
    return MocapSchedule(times, arrivals, dropped, noise)


def mocap_fault_effect(t_e: float, faults: np.ndarray) -> tuple[bool, float]:
    """(lost, extra latency [s]) of the exposure at ``t_e`` under the fault windows
    ``faults`` (rows MOCAP_FAULT_*: start, end, kind, extra)."""
    lost = False
    extra = 0.0
    for start, end, kind, add in faults:
        if start <= t_e < end:
            if kind == MOCAP_FAULT_DROPOUT:
                lost = True
            else:
                extra += add
    return lost, extra


def apply_mocap_faults(schedule: MocapSchedule, faults: np.ndarray) -> MocapSchedule:
    """The schedule with the fault windows applied (:func:`mocap_fault_effect`): lost
    exposures dropped, late ones later, and arrivals kept in exposure order (a late
    sample holds back those behind it, lost or not), as :class:`MocapStream` delivers them."""
    if faults.shape[0] == 0:
        return schedule
    arrivals = schedule.arrival_times.copy()
    dropped = schedule.dropped.copy()
    last = -math.inf
    for j, t_e in enumerate(schedule.exposure_times):
        lost, extra = mocap_fault_effect(float(t_e), faults)
        last = max(float(arrivals[j]) + extra, last)
        arrivals[j] = last
        dropped[j] = dropped[j] or lost
    for arr in (arrivals, dropped):
        arr.flags.writeable = False
    return MocapSchedule(schedule.exposure_times, arrivals, dropped, schedule.noise)


# ----------------------------------------------------------------------------- kernels
@njit
def mocap_measure(pose_a, pose_b, t_a, t_b, t_e, noise_row, p, out):
    """One measurement at exposure time ``t_e`` from the true poses at ticks ``t_a ≤ t_e ≤ t_b``.

    pose_a, pose_b  (≥6,) true pose at t_a and t_b (layout MOCAP_POSE_*)
    noise_row       (≥6,) standard normals (columns MOCAP_Z_POS, MOCAP_Z_ATT)
    p               MocapParams.as_array()
    out             (≥10,) measurement (layout MOCAP_OUT_*)
    Linear interpolation with weight (t_e − t_a)/(t_b − t_a); t_b == t_a uses pose_a.
    """
    span = t_b - t_a
    w = (t_e - t_a) / span if span > 0.0 else 0.0
    s_pos = p[MOCAP_P_POS_STD]
    s_att = p[MOCAP_P_ATT_STD]
    for i in range(3):
        a = pose_a[MOCAP_POSE_X + i]
        out[MOCAP_OUT_X + i] = a + w * (pose_b[MOCAP_POSE_X + i] - a) + s_pos * noise_row[MOCAP_Z_POS + i]
    for i in range(3):
        a = pose_a[MOCAP_POSE_ROLL + i]
        out[MOCAP_OUT_ROLL + i] = (a + w * (pose_b[MOCAP_POSE_ROLL + i] - a)
                                   + s_att * noise_row[MOCAP_Z_ATT + i])
    half_r = 0.5 * out[MOCAP_OUT_ROLL]
    half_p = 0.5 * out[MOCAP_OUT_PITCH]
    half_y = 0.5 * out[MOCAP_OUT_YAW]
    cr, sr = math.cos(half_r), math.sin(half_r)
    cp, sp = math.cos(half_p), math.sin(half_p)
    cy, sy = math.cos(half_y), math.sin(half_y)
    # q = qz(ψ) ⊗ qy(θ) ⊗ qx(φ)
    out[MOCAP_OUT_QW] = cr * cp * cy + sr * sp * sy
    out[MOCAP_OUT_QX] = sr * cp * cy - cr * sp * sy
    out[MOCAP_OUT_QY] = cr * sp * cy + sr * cp * sy
    out[MOCAP_OUT_QZ] = cr * cp * sy - sr * sp * cy


@njit
def _bracket(times, t_e, start):
    """Index b of the first tick with times[b] ≥ t_e, searching from ``start`` (−1 if none)."""
    b = start
    n = times.shape[0]
    while b < n and times[b] < t_e:
        b += 1
    if b == n:
        return -1
    return b


@njit
def mocap_measure_schedule(exposure_times, dropped, noise, tick_times, poses, p, out):
    """Batch path: every exposure of a schedule from a recorded run of true poses.

    tick_times (N,) increasing control-tick times; poses (N, ≥6). Row j of ``out``
    (J, 10) gets the measurement of exposure j; rows of dropped exposures and of
    exposures after the last tick are set to NaN. The bracket of t_e is (b−1, b) with b
    the first tick at or after t_e — the rule :class:`MocapStream` follows — or (0, 0)
    when t_e is at or before the first tick.
    """
    b = 0
    for j in range(exposure_times.shape[0]):
        t_e = exposure_times[j]
        b = _bracket(tick_times, t_e, b)
        if b < 0:
            for j2 in range(j, exposure_times.shape[0]):
                for i in range(out.shape[1]):
                    out[j2, i] = np.nan
            return
        if dropped[j]:
            for i in range(out.shape[1]):
                out[j, i] = np.nan
            continue
        a = b - 1 if b > 0 else 0
        mocap_measure(poses[a], poses[b], tick_times[a], tick_times[b], t_e, noise[j], p, out[j])


# ----------------------------------------------------------------------------- online
class MocapSample(NamedTuple):
    """One delivered sample: exposure index, stamps and the (10,) measurement."""

    index: int
    exposure_time: float
    arrival_time: float
    measurement: np.ndarray


class MocapStream:
    """Tick-by-tick mocap for a ROS node, reproducing :func:`mocap_schedule` +
    :func:`mocap_measure_schedule` exactly.

    Feed :meth:`push` the true pose at every control tick (strictly increasing times).
    When a tick at or after exposure ``j`` arrives, the stream draws that exposure's 7
    normals from ``rng`` (the mocap's own generator, seeded as for the batch), steps the
    dropout chain and, unless lost, measures with :func:`mocap_measure` on the bracket
    (previous tick, this tick). :meth:`push` returns the samples whose arrival time has
    been reached, in exposure order; lost samples never arrive.
    """

    def __init__(self, params: MocapParams, rng: np.random.Generator, faults: np.ndarray | None = None) -> None:
        self.params = params
        self._faults = np.zeros((0, MOCAP_FAULT_WIDTH)) if faults is None else np.asarray(faults, dtype=float)
        self._last_arrival = -math.inf
        self._p = params.as_array()
        self._rng = require_generator(rng)
        self._c_start, self._c_gb, self._c_bg = _chain_thresholds(params)
        self._next = 0                 # index of the next exposure to measure
        self._lost = False             # chain state after the last processed exposure
        self._t_prev: float | None = None
        self._pose_prev = np.zeros(MOCAP_N_POSE)
        self._pose = np.zeros(MOCAP_N_POSE)
        self._pending: list[MocapSample] = []

    @property
    def next_exposure_time(self) -> float:
        """Exposure time of the next exposure not measured yet."""
        return exposure_time(self.params, self._next)

    def push(self, t: float, pose) -> list[MocapSample]:
        """Feed the true pose (≥6 values, MOCAP_POSE_* layout) at tick time ``t``."""
        t = float(t)
        if self._t_prev is not None and not t > self._t_prev:
            raise ValueError(f"tick times must increase: got {t!r} after {self._t_prev!r}")
        self._pose[:] = np.asarray(pose, dtype=np.float64)[:MOCAP_N_POSE]
        first_tick = self._t_prev is None
        while True:
            t_e = exposure_time(self.params, self._next)
            if t_e > t:
                break
            z = self._rng.standard_normal(MOCAP_N_NOISE)
            self._lost = bool(_chain_step(self._next == 0, self._lost, z[MOCAP_Z_DROPOUT],
                                          self._c_start, self._c_gb, self._c_bg))
            fault_lost, extra = mocap_fault_effect(t_e, self._faults)
            self._last_arrival = max(t_e + self.params.latency_s + extra, self._last_arrival)
            if not (self._lost or fault_lost):
                out = np.empty(MOCAP_N_OUT)
                if first_tick:
                    mocap_measure(self._pose, self._pose, t, t, t_e, z, self._p, out)
                else:
                    mocap_measure(self._pose_prev, self._pose, self._t_prev, t, t_e, z, self._p, out)
                self._pending.append(MocapSample(self._next, t_e, self._last_arrival, out))
            self._next += 1
        self._pose_prev[:] = self._pose
        self._t_prev = t
        ready = [s for s in self._pending if s.arrival_time <= t]
        if ready:
            self._pending = [s for s in self._pending if s.arrival_time > t]
        return ready
