"""MPU60x0-like IMU (3-axis gyroscope + 3-axis accelerometer) sampled at the autopilot rate.

The DelFly Nimble's Lisa MXS autopilot polls an InvenSense MPU60x0 at 512 Hz
(Kajak et al. 2019 §4.1). Per axis and per sample ``k`` (period ``dt``)::

    measured_k = true_k + b_k + σ_w · n_k + vib_k          (then saturation, quantisation)
    σ_w        = density / sqrt(dt)   (= density · sqrt(sample_rate) at dt = 1/rate)
    b_{k+1}    = b_k + σ_rw · sqrt(dt) · m_k               (bias random walk)
    b_0        ~ N(0, σ_b0²)                                (turn-on bias, drawn at init)

with ``n_k, m_k`` pre-drawn standard normals. The output at sample ``k`` uses ``b_k``;
the bias then steps, so the first sample carries exactly the initial bias.

Inputs (body FLU axes, SI): true angular rate ω = (p, q, r) [longitudinal plant:
(0, q, 0)] and true **specific force** f = (non-gravitational force)/m — what an ideal
accelerometer reads: at rest it reads (−g sinθ, 0, +g cosθ) for pitch θ, i.e. +g on z
when level (:func:`specific_force_from_world` computes it from world acceleration and
attitude). These are the plant outputs ``OUT_RATE_P..R`` and ``OUT_FORCE_X..Z``.

Flapping vibration (accelerometer only, body x and z; off by default)::

    vib_x = s · (A_x1 sin φ + A_x2 sin 2φ),   vib_z = s · (A_z1 sin φ + A_z2 sin 2φ)
    s     = (f / f_ref)²  if accel_vib_ref_freq_hz > 0 else 1

φ is the flapping (stroke) phase, integrated by the engine as a state
(:func:`advance_flap_phase`: φ += 2π f dt). Inertial and aerodynamic intra-stroke
forces both scale with f², hence the optional scaling. The y axis gets no vibration
(left/right wing pairs flap symmetrically).

The MPU's digital low-pass filter and the 2 kHz → 512 Hz decimation are not modelled
(the vibration lines at f and 2f ≈ 17–44 Hz lie well inside the DLPF pass band; noise
std follows the brief's density·sqrt(sample_rate), not the DLPF noise bandwidth).

Standard normals, per run, from this sensor's own :class:`~flapping_sil.sensors.rng.NormalStream`
(drawn inside the kernels, :mod:`flapping_sil.sensors.rng`):

1. at init, ``IMU_N_INIT`` = 6 normals for the turn-on biases, columns
   ``[gyro x, y, z, accel x, y, z]`` (:func:`draw_initial_normals`);
2. then ``IMU_N_NOISE`` = 12 per sample (:func:`draw_noise`, shape (K, 12)), columns
   ``IMU_Z_GYRO_WHITE + 0..2`` gyro white noise x, y, z,
   ``IMU_Z_ACCEL_WHITE + 0..2`` accel white noise x, y, z,
   ``IMU_Z_GYRO_RW + 0..2`` gyro bias-walk increments x, y, z,
   ``IMU_Z_ACCEL_RW + 0..2`` accel bias-walk increments x, y, z.

Datasheet: InvenSense, "MPU-6000 and MPU-6050 Product Specification", PS-MPU-6000A-00
rev. 3.4 (2013), §6.1–6.2: rate noise spectral density 0.005 °/s/√Hz (at 10 Hz),
accelerometer noise power spectral density 400 µg/√Hz (at 10 Hz), full scale ±2000 °/s
(FS_SEL=3, 16.4 LSB/(°/s)) and ±16 g (AFS_SEL=3, 2048 LSB/g), 16-bit ADC words.
The datasheet gives no bias-stability figures; the bias defaults are assumptions (see
the field docs and config/sensors/imu_mpu6000.yaml).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapping_sil._jit import njit
from flapping_sil.config import build, load_yaml, param
from flapping_sil.sensors.noise import check_fields
from flapping_sil.sensors.rng import NormalStream, fill_standard_normals

#: Standard gravity, used for the datasheet's g-denominated figures (not the plant's g).
STANDARD_GRAVITY = 9.80665

__all__ = [
    "STANDARD_GRAVITY", "ImuParams", "ImuStream", "load_imu_params", "initial_state",
    "draw_initial_normals", "draw_noise", "noise_per_sample", "white_noise_std",
    "imu_sample", "imu_sample_drawn", "imu_sample_block", "require_stream", "advance_flap_phase", "specific_force_from_world",
]

# Parameter vector layout (ImuParams.as_array).
(IMU_P_RATE, IMU_P_GYRO_ND, IMU_P_ACCEL_ND, IMU_P_GYRO_RW, IMU_P_ACCEL_RW,
 IMU_P_GYRO_B0, IMU_P_ACCEL_B0, IMU_P_GYRO_RANGE, IMU_P_ACCEL_RANGE, IMU_P_QUANTIZE,
 IMU_P_GYRO_LSB, IMU_P_ACCEL_LSB, IMU_P_VIB_X1, IMU_P_VIB_Z1, IMU_P_VIB_X2, IMU_P_VIB_Z2,
 IMU_P_VIB_REF_FREQ) = range(17)
IMU_N_PARAMS = 17

# State layout (initial_state): current biases.
IMU_S_GYRO_BIAS = 0    # 0..2: gyro bias x, y, z [rad/s]
IMU_S_ACCEL_BIAS = 3   # 3..5: accel bias x, y, z [m/s²]
IMU_N_STATE = 6

# Output layout (imu_sample's out).
IMU_OUT_GYRO = 0       # 0..2: measured angular rate x, y, z [rad/s]
IMU_OUT_ACCEL = 3      # 3..5: measured specific force x, y, z [m/s²]
IMU_N_OUT = 6

# Fault table rows (flapping_sil.engine.faults): start tick, end tick, kind, then the
# bias added to gyro x, y, z and accel x, y, z.
IMU_FAULT_BIAS = 0
IMU_FAULT_DROPOUT = 1
IMU_FAULT_WIDTH = 9

# Standard normals per sample (columns of draw_noise), and at init.
IMU_Z_GYRO_WHITE = 0
IMU_Z_ACCEL_WHITE = 3
IMU_Z_GYRO_RW = 6
IMU_Z_ACCEL_RW = 9
IMU_N_NOISE = 12
IMU_N_INIT = 6

#: Signed 16-bit ADC word limits (used when quantising).
_COUNT_MIN = -32768.0
_COUNT_MAX = 32767.0


@dataclass(frozen=True)
class ImuParams:
    """IMU error model, SI units. Defaults: MPU-6000 datasheet typicals where it has them."""

    sample_rate_hz: float = param(
        512.0, unit="Hz", lo=0.0, lo_open=True, hi=100000.0,
        doc="nominal sample rate (Paparazzi main loop polls the MPU60x0 at 512 Hz); "
            "the engine passes dt = 1/sample_rate_hz to the kernel")
    gyro_noise_density: float = param(
        math.radians(0.005), unit="rad/s/sqrt(Hz)", lo=0.0, hi=1.0,
        doc="gyro white-noise density (MPU-6000 datasheet: 0.005 deg/s/sqrt(Hz))")
    accel_noise_density: float = param(
        400e-6 * STANDARD_GRAVITY, unit="m/s^2/sqrt(Hz)", lo=0.0, hi=10.0,
        doc="accelerometer white-noise density (MPU-6000 datasheet: 400 ug/sqrt(Hz))")
    gyro_bias_random_walk: float = param(
        3.8785e-5, unit="rad/s/sqrt(s)", lo=0.0, hi=1.0,
        doc="gyro bias random walk sigma_rw (assumption: RotorS/ADIS16448 default, "
            "2*4 deg/h/sqrt(h); not in the MPU datasheet)")
    accel_bias_random_walk: float = param(
        6.0e-3, unit="m/s^2/sqrt(s)", lo=0.0, hi=10.0,
        doc="accelerometer bias random walk (assumption: RotorS/ADIS16448 default)")
    gyro_bias_initial_std: float = param(
        math.radians(0.5), unit="rad/s", lo=0.0, hi=10.0,
        doc="std of the turn-on gyro bias left after calibration (assumption: 0.5 deg/s)")
    accel_bias_initial_std: float = param(
        0.196, unit="m/s^2", lo=0.0, hi=100.0,
        doc="std of the turn-on accelerometer bias after calibration (assumption: 20 mg)")
    gyro_range: float = param(
        math.radians(2000.0), unit="rad/s", lo=0.0, lo_open=True,
        doc="gyro full scale, output clipped to +-range (FS_SEL=3: 2000 deg/s)")
    accel_range: float = param(
        16.0 * STANDARD_GRAVITY, unit="m/s^2", lo=0.0, lo_open=True,
        doc="accelerometer full scale, output clipped to +-range (AFS_SEL=3: 16 g)")
    quantize: bool = param(
        False, doc="round outputs to whole ADC counts (clipped to int16) using the LSBs below")
    gyro_lsb: float = param(
        math.radians(1.0 / 16.4), unit="rad/s", lo=0.0, lo_open=True,
        doc="gyro count size (FS_SEL=3: 16.4 LSB per deg/s)")
    accel_lsb: float = param(
        STANDARD_GRAVITY / 2048.0, unit="m/s^2", lo=0.0, lo_open=True,
        doc="accelerometer count size (AFS_SEL=3: 2048 LSB per g)")
    accel_vib_x1: float = param(
        0.0, unit="m/s^2", lo=0.0, hi=1000.0,
        doc="flapping vibration amplitude on body x at the flapping frequency (0 = off)")
    accel_vib_z1: float = param(
        0.0, unit="m/s^2", lo=0.0, hi=1000.0,
        doc="flapping vibration amplitude on body z at the flapping frequency")
    accel_vib_x2: float = param(
        0.0, unit="m/s^2", lo=0.0, hi=1000.0,
        doc="flapping vibration amplitude on body x at twice the flapping frequency")
    accel_vib_z2: float = param(
        0.0, unit="m/s^2", lo=0.0, hi=1000.0,
        doc="flapping vibration amplitude on body z at twice the flapping frequency")
    accel_vib_ref_freq_hz: float = param(
        0.0, unit="Hz", lo=0.0, hi=1000.0,
        doc="if > 0, amplitudes hold at this flapping frequency and scale with (f/f_ref)^2; "
            "0 = amplitudes independent of f")

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def sample_period(self) -> float:
        """Nominal sample period 1/sample_rate_hz [s]."""
        return 1.0 / self.sample_rate_hz

    def as_array(self) -> np.ndarray:
        """Float64 parameter vector, indexed by the ``IMU_P_*`` constants."""
        return np.array([
            self.sample_rate_hz, self.gyro_noise_density, self.accel_noise_density,
            self.gyro_bias_random_walk, self.accel_bias_random_walk,
            self.gyro_bias_initial_std, self.accel_bias_initial_std,
            self.gyro_range, self.accel_range, 1.0 if self.quantize else 0.0,
            self.gyro_lsb, self.accel_lsb,
            self.accel_vib_x1, self.accel_vib_z1, self.accel_vib_x2, self.accel_vib_z2,
            self.accel_vib_ref_freq_hz,
        ], dtype=np.float64)


def load_imu_params(path: str | Path) -> ImuParams:
    """Read an :class:`ImuParams` YAML file (flat mapping of field names, SI units).

    Unknown keys and invalid values raise :class:`flapping_sil.config.ConfigError`
    naming the file and key.
    """
    return build(ImuParams, load_yaml(path), str(path))


def noise_per_sample(params: ImuParams | None = None) -> int:
    """Standard normals one IMU sample consumes (12, whatever the parameters)."""
    return IMU_N_NOISE


def require_stream(rng: object) -> NormalStream:
    """``rng`` if it is a :class:`NormalStream`; TypeError otherwise (a numpy Generator
    would give other numbers than the kernels draw, silently breaking node == batch)."""
    if not isinstance(rng, NormalStream):
        raise TypeError("the IMU draws from a flapping_sil.sensors.rng.NormalStream (e.g. "
                        f"NormalStream(seed)), got {type(rng).__name__}")
    return rng


def draw_initial_normals(rng: NormalStream) -> np.ndarray:
    """The ``IMU_N_INIT`` (6) init normals, drawn first from the IMU's stream."""
    return require_stream(rng).standard_normal(IMU_N_INIT)


