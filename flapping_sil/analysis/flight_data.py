"""A flight in a bag as named signal arrays: simulated (SIL graph) and measured alike.

Both kinds of bag use the SIL's topics (docs/comparison.md has the full contract):

- flight state u, w, q, θ (and x, z): ``/ground_truth`` when present (the SIL plant's
  truth), else ``/mocap/odometry`` **with** a measured twist (``twist.covariance[0] ≥ 0``,
  as the published-data converter writes it). The SIL's own mocap has pose only
  (covariance −1) and cannot give u, w, q, so a bag with nothing else is an error.
  Odometry: pose in the ENU world, twist in the FLU body (u = twist.linear.x,
  w = twist.linear.z, q = twist.angular.y); θ is the rotation about +y, unwrapped so a
  360° flip keeps counting;
- ``theta_sp`` from ``/pilot/setpoint`` (closed-loop messages only);
- ``theta_ref`` from ``/autopilot/status.pitch_ref`` when present, else reconstructed:
  the set point fed through the autopilot's own reference generator
  (:mod:`flapping_sil.autopilot.reference`, Nimble airframe values, 512 Hz), started at
  rest at the measured θ, as the SIL autopilot starts it. A measured flight log holds
  the set point only; the paper aligns trials on θ_ref (Kajak et al. 2019 §4.3), which
  on the robot is that same Paparazzi recursion of the set point;
- ``gamma``, ``gamma_rate``, ``f_left``, ``f_right``, ``f`` from ``/actuator_state``
  (joints by name: dihedral position and velocity, flapping velocity = 2π f; ``f`` is the
  mean of the wing pairs that are present), ``gamma_cmd``, ``f_cmd`` from
  ``/autopilot/actuator_cmd``;
- ``mocap_x``, ``mocap_z``, ``mocap_theta`` from ``/mocap/odometry``'s pose whenever the
  bag has one (the motion-capture measurement itself, stamped at exposure: noise, latency
  and dropouts as recorded), also when the flight state comes from ``/ground_truth``;
- ``theta_imu`` (when the IMU carries an orientation) and ``q_imu`` from ``/imu``.

Time is the header stamp in seconds (sim time in a SIL bag, sample time in a converted
log), never the receive time. NaN samples are dropped per signal. No rclpy: messages are
decoded from the bag's own schemas (:func:`flapping_sil.bags.reader.iter_decoded`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from flapping_sil.autopilot import reference as ref
from flapping_sil.bags.reader import iter_decoded, stamp_ns

__all__ = ["FlightData", "FlightDataError", "Series", "load_flight", "pitch_from_quaternions",
           "reconstruct_theta_ref"]

FloatArray = NDArray[np.float64]

GROUND_TRUTH = "/ground_truth"
MOCAP = "/mocap/odometry"
SETPOINT = "/pilot/setpoint"
STATUS = "/autopilot/status"
ACTUATOR_STATE = "/actuator_state"
ACTUATOR_CMD = "/autopilot/actuator_cmd"
IMU = "/imu"
TOPICS = (GROUND_TRUTH, MOCAP, SETPOINT, STATUS, ACTUATOR_STATE, ACTUATOR_CMD, IMU)

#: PilotSetpoint.MODE_CLOSED_LOOP (msg/PilotSetpoint.msg).
MODE_CLOSED_LOOP = 0
#: The autopilot's main-loop rate (Kajak et al. 2019 §4.1), used to rebuild θ_ref.
CONTROL_RATE_HZ = 512.0

#: Flight-state signals every flight has.
STATE_SIGNALS = ("u", "w", "q", "theta")


class FlightDataError(ValueError):
    """A bag that does not hold the flight asked for; the message says what is missing."""


@dataclass(frozen=True)
class Series:
    """One signal: sample times [s] (strictly increasing) and values (SI units, rad)."""

    t: FloatArray
    x: FloatArray
    source: str  # "topic field", for reports

    @property
    def rate_hz(self) -> float:
        """Median sampling rate."""
        return 1.0 / float(np.median(np.diff(self.t)))


@dataclass(frozen=True)
class FlightData:
    """The signals of one bag by name (``flight["u"]``); see the module doc for names."""

    bag: Path
    signals: Mapping[str, Series]
    state_source: str
    theta_ref_source: str | None = None
    notes: tuple[str, ...] = field(default=())

    def __getitem__(self, name: str) -> Series:
        try:
            return self.signals[name]
        except KeyError:
            raise FlightDataError(
                f"{self.bag}: no signal {name!r} in this flight; it has {sorted(self.signals)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals


# ----------------------------------------------------------------- conversions
def pitch_from_quaternions(w: FloatArray, x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """Continuous pitch about +y [rad] of FLU-body-in-ENU-world orientations.

    θ is the direction of the body z axis (the thrust) in the world x-z plane,
    atan2(R[0,2], R[2,2]): exact for a pure pitch rotation (flapping_sil.frames), defined
    all round the circle (no Euler singularity at ±90°) and insensitive to small roll/yaw
    of a measured flight. Unwrapped like convert.PitchUnwrapper: each sample on the
    branch closest to the previous one.
    """
    r02 = 2.0 * (x * z + w * y)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    return np.unwrap(np.arctan2(r02, r22))


def reconstruct_theta_ref(t_sp: FloatArray, theta_sp: FloatArray, theta0: float,
                          params: ref.ReferenceParams | None = None,
                          rate_hz: float = CONTROL_RATE_HZ) -> tuple[FloatArray, FloatArray]:
    """θ_ref from set-point samples: the autopilot's reference generator at ``rate_hz``.

    The set point is held between its samples (it is a stick position); the reference
    starts at rest at ``theta0`` at ``t_sp[0]``, like the SIL autopilot at its first
    tick. Returns (tick times, θ_ref).
    """
    p = (params or ref.ReferenceParams()).as_array()
    dt = 1.0 / rate_hz
    ticks = t_sp[0] + dt * np.arange(int(math.floor((t_sp[-1] - t_sp[0]) / dt)) + 1)
    held = theta_sp[np.searchsorted(t_sp, ticks, side="right") - 1]
    state = ref.initial_state(theta0)
    out = np.empty(ref.REF_N_OUT)
    theta_ref = np.empty(ticks.size)
    for k, sp in enumerate(held):
        ref.reference_step(state, p, float(sp), dt, out)
        theta_ref[k] = out[ref.REF_S_THETA]
    return ticks, theta_ref


# ----------------------------------------------------------------- reading
def _messages(bag: Path, check_crc: bool) -> dict[str, list[tuple[float, SimpleNamespace]]]:
    """(header stamp [s], decoded message) per topic of interest, in stamp order."""
    by_topic: dict[str, list[tuple[float, SimpleNamespace]]] = {}
    for raw, msg in iter_decoded(bag, TOPICS, check_crc):
        by_topic.setdefault(raw.topic, []).append((stamp_ns(msg) * 1e-9, msg))
    for items in by_topic.values():
        items.sort(key=lambda item: item[0])
    return by_topic


def _series(bag: Path, topic: str, fieldname: str, t: FloatArray, x: FloatArray) -> Series | None:
    """A checked Series of the finite samples, or None when none are left."""
    keep = np.isfinite(x)
    t, x = t[keep], x[keep]
    if t.size == 0:
        return None
    repeated = int(np.count_nonzero(np.diff(t) <= 0.0))
    if repeated:
        raise FlightDataError(
            f"{bag}: {topic} has {repeated} message(s) whose header stamp repeats the previous "
            f"one ({fieldname}); stamp each message with its sample time (header.stamp) — "
            "the comparison uses header stamps, not receive times"
        )
    return Series(t, x, f"{topic} {fieldname}")


def _stamps(items: list[tuple[float, SimpleNamespace]]) -> FloatArray:
    return np.array([s for s, _ in items], dtype=np.float64)


def _field(items: list[tuple[float, SimpleNamespace]], get) -> FloatArray:
    return np.array([float(get(m)) for _, m in items], dtype=np.float64)


def _state(bag: Path, msgs: dict[str, list]) -> tuple[str, dict[str, Series]]:
    """Flight-state series from ground truth, else from a mocap with measured twist."""
    if GROUND_TRUTH in msgs:
        topic, items = GROUND_TRUTH, msgs[GROUND_TRUTH]
    elif MOCAP in msgs:
        items = [(s, m) for s, m in msgs[MOCAP] if m.twist.covariance[0] >= 0.0]
        if not items:
            raise FlightDataError(
                f"{bag}: no flight state: no {GROUND_TRUTH}, and {MOCAP} has pose only "
                "(twist.covariance[0] = -1 on every message, as the SIL's mocap publishes it), "
                "so u, w, q are unknown; record the graph with /ground_truth, or convert the "
                "measured log with its body velocities and rates (flapping-sil import-dataverse)"
            )
        topic = MOCAP
    else:
        present = ", ".join(sorted(msgs)) or "none of the flight topics"
        raise FlightDataError(
            f"{bag}: no flight state: neither {GROUND_TRUTH} nor {MOCAP} is in the bag "
            f"(it has {present}); record /ground_truth (simulated) or convert the measured log"
        )
    if len(items) < 2:
        raise FlightDataError(f"{bag}: {topic} has {len(items)} message(s); a flight needs at least 2")
    t = _stamps(items)
    quat = [_field(items, lambda m, a=a: getattr(m.pose.pose.orientation, a)) for a in "wxyz"]
    values = {
        "u": ("twist.twist.linear.x", _field(items, lambda m: m.twist.twist.linear.x)),
        "w": ("twist.twist.linear.z", _field(items, lambda m: m.twist.twist.linear.z)),
        "q": ("twist.twist.angular.y", _field(items, lambda m: m.twist.twist.angular.y)),
        "x": ("pose.pose.position.x", _field(items, lambda m: m.pose.pose.position.x)),
        "z": ("pose.pose.position.z", _field(items, lambda m: m.pose.pose.position.z)),
    }
    ok = np.all(np.isfinite(quat), axis=0)
    theta = np.full(t.size, np.nan)
    if np.any(ok):
        theta[ok] = pitch_from_quaternions(*(c[ok] for c in quat))
    values["theta"] = ("pose.pose.orientation (pitch about +y)", theta)
    out: dict[str, Series] = {}
    for name, (fieldname, x) in values.items():
        s = _series(bag, topic, fieldname, t, x)
        if s is None or s.t.size < 2:
            if name in STATE_SIGNALS:
                raise FlightDataError(f"{bag}: {topic} {fieldname}: fewer than 2 finite samples; "
                                      f"the flight state ({name}) is missing")
            continue
        out[name] = s
    return topic, out


def _joint(items: list[tuple[float, SimpleNamespace]], joint: str, attr: str, index: int) -> FloatArray:
    """One joint's position/velocity per message (by name, else by the SIL's index); NaN if absent."""
    vals = np.full(len(items), np.nan)
    for k, (_, m) in enumerate(items):
        arr = list(getattr(m, attr))
        names = list(m.name)
        i = names.index(joint) if joint in names else (index if not names else -1)
        if 0 <= i < len(arr):
            vals[k] = float(arr[i])
    return vals


def _actuators(bag: Path, msgs: dict[str, list]) -> dict[str, Series]:
    out: dict[str, Series] = {}
    if ACTUATOR_STATE in msgs:
        items = msgs[ACTUATOR_STATE]
        t = _stamps(items)
        left = _joint(items, "flapping_left", "velocity", 1) / (2.0 * math.pi)
        right = _joint(items, "flapping_right", "velocity", 2) / (2.0 * math.pi)
        with np.errstate(invalid="ignore"):
            both = np.where(np.isnan(left), right, np.where(np.isnan(right), left, 0.5 * (left + right)))
        for name, fieldname, x in (
                ("gamma", "position[dihedral]", _joint(items, "dihedral", "position", 0)),
                ("gamma_rate", "velocity[dihedral]", _joint(items, "dihedral", "velocity", 0)),
                ("f_left", "velocity[flapping_left] / 2pi", left),
                ("f_right", "velocity[flapping_right] / 2pi", right),
                ("f", "mean of the flapping joints' velocity / 2pi", both)):
            s = _series(bag, ACTUATOR_STATE, fieldname, t, x)
            if s is not None:
                out[name] = s
    if ACTUATOR_CMD in msgs:
        items = msgs[ACTUATOR_CMD]
        t = _stamps(items)
        for name, fieldname, x in (
                ("gamma_cmd", "dihedral", _field(items, lambda m: m.dihedral)),
                ("f_cmd", "mean of frequency_left/right",
                 _field(items, lambda m: 0.5 * (m.frequency_left + m.frequency_right)))):
            s = _series(bag, ACTUATOR_CMD, fieldname, t, x)
            if s is not None:
                out[name] = s
    return out


def _mocap_pose(bag: Path, msgs: dict[str, list]) -> dict[str, Series]:
    items = msgs.get(MOCAP, [])
    if not items:
        return {}
    t = _stamps(items)
    pose = [_field(items, lambda m, a=a: getattr(m.pose.pose.orientation, a)) for a in "wxyz"]
    x = _field(items, lambda m: m.pose.pose.position.x)
    z = _field(items, lambda m: m.pose.pose.position.z)
    ok = np.all(np.isfinite(pose), axis=0) & np.isfinite(x) & np.isfinite(z)
    if np.count_nonzero(ok) < 2:
        return {}
    theta = pitch_from_quaternions(*(c[ok] for c in pose))
    out = {}
    for name, fieldname, values in (("mocap_x", "pose.pose.position.x", x[ok]),
                                    ("mocap_z", "pose.pose.position.z", z[ok]),
                                    ("mocap_theta", "pose.pose.orientation (pitch about +y)", theta)):
        s = _series(bag, MOCAP, fieldname, t[ok], values)
        if s is not None:
            out[name] = s
    return out


def _imu(bag: Path, msgs: dict[str, list]) -> dict[str, Series]:
    if IMU not in msgs:
        return {}
    items = msgs[IMU]
    t = _stamps(items)
    out: dict[str, Series] = {}
    q = _series(bag, IMU, "angular_velocity.y", t, _field(items, lambda m: m.angular_velocity.y))
    if q is not None:
        out["q_imu"] = q
    with_att = [(s, m) for s, m in items if m.orientation_covariance[0] >= 0.0]
    if with_att:
        quat = [_field(with_att, lambda m, a=a: getattr(m.orientation, a)) for a in "wxyz"]
        ok = np.all(np.isfinite(quat), axis=0)
        if np.any(ok):
            th = _series(bag, IMU, "orientation (pitch about +y)", _stamps(with_att)[ok],
                         pitch_from_quaternions(*(c[ok] for c in quat)))
            if th is not None:
                out["theta_imu"] = th
    return out


def load_flight(bag: str | Path, check_crc: bool = True) -> FlightData:
    """Read one bag (folder or .mcap file) into named signals; see the module doc.
    ``check_crc``: refuse a damaged bag (:mod:`flapping_sil.bags.reader`).

    Raises:
        flapping_sil.bags.reader.BagError: the bag is missing, unreadable or damaged.
        FlightDataError: no flight state in the bag, or malformed stamps/fields.
    """
    path = Path(bag)
    msgs = _messages(path, check_crc)
    state_topic, signals = _state(path, msgs)
    notes: list[str] = []
    if SETPOINT in msgs:
        items = [(s, m) for s, m in msgs[SETPOINT] if int(m.mode) == MODE_CLOSED_LOOP]
        if items:
            sp = _series(path, SETPOINT, "pitch", _stamps(items), _field(items, lambda m: m.pitch))
            if sp is not None:
                signals["theta_sp"] = sp
    theta_ref_source: str | None = None
    if STATUS in msgs:
        items = msgs[STATUS]
        s = _series(path, STATUS, "pitch_ref", _stamps(items), _field(items, lambda m: m.pitch_ref))
        if s is not None:
            signals["theta_ref"] = s
            theta_ref_source = f"{STATUS} pitch_ref"
    if "theta_ref" not in signals and "theta_sp" in signals:
        sp = signals["theta_sp"]
        theta = signals["theta"]
        theta0 = float(np.interp(sp.t[0], theta.t, theta.x))
        t_ref, theta_ref = reconstruct_theta_ref(sp.t, sp.x, theta0)
        if t_ref.size >= 2:
            theta_ref_source = (f"reference generator ({CONTROL_RATE_HZ:g} Hz, airframe defaults) "
                                f"on {SETPOINT} pitch")
            signals["theta_ref"] = Series(t_ref, theta_ref, theta_ref_source)
            notes.append(f"theta_ref rebuilt from the set point (no {STATUS} in the bag)")
    signals.update(_actuators(path, msgs))
    signals.update(_imu(path, msgs))
    signals.update(_mocap_pose(path, msgs))
    return FlightData(path, signals, state_topic, theta_ref_source, tuple(notes))

