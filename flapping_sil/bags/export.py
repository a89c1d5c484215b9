"""Write a batch-engine run as a rosbag2 bag (MCAP storage), without rclpy.

The bag holds the SIL's topics with the types, frames and field values the node graph
publishes for the same run (flapping_sil/nodes/convert.py, plant_node.py, pilot_node.py,
autopilot_node.py), one message per recorded tick (/tf: on the ticks the plant sends it,
``tf_rate_hz``; /tf_static: once, first), so a batch run and a graph recording read the
same. Stamps are sim time (tick k at k/rate, to the nanosecond, as
``nodes.common.stamp_of_tick``); log time = publish time = stamp, since there is no
transport in between. On request (``mocap=`` the run's mocap parameters) also the mocap's
samples on /mocap/odometry as the mocap node publishes them: stamped at exposure, sent
(logged) at the first tick at or after their arrival, after that tick's other messages. The run's scenario, variant, repeat, seed and parameters go to
metadata.yaml ``custom_data`` (string values, as rosbag2 stores them).

    from flapping_sil.bags.export import export_run, run_custom_data
    export_run(results, 0, "out/bag", attitude_source="mocap", custom_data=run_custom_data(run))
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from flapping_sil.bags import cdr
from flapping_sil.bags.writer import BagWriter, qos_profile
from flapping_sil.engine.faults import Fault, FaultTransition, describe, timeline
from flapping_sil.engine.results import Results
from flapping_sil.frames import pitch_to_quaternion
from flapping_sil.sensors import mocap as mocap_mod
from flapping_sil.topics import (CLOCK_RATE_HZ, FAULTS_QOS, DYNAMIC_TRANSFORM, FRAME_BASE_LINK, FRAME_IMU, FRAME_MOCAP, FRAME_ODOM,
                                 STATIC_TRANSFORMS, TF_RATE_HZ, TF_STATIC_DEPTH, TOPIC_ACTUATOR_STATE, TOPIC_CLOCK,
                                 TOPIC_COMMAND, TOPIC_FAULTS, TOPIC_GROUND_TRUTH, TOPIC_IMU, TOPIC_MOCAP, TOPIC_SETPOINT,
                                 TOPIC_STATUS,
                                 TOPIC_TF, TOPIC_TF_STATIC, clock_every, tf_depth, tf_every, topic_qos)

if TYPE_CHECKING:
    from flapping_sil.engine.batch import RunSpec

TOPIC_TYPES: dict[str, str] = {
    TOPIC_TF_STATIC: "tf2_msgs/msg/TFMessage",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_IMU: "sensor_msgs/msg/Imu",
    TOPIC_GROUND_TRUTH: "nav_msgs/msg/Odometry",
    TOPIC_ACTUATOR_STATE: "sensor_msgs/msg/JointState",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_SETPOINT: "flapping_sil/msg/PilotSetpoint",
    TOPIC_COMMAND: "flapping_sil/msg/ActuatorCommand",
    TOPIC_STATUS: "flapping_sil/msg/AutopilotStatus",
}
#: The per-tick topics, written by default.
ALL_TOPICS = tuple(TOPIC_TYPES)
#: Written on request: the mocap's samples need the run's mocap parameters; the fault
#: timeline the run's faults.
TOPIC_TYPES[TOPIC_MOCAP] = "nav_msgs/msg/Odometry"
TOPIC_TYPES[TOPIC_FAULTS] = "flapping_sil/msg/FaultEvent"

# Offered QoS as the logger records it: the lockstep graph's (topics.TOPIC_QOS), whose
# flight the batch engine's equals.
def _offered(topic: str) -> dict:
    spec = topic_qos(topic, "lockstep")
    return qos_profile(depth=spec.depth, reliability=spec.reliability, durability=spec.durability)
# /tf and /tf_static as tf2 offers them (common.tf_qos, common.TF_STATIC_QOS).
_TF_STATIC_QOS = qos_profile(depth=TF_STATIC_DEPTH, durability="transient_local")
_FAULTS_QOS = qos_profile(depth=FAULTS_QOS.depth, reliability=FAULTS_QOS.reliability, durability=FAULTS_QOS.durability)


def _tf_qos(every: int) -> dict[str, Any]:
    return qos_profile(depth=tf_depth(every))

ATTITUDE_SOURCES = ("truth", "mocap", "estimator")

# Batch signals each topic is made of (Results names).
_SIGNALS: dict[str, tuple[str, ...]] = {
    TOPIC_CLOCK: (),
    TOPIC_IMU: ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"),
    TOPIC_GROUND_TRUTH: ("y_pos_x", "y_pos_y", "y_pos_z", "y_pitch", "y_vel_u", "y_vel_v", "y_vel_w",
                         "y_rate_p", "y_rate_q", "y_rate_r"),
    TOPIC_ACTUATOR_STATE: ("dihedral", "dihedral_rate", "flap_phase", "freq_left", "freq_right"),
    TOPIC_TF: ("y_pos_x", "y_pos_y", "y_pos_z", "y_pitch"),
    TOPIC_TF_STATIC: (),
    TOPIC_SETPOINT: ("mode", "pitch_sp", "dihedral_sp", "freq_sp"),
    TOPIC_COMMAND: ("cmd_dihedral_cmd", "cmd_freq_cmd_left", "cmd_freq_cmd_right"),
    TOPIC_STATUS: ("pitch_sp", "theta_ref", "q_ref", "a_ref", "theta_meas", "q_meas", "cmd_raw",
                   "cmd_filtered", "cmd_saturated"),
    TOPIC_MOCAP: (),
    TOPIC_FAULTS: (),
}


class ExportError(ValueError):
    """A run that cannot be exported as asked; the message says what to change."""


def run_custom_data(run: RunSpec, extra: Mapping[str, Any] | None = None) -> dict[str, str]:
    """``custom_data`` entries describing a :class:`~flapping_sil.engine.batch.RunSpec`:
    its metadata (scenario, variant, repeat, ...), seed, attitude source, the plant and
    autopilot parameters and its faults (JSON), plus ``extra``."""
    data: dict[str, Any] = {str(k): v for k, v in run.metadata.items()}
    data["seed"] = run.seed
    data["attitude_source"] = run.autopilot.attitude_source
    data["plant"] = run.plant.name
    data["plant_parameters"] = dataclasses.asdict(run.plant.record)
    data["autopilot_parameters"] = dataclasses.asdict(run.autopilot)
    if run.faults:
        data["faults"] = describe(run.faults)
    data.update(extra or {})
    return {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in data.items()}


def export_run(results: Results, index: int, bag: str | Path, *, attitude_source: str,
               topics: Iterable[str] = ALL_TOPICS, compression: str = "zstd",
               custom_data: Mapping[str, str] | None = None, control_rate_hz: float | None = None,
               every: int = 1, chunk_size: int = 1024 * 1024, tf_rate_hz: float = TF_RATE_HZ,
               clock_rate_hz: float = CLOCK_RATE_HZ, mocap: mocap_mod.MocapParams | None = None,
               faults: Sequence[Fault] = ()) -> Path:
    """Write run ``index`` of ``results`` to the new bag folder ``bag``; returns its path.

    Args:
        results: batch results (``flapping_sil.engine.batch.simulate``).
        index: which run.
        bag: bag folder to create (must not exist).
        attitude_source: the run's ``autopilot.attitude_source`` (goes to
            /autopilot/status as the autopilot node publishes it).
        topics: a subset of :data:`ALL_TOPICS`.
        compression: MCAP chunk compression, ``none`` | ``zstd`` | ``lz4``.
        custom_data: string entries for metadata.yaml (see :func:`run_custom_data`).
        control_rate_hz: the tick rate; default ``results.settings.control_rate_hz``
            (give it for results loaded from .npz, which carry no settings).
        every: write every n-th recorded sample only (4: 128 Hz of a 512 Hz run) — a
            recording at a lower rate, e.g. for small reference bags.
        chunk_size: MCAP chunk size [bytes].
        tf_rate_hz: /tf on the ticks the plant node sends it at this rate (its
            ``tf_rate_hz``: the tick rate over a whole number; 0 = no /tf message).
        clock_rate_hz: /clock on the ticks the plant node sends it at this rate (its
            ``clock_rate_hz``: the tick rate over a whole number).
        mocap: the run's mocap parameters (``RunSpec.mocap``; the covariances come from its
            noise model), needed when ``topics`` has /mocap/odometry.
        faults: the run's faults (``RunSpec.faults``): their timeline goes to /faults as the
            plant node sends it (each transition at its tick, before the tick's messages).

    Raises:
        ExportError: unknown topic or attitude source, run index out of range, a signal
            missing from the results, non-finite values, a command delay the recording
            cannot represent, non-string custom data, or a /tf or /clock rate the plant refuses.
        flapping_sil.bags.writer.BagWriteError: ``bag`` exists or cannot be written.
    """
    topics = tuple(dict.fromkeys(topics)) + ((TOPIC_FAULTS,) if faults else ())
    topics = tuple(dict.fromkeys(topics))
    unknown = [t for t in topics if t not in TOPIC_TYPES]
    if unknown or not topics:
        raise ExportError(f"cannot export topic(s) {unknown or '(none given)'}; choose from {', '.join(TOPIC_TYPES)}")
    if TOPIC_MOCAP in topics and mocap is None:
        raise ExportError(f"{TOPIC_MOCAP} needs the run's mocap parameters: pass mocap=run.mocap")
    if attitude_source not in ATTITUDE_SOURCES:
        raise ExportError(f"attitude_source {attitude_source!r} is not one of {', '.join(ATTITUDE_SOURCES)}; "
                          "pass the run's autopilot.attitude_source")
    if compression not in ("none", "zstd", "lz4"):
        raise ExportError(f"compression {compression!r} is not one of none, zstd, lz4")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < results.n_runs:
        raise ExportError(f"run index {index!r} is out of range: the results hold {results.n_runs} runs")
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ExportError(f"every must be a positive integer (write every n-th sample), got {every!r}")
    custom = dict(custom_data or {})
    bad = [k for k, v in custom.items() if not (isinstance(k, str) and isinstance(v, str))]
    if bad:
        raise ExportError(f"custom_data must map strings to strings (rosbag2 stores map<string, string>); "
                          f"entry {bad[0]!r} is not: encode values with json.dumps (run_custom_data does)")
    settings = results.settings
    if TOPIC_COMMAND in topics and settings is not None and settings.command_delay_ticks != 0:
        raise ExportError("with command_delay_ticks = 1 the results record the applied (previous) command, "
                          f"not the one the autopilot published at each tick; leave out {TOPIC_COMMAND}")
    rate = control_rate_hz if control_rate_hz is not None else getattr(settings, "control_rate_hz", None)
    if rate is None or not (math.isfinite(rate) and rate > 0):
        raise ExportError(f"the tick rate is unknown (results without settings, e.g. loaded from .npz) or "
                          f"invalid ({rate!r}): pass control_rate_hz=")
    try:
        tf_ticks = tf_every(tf_rate_hz, rate)
    except ValueError as exc:
        raise ExportError(f"tf_rate_hz {exc}") from None
    try:
        clock_ticks = clock_every(clock_rate_hz, rate)
    except ValueError as exc:
        raise ExportError(f"clock_rate_hz {exc}") from None
    run = results.run(int(index))
    run = {name: values[::every] for name, values in run.items()}
    signals = _signals(run, topics, results.names)
    time = run["time"]
    # stamps exactly as common.stamp_of_tick: round(t·1e9) of the tick's time
    stamps = [round(float(t) * 1e9) for t in time]
    ticks = [round(float(t) * rate) for t in time]

    # no wall-clock flushes: an offline export has no crash to guard against, and large
    # chunks compress best
    writer = BagWriter(Path(bag), chunk_size=chunk_size, compression=compression, flush_interval_s=0.0,
                       custom_data=custom)
    qos = {TOPIC_TF: _tf_qos(tf_ticks), TOPIC_TF_STATIC: _TF_STATIC_QOS, TOPIC_FAULTS: _FAULTS_QOS}
    transitions = timeline(faults, 1.0 / rate, round(float(time[-1]) * rate) + 1) if faults else []
    try:
        for topic in topics:
            writer.add_topic(topic, TOPIC_TYPES[topic], [qos.get(topic) or _offered(topic)])
        if TOPIC_TF_STATIC in topics:          # the plant sends it once, before tick 0, stamped tick 0
            writer.write(TOPIC_TF_STATIC, cdr.serialize(tf_static_message(cdr.stamp(0))), stamps[0], stamps[0])
        makers = [(topic, _MAKERS[topic]) for topic in ALL_TOPICS if topic in topics and topic in _MAKERS]
        samples = _mocap_schedule(results, int(index), rate) if TOPIC_MOCAP in topics else []
        next_sample = 0
        for i, (ns, tick) in enumerate(zip(stamps, ticks)):
            stamp = cdr.stamp(ns)
            while transitions and transitions[0].tick <= tick:
                event = transitions.pop(0)
                at = round(event.tick * 1e9 / rate)
                writer.write(TOPIC_FAULTS, cdr.serialize(fault_event(event, cdr.stamp(at))), at, at)
            for topic, make in makers:              # the graph's order
                if (topic == TOPIC_TF and (not tf_ticks or tick % tf_ticks)) or (topic == TOPIC_CLOCK
                                                                                  and tick % clock_ticks):
                    continue
                msg = make(signals, i, stamp, tick, attitude_source)
                writer.write(topic, cdr.serialize(msg), ns, ns)
            while next_sample < len(samples) and samples[next_sample][0] <= tick:
                _, exposure_ns, measurement = samples[next_sample]
                writer.write(TOPIC_MOCAP, cdr.serialize(mocap_odometry(measurement, mocap, cdr.stamp(exposure_ns))),
                             ns, ns)
                next_sample += 1
    finally:
        path = writer.close()
    return path


def fault_event(event: FaultTransition, stamp: Any) -> Any:
    """nodes.convert.fault_message, without rclpy."""
    return cdr.new("flapping_sil/msg/FaultEvent", header=_header(stamp), name=event.name, kind=event.kind,
                   active=event.active, start_s=float(event.start_s), end_s=float(event.end_s),
                   settings=event.settings_json)


def _mocap_schedule(results: Results, index: int, rate: float) -> list[tuple[int, int, np.ndarray]]:
    """(tick sent, exposure stamp [ns], measurement) of the run's delivered mocap samples:
    sent at the first tick k with arrival ≤ k/rate, as the mocap stream releases them
    (flapping_sil.sensors.mocap.MocapStream.push)."""
    m = results.mocap
    dt = 1.0 / rate
    out = []
    for j in np.flatnonzero(m["valid"][index]):
        arrival = float(m["arrival"][index, j])
        k = max(0, math.ceil(arrival * rate))
        while k > 0 and (k - 1) * dt >= arrival:
            k -= 1
        while k * dt < arrival:
            k += 1
        out.append((k, round(float(m["stamp"][index, j]) * 1e9), m["measurement"][index, j]))
    return sorted(out, key=lambda s: (s[0], s[1]))


def mocap_odometry(measurement: np.ndarray, params: mocap_mod.MocapParams, stamp: Any) -> Any:
    """nodes.convert.mocap_message, without rclpy: pose in mocap (the measurement's
    MOCAP_OUT_* layout), its covariance from the noise model, twist unknown."""
    m = measurement
    pose = cdr.new("geometry_msgs/msg/Pose",
                   position=cdr.new("geometry_msgs/msg/Point", **{a: float(m[mocap_mod.MOCAP_OUT_X + i])
                                                                 for i, a in enumerate("xyz")}),
                   orientation=cdr.new("geometry_msgs/msg/Quaternion", **{a: float(m[mocap_mod.MOCAP_OUT_QX + i])
                                                                          for i, a in enumerate("xyzw")}))
    cov = np.zeros(36)
    cov[[0, 7, 14]] = params.position_noise_std ** 2
    cov[[21, 28, 35]] = params.attitude_noise_std ** 2
    twist_cov = np.zeros(36)
    twist_cov[0] = -1.0
    return cdr.new("nav_msgs/msg/Odometry", header=cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=FRAME_MOCAP),
                   child_frame_id=FRAME_BASE_LINK, pose=cdr.new("geometry_msgs/msg/PoseWithCovariance", pose=pose,
                                                                covariance=cov),
                   twist=cdr.new("geometry_msgs/msg/TwistWithCovariance", covariance=twist_cov))


def _signals(run: Mapping[str, np.ndarray], topics: tuple[str, ...], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The needed signals of one run, checked to exist and be finite."""
    needed = dict.fromkeys(name for topic in topics for name in _SIGNALS[topic])
    out = {}
    for name in needed:
        if name not in run:
            users = [t for t in topics if name in _SIGNALS[t]]
            raise ExportError(f"signal {name!r} (needed by {', '.join(users)}) is not in the results; "
                              f"these results are not from the Nimble batch engine, or leave those topics out "
                              f"(available: {', '.join(names)})")
        values = np.asarray(run[name], dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ExportError(f"signal {name!r} is non-finite from sample {bad[0]} on ({bad.size} samples): the run "
                              "diverged; the node graph would refuse such commands, so there is no faithful "
                              "recording to write (shorten the run or leave the topic out)")
        out[name] = values
    return out


def _header(stamp: Any, frame_id: str = "") -> Any:
    return cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)


def _vector3(x: float, y: float, z: float) -> Any:
    return cdr.new("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def _clock(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    return cdr.new("rosgraph_msgs/msg/Clock", clock=stamp)


def _imu(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    # convert.imu_message: no orientation estimate (covariance[0] = -1, REP-145); the
    # orientation keeps the message default (identity quaternion)
    cov = np.zeros(9)
    cov[0] = -1.0
    return cdr.new("sensor_msgs/msg/Imu", header=_header(stamp, FRAME_IMU),
                   orientation=cdr.new("geometry_msgs/msg/Quaternion", w=1.0), orientation_covariance=cov,
                   angular_velocity=_vector3(s["gyro_x"][i], s["gyro_y"][i], s["gyro_z"][i]),
                   linear_acceleration=_vector3(s["accel_x"][i], s["accel_y"][i], s["accel_z"][i]))


def _attitude(s: Mapping[str, np.ndarray], i: int) -> Any:
    qw, qx, qy, qz = pitch_to_quaternion(float(s["y_pitch"][i]))
    return cdr.new("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw)


def _ground_truth(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    pose = cdr.new("geometry_msgs/msg/Pose",
                   position=cdr.new("geometry_msgs/msg/Point", x=float(s["y_pos_x"][i]), y=float(s["y_pos_y"][i]),
                                    z=float(s["y_pos_z"][i])),
                   orientation=_attitude(s, i))
    twist = cdr.new("geometry_msgs/msg/Twist",
                    linear=_vector3(s["y_vel_u"][i], s["y_vel_v"][i], s["y_vel_w"][i]),
                    angular=_vector3(s["y_rate_p"][i], s["y_rate_q"][i], s["y_rate_r"][i]))
    return cdr.new("nav_msgs/msg/Odometry", header=_header(stamp, FRAME_ODOM), child_frame_id=FRAME_BASE_LINK,
                   pose=cdr.new("geometry_msgs/msg/PoseWithCovariance", pose=pose),
                   twist=cdr.new("geometry_msgs/msg/TwistWithCovariance", twist=twist))


def _tf(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    # convert.tf_message: odom -> base_link, the ground-truth pose
    parent, child = DYNAMIC_TRANSFORM
    transform = cdr.new("geometry_msgs/msg/Transform",
                        translation=_vector3(s["y_pos_x"][i], s["y_pos_y"][i], s["y_pos_z"][i]),
                        rotation=_attitude(s, i))
    return cdr.new("tf2_msgs/msg/TFMessage", transforms=[cdr.new(
        "geometry_msgs/msg/TransformStamped", header=_header(stamp, parent), child_frame_id=child,
        transform=transform)])


def tf_static_message(stamp: Any) -> Any:
    """/tf_static as nodes.convert.tf_static_message: every static transform in one message,
    all identities (root namespace)."""
    identity = cdr.new("geometry_msgs/msg/Quaternion", w=1.0)
    return cdr.new("tf2_msgs/msg/TFMessage", transforms=[cdr.new(
        "geometry_msgs/msg/TransformStamped", header=_header(stamp, parent), child_frame_id=child,
        transform=cdr.new("geometry_msgs/msg/Transform", rotation=identity)) for parent, child in STATIC_TRANSFORMS])


def _actuator_state(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    # convert.actuator_state_message: dihedral (angle, rate), each wing pair (phase, 2π f)
    phase = float(s["flap_phase"][i])
    return cdr.new("sensor_msgs/msg/JointState", header=_header(stamp),
                   name=["dihedral", "flapping_left", "flapping_right"],
                   position=np.array([s["dihedral"][i], phase, phase]),
                   velocity=np.array([s["dihedral_rate"][i], 2 * math.pi * float(s["freq_left"][i]),
                                      2 * math.pi * float(s["freq_right"][i])]))


def _setpoint(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    return cdr.new("flapping_sil/msg/PilotSetpoint", header=_header(stamp), mode=int(s["mode"][i]),
                   pitch=float(s["pitch_sp"][i]), dihedral=float(s["dihedral_sp"][i]),
                   frequency=float(s["freq_sp"][i]), tick=tick)


def _command(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    return cdr.new("flapping_sil/msg/ActuatorCommand", header=_header(stamp), tick=tick,
                   dihedral=float(s["cmd_dihedral_cmd"][i]), frequency_left=float(s["cmd_freq_cmd_left"][i]),
                   frequency_right=float(s["cmd_freq_cmd_right"][i]))


def _status(s: Mapping[str, np.ndarray], i: int, stamp: Any, tick: int, source: str) -> Any:
    return cdr.new("flapping_sil/msg/AutopilotStatus", header=_header(stamp), tick=tick,
                   pitch_setpoint=float(s["pitch_sp"][i]), pitch_ref=float(s["theta_ref"][i]),
                   rate_ref=float(s["q_ref"][i]), accel_ref=float(s["a_ref"][i]),
                   pitch_measured=float(s["theta_meas"][i]), rate_measured=float(s["q_meas"][i]),
                   command_raw=float(s["cmd_raw"][i]), command_filtered=float(s["cmd_filtered"][i]),
                   saturated=bool(s["cmd_saturated"][i]), attitude_source=source)


_MAKERS: dict[str, Callable[..., Any]] = {
    TOPIC_CLOCK: _clock, TOPIC_IMU: _imu, TOPIC_GROUND_TRUTH: _ground_truth,
    TOPIC_ACTUATOR_STATE: _actuator_state, TOPIC_TF: _tf, TOPIC_SETPOINT: _setpoint, TOPIC_COMMAND: _command,
    TOPIC_STATUS: _status,
}