def draw_noise(rng: NormalStream, n_samples: int) -> np.ndarray:
    """Standard normals for ``n_samples`` IMU samples: (n_samples, 12), C order (row k =
    what the k-th sample would draw)."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
        raise ValueError(f"n_samples must be a non-negative integer, got {n_samples!r}")
    return require_stream(rng).standard_normal(int(n_samples) * IMU_N_NOISE).reshape(int(n_samples), IMU_N_NOISE)


def initial_state(params: ImuParams, init_normals: np.ndarray | None = None) -> np.ndarray:
    """IMU state (the six biases) at turn-on.

    ``init_normals``: the 6 standard normals of :func:`draw_initial_normals`
    (gyro x, y, z, accel x, y, z); ``None`` starts with zero biases.
    """
    state = np.zeros(IMU_N_STATE, dtype=np.float64)
    if init_normals is None:
        return state
    z0 = np.asarray(init_normals, dtype=np.float64)
    if z0.shape != (IMU_N_INIT,):
        raise ValueError(f"init_normals must have shape ({IMU_N_INIT},), got {z0.shape}")
    state[IMU_S_GYRO_BIAS:IMU_S_GYRO_BIAS + 3] = params.gyro_bias_initial_std * z0[0:3]
    state[IMU_S_ACCEL_BIAS:IMU_S_ACCEL_BIAS + 3] = params.accel_bias_initial_std * z0[3:6]
    return state


def white_noise_std(params: ImuParams, dt: float | None = None) -> tuple[float, float]:
    """Per-sample white-noise std (gyro [rad/s], accel [m/s²]) at period ``dt``.

    ``dt`` defaults to 1/sample_rate_hz; the squares are the diagonal covariances a
    sensor_msgs/Imu message should carry (biases excluded).
    """
    dt = params.sample_period if dt is None else float(dt)
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    return params.gyro_noise_density / math.sqrt(dt), params.accel_noise_density / math.sqrt(dt)


# ----------------------------------------------------------------------------- kernels
@njit
def advance_flap_phase(phase, flap_freq, dt):
    """Flapping phase after ``dt``: φ + 2π f dt, wrapped to [0, 2π)."""
    two_pi = 2.0 * math.pi
    phi = phase + two_pi * flap_freq * dt
    phi -= two_pi * math.floor(phi / two_pi)
    if phi >= two_pi:  # a tiny negative phi rounds up to 2π
        phi -= two_pi
    if phi < 0.0:
        phi = 0.0
    return phi


@njit
def specific_force_from_world(acc_world, roll, pitch, yaw, gravity, out):
    """Specific force in body FLU axes from world (ENU-like) acceleration and attitude.

    f_b = Rᵀ (a_w − g_w) with g_w = (0, 0, −gravity) and R = Rz(yaw)·Ry(pitch)·Rx(roll)
    the body-to-world rotation. At rest: (−g sinθ, 0, g cosθ) for pitch θ.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    ax = acc_world[0]
    ay = acc_world[1]
    az = acc_world[2] + gravity
    # Columns of R = body axes expressed in the world frame.
    out[0] = (cy * cp) * ax + (sy * cp) * ay + (-sp) * az
    out[1] = (cy * sp * sr - sy * cr) * ax + (sy * sp * sr + cy * cr) * ay + (cp * sr) * az
    out[2] = (cy * sp * cr + sy * sr) * ax + (sy * sp * cr - cy * sr) * ay + (cp * cr) * az


@njit
def _finish(value, full_scale, quantize, lsb):
    """Saturate to ±full_scale, then optionally round to whole counts (int16)."""
    if value > full_scale:
        value = full_scale
    elif value < -full_scale:
        value = -full_scale
    if quantize:
        counts = math.floor(value / lsb + 0.5)
        if counts > _COUNT_MAX:
            counts = _COUNT_MAX
        elif counts < _COUNT_MIN:
            counts = _COUNT_MIN
        value = counts * lsb
    return value


@njit
def imu_sample(state, omega, spec_force, flap_freq, flap_phase, dt, z, p, out):
    """One IMU sample: writes gyro to ``out[0:3]``, accel to ``out[3:6]``; steps the biases.

    state       (6,) biases, updated in place (random walk over ``dt``)
    omega       (3,) true body angular rate [rad/s]
    spec_force  (3,) true specific force in body axes [m/s²]
    flap_freq   flapping frequency f [Hz] (vibration scaling only)
    flap_phase  flapping phase φ [rad]
    dt          sample period [s] (> 0), normally 1/sample_rate_hz
    z           (≥12,) standard normals of this sample (column layout IMU_Z_*)
    p           ImuParams.as_array()
    out         (≥6,) output
    """
    sqrt_dt = math.sqrt(dt)
    sg_white = p[IMU_P_GYRO_ND] / sqrt_dt
    sa_white = p[IMU_P_ACCEL_ND] / sqrt_dt
    sg_walk = p[IMU_P_GYRO_RW] * sqrt_dt
    sa_walk = p[IMU_P_ACCEL_RW] * sqrt_dt
    quantize = p[IMU_P_QUANTIZE] != 0.0

    scale = 1.0
    f_ref = p[IMU_P_VIB_REF_FREQ]
    if f_ref > 0.0:
        ratio = flap_freq / f_ref
        scale = ratio * ratio
    s1 = math.sin(flap_phase)
    s2 = math.sin(2.0 * flap_phase)
    vib_x = scale * (p[IMU_P_VIB_X1] * s1 + p[IMU_P_VIB_X2] * s2)
    vib_z = scale * (p[IMU_P_VIB_Z1] * s1 + p[IMU_P_VIB_Z2] * s2)

    for i in range(3):
        gyro = omega[i] + state[IMU_S_GYRO_BIAS + i] + sg_white * z[IMU_Z_GYRO_WHITE + i]
        accel = spec_force[i] + state[IMU_S_ACCEL_BIAS + i] + sa_white * z[IMU_Z_ACCEL_WHITE + i]
        if i == 0:
            accel += vib_x
        elif i == 2:
            accel += vib_z
        out[IMU_OUT_GYRO + i] = _finish(gyro, p[IMU_P_GYRO_RANGE], quantize, p[IMU_P_GYRO_LSB])
        out[IMU_OUT_ACCEL + i] = _finish(accel, p[IMU_P_ACCEL_RANGE], quantize, p[IMU_P_ACCEL_LSB])

    for i in range(3):
        state[IMU_S_GYRO_BIAS + i] += sg_walk * z[IMU_Z_GYRO_RW + i]
        state[IMU_S_ACCEL_BIAS + i] += sa_walk * z[IMU_Z_ACCEL_RW + i]


@njit
def imu_sample_drawn(state, rng_state, z, omega, spec_force, flap_freq, flap_phase, dt, p, out):
    """:func:`imu_sample` drawing its 12 normals from the stream ``rng_state`` into ``z``
    (the form the batch engine and :class:`ImuStream` both use)."""
    fill_standard_normals(rng_state, z)
    imu_sample(state, omega, spec_force, flap_freq, flap_phase, dt, z, p, out)


@njit
def imu_sample_block(state, omega, spec_force, flap_freq, flap_phase, dt, noise, p, out):
    """``imu_sample`` over K consecutive samples (rows of the 2-D inputs and ``out``).

    omega, spec_force (K, 3); flap_freq, flap_phase (K,); noise (K, 12); out (K, 6).
    """
    for k in range(out.shape[0]):
        imu_sample(state, omega[k], spec_force[k], flap_freq[k], flap_phase[k], dt,
                   noise[k], p, out[k])


# ----------------------------------------------------------------------------- online
class ImuStream:
    """Sample-by-sample IMU for a ROS node: same kernel, same normals as the batch path.

    On construction it draws the 6 init normals from ``rng`` (this sensor's own stream);
    each :meth:`sample` draws the 12 normals of one sample. The result equals
    :func:`initial_state` + :func:`draw_noise` + :func:`imu_sample_block` on a stream
    seeded the same way.
    """

    def __init__(self, params: ImuParams, rng: NormalStream) -> None:
        self.params = params
        self._p = params.as_array()
        self._rng = require_stream(rng)
        self.state = initial_state(params, draw_initial_normals(self._rng))
        self._omega = np.zeros(3)
        self._force = np.zeros(3)
        self._z = np.empty(IMU_N_NOISE)

    def sample(self, omega, spec_force, flap_freq: float = 0.0, flap_phase: float = 0.0,
               dt: float | None = None) -> np.ndarray:
        """Measure one sample; returns a new (6,) array [gyro x, y, z, accel x, y, z]."""
        dt = self.params.sample_period if dt is None else float(dt)
        self._omega[:] = omega
        self._force[:] = spec_force
        out = np.empty(IMU_N_OUT)
        imu_sample_drawn(self.state, self._rng.state, self._z, self._omega, self._force,
                         float(flap_freq), float(flap_phase), dt, self._p, out)
        return out


@njit
def imu_apply_faults(k, table, out, held):
    """Faults on the IMU sample ``out`` of tick ``k`` (rows of ``table`` active at k, see
    IMU_FAULT_*): biases added; during a dropout the last delivered sample ``held`` is
    delivered again (the sensor still runs: its noise streams advance as without the
    fault). ``held`` becomes the delivered sample; at tick 0 the sample is always new."""
    dropout = False
    for i in range(table.shape[0]):
        if table[i, 0] <= k < table[i, 1]:
            if table[i, 2] == IMU_FAULT_BIAS:
                for j in range(IMU_N_OUT):
                    out[j] += table[i, 3 + j]
            else:
                dropout = True
    if dropout and k > 0:
        out[:] = held
    else:
        held[:] = out
