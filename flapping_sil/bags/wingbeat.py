"""Flights of wingbeat-resolved robots (the four-bar robot, the RoboBee) as rosbag2 bags
(MCAP), without rclpy: a run written as the node graph records it, and a recorded flight
read back.

:func:`export_flight` flies a run (flapping_sil.engine.wingbeat_run.WingbeatRun) with the
graph's own parts — the robot's plant side, its pilot and its once-per-wingbeat controller,
which sees only the body and the set point at each section, and its motion capture — and
writes what the plant, mocap, pilot and controller nodes publish,
in their order and with their stamps: ``/clock``, ``/imu``, ``/ground_truth``,
``/mocap/odometry``, ``/section_state``, ``/pilot/velocity_setpoint``,
``/actuator_controls``, ``/tf`` and ``/tf_static``. :func:`read_flight` takes the sections
(body states) and commands back out of any such bag (a graph recording or an export) with
the bag's own schemas, so two flights compare number for number (:func:`compare_flights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flapping_sil.bags import cdr
from flapping_sil.bags.export import mocap_odometry, tf_static_message
from flapping_sil.bags.reader import BagError, iter_decoded
from flapping_sil.bags.writer import BagWriter, qos_profile
from flapping_sil.engine.wingbeat_run import BODY_STATES, WingbeatFlight, WingbeatRun, mocap_pose
from flapping_sil.sensors import mocap as mocap_mod
from flapping_sil.topics import (DYNAMIC_TRANSFORM, FRAME_BASE_LINK, FRAME_IMU, FRAME_ODOM, TF_RATE_HZ,
                                 TF_STATIC_DEPTH, TOPIC_ACTUATOR_CONTROLS, TOPIC_CLOCK, TOPIC_GROUND_TRUTH, TOPIC_IMU,
                                 TOPIC_MOCAP, TOPIC_SECTION_STATE,
                                 TOPIC_TF, TOPIC_TF_STATIC, TOPIC_VELOCITY_SETPOINT, in_namespace, tf_depth, tf_every,
                                 topic_qos)

__all__ = ["FlightDifference", "TOPIC_TYPES", "compare_flights", "export_flight", "read_flight"]

TOPIC_TYPES = {
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_IMU: "sensor_msgs/msg/Imu",
    TOPIC_GROUND_TRUTH: "nav_msgs/msg/Odometry",
    TOPIC_MOCAP: "nav_msgs/msg/Odometry",
    TOPIC_SECTION_STATE: "nav_msgs/msg/Odometry",
    TOPIC_VELOCITY_SETPOINT: "geometry_msgs/msg/TwistStamped",
    TOPIC_ACTUATOR_CONTROLS: "flapping_sil/msg/ActuatorControls",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_TF_STATIC: "tf2_msgs/msg/TFMessage",
}
# /tf and /tf_static as the plant offers them (nodes.common.TF_QOS at the default 512 Hz tick, TF_STATIC_QOS)
_QOS = {TOPIC_TF: qos_profile(depth=tf_depth(tf_every(TF_RATE_HZ, 512.0))),
        TOPIC_TF_STATIC: qos_profile(depth=TF_STATIC_DEPTH, durability="transient_local")}


def _vector3(v: np.ndarray) -> Any:
    return cdr.new("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _velocity_setpoint(v: np.ndarray, stamp: Any) -> Any:
    """nodes.convert.velocity_setpoint_message, without rclpy."""
    return cdr.new("geometry_msgs/msg/TwistStamped", header=cdr.new("std_msgs/msg/Header", stamp=stamp,
                                                                    frame_id=FRAME_ODOM),
                   twist=cdr.new("geometry_msgs/msg/Twist", linear=_vector3(v), angular=_vector3(np.zeros(3))))


def _body_state(x: np.ndarray, stamp: Any) -> Any:
    """nodes.convert.body_state_message, without rclpy."""
    pose = cdr.new("geometry_msgs/msg/Pose",
                   position=cdr.new("geometry_msgs/msg/Point", x=float(x[0]), y=float(x[1]), z=float(x[2])),
                   orientation=cdr.new("geometry_msgs/msg/Quaternion", w=float(x[3]), x=float(x[4]), y=float(x[5]),
                                       z=float(x[6])))
    twist = cdr.new("geometry_msgs/msg/Twist", linear=_vector3(x[7:10]), angular=_vector3(x[10:13]))
    return cdr.new("nav_msgs/msg/Odometry", header=cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=FRAME_ODOM),
                   child_frame_id=FRAME_BASE_LINK, pose=cdr.new("geometry_msgs/msg/PoseWithCovariance", pose=pose),
                   twist=cdr.new("geometry_msgs/msg/TwistWithCovariance", twist=twist))


def _tf(x: np.ndarray, stamp: Any) -> Any:
    """nodes.convert.body_tf_message, without rclpy."""
    parent, child = DYNAMIC_TRANSFORM
    transform = cdr.new("geometry_msgs/msg/Transform", translation=_vector3(x[0:3]),
                        rotation=cdr.new("geometry_msgs/msg/Quaternion", w=float(x[3]), x=float(x[4]), y=float(x[5]),
                                         z=float(x[6])))
    return cdr.new("tf2_msgs/msg/TFMessage", transforms=[cdr.new(
        "geometry_msgs/msg/TransformStamped", header=cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=parent),
        child_frame_id=child, transform=transform)])


def _imu(imu: np.ndarray, stamp: Any) -> Any:
    """nodes.convert.imu_message, without rclpy."""
    cov = np.zeros(9)
    cov[0] = -1.0
    return cdr.new("sensor_msgs/msg/Imu", header=cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=FRAME_IMU),
                   orientation=cdr.new("geometry_msgs/msg/Quaternion", w=1.0), orientation_covariance=cov,
                   angular_velocity=_vector3(imu[0:3]), linear_acceleration=_vector3(imu[3:6]))


def export_flight(run: WingbeatRun, bag: str | Path, compression: str = "zstd") -> WingbeatFlight:
    """Fly ``run`` and write it to the new bag folder ``bag`` (module docstring); returns the
    flight (sections and commands)."""
    writer = BagWriter(Path(bag), compression=compression, flush_interval_s=0.0,
                       custom_data={"robot": run.robot, "scenario": run.name})
    for topic, type_name in TOPIC_TYPES.items():
        if topic in _QOS:
            writer.add_topic(topic, type_name, [_QOS[topic]])
            continue
        spec = topic_qos(topic, "lockstep")
        writer.add_topic(topic, type_name, [qos_profile(depth=spec.depth, reliability=spec.reliability,
                                                        durability=spec.durability)])
    plant = run.make_plant()
    controller = run.make_controller(None)
    sections = [plant.x.copy()]
    inputs = []

    def put(topic: str, msg: Any, ns: int) -> None:
        writer.write(topic, cdr.serialize(msg), ns, ns)

    mocap = mocap_mod.MocapStream(run.mocap, np.random.default_rng(run.mocap_seed))

    def truth(x: np.ndarray, ns: int) -> None:
        """Ground truth, and what the mocap node makes of it (its time as the node reads the stamp)."""
        put(TOPIC_GROUND_TRUTH, _body_state(run.body(x), cdr.stamp(ns)), ns)
        for sample in mocap.push(ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9, mocap_pose(run.body(x))):
            exposure_ns = round(sample.exposure_time * 1e9)
            put(TOPIC_MOCAP, mocap_odometry(sample.measurement, run.mocap, cdr.stamp(exposure_ns)), exposure_ns)

    def section() -> int:
        ns = round(plant.time * 1e9)
        put(TOPIC_CLOCK, cdr.new("rosgraph_msgs/msg/Clock", clock=cdr.stamp(ns)), ns)
        if plant.k == 0:
            truth(plant.x, ns)
        put(TOPIC_TF, _tf(run.body(plant.x), cdr.stamp(ns)), ns)
        put(TOPIC_SECTION_STATE, _body_state(run.body(plant.x), cdr.stamp(ns)), ns)
        return ns

    try:
        put(TOPIC_TF_STATIC, tf_static_message(cdr.stamp(0)), 0)
        # the pilot runs one wingbeat ahead: wingbeat 0's set point at the start, k+1's at section k
        put(TOPIC_VELOCITY_SETPOINT, _velocity_setpoint(run.set_point_at(0), cdr.stamp(0)), 0)
        ns = section()
        for k in range(run.wingbeats):
            if k + 1 < run.wingbeats:
                put(TOPIC_VELOCITY_SETPOINT, _velocity_setpoint(run.set_point_at(k + 1), cdr.stamp(ns)), ns)
            u = controller.step(run.body(plant.x), run.set_point_at(k))
            inputs.append(u)
            put(TOPIC_ACTUATOR_CONTROLS, cdr.new(
                "flapping_sil/msg/ActuatorControls",
                header=cdr.new("std_msgs/msg/Header", stamp=cdr.stamp(ns), frame_id=FRAME_BASE_LINK),
                tick=k, controls=np.asarray(u, dtype=np.float64), names=list(run.input_names)), ns)
            samples = plant.fly(u)
            for t, x, imu in zip(samples.time, samples.states, samples.imu):
                t_ns = round(float(t) * 1e9)
                put(TOPIC_IMU, _imu(imu, cdr.stamp(t_ns)), t_ns)
                truth(x, t_ns)
            sections.append(plant.x.copy())
            ns = section()
    finally:
        writer.close()
    return WingbeatFlight(np.array(sections), np.array(inputs))


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def read_flight(bag: str | Path, input_names: tuple[str, ...], namespace: str = "/") -> WingbeatFlight:
    """Sections (the body states on ``section_state``) and commands (``actuator_controls``,
    by tick, named ``input_names``) of a wingbeat robot's bag; BagError if the bag has
    neither, or a command of another robot, or a wingbeat without a command."""
    section_topic = in_namespace(TOPIC_SECTION_STATE, namespace)
    controls_topic = in_namespace(TOPIC_ACTUATOR_CONTROLS, namespace)
    sections: list[tuple[int, np.ndarray]] = []
    controls: dict[int, np.ndarray] = {}
    for meta, msg in iter_decoded(bag, [section_topic, controls_topic]):
        if meta.topic == section_topic:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            v, w = msg.twist.twist.linear, msg.twist.twist.angular
            body = np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z, w.x, w.y, w.z])
            sections.append((_stamp_ns(msg.header), body))
        else:
            if list(msg.names) != list(input_names):
                raise BagError(f"{bag}: {controls_topic} tick {msg.tick}: names {list(msg.names)} are not "
                               f"{list(input_names)} (a bag of another robot?)")
            controls[int(msg.tick)] = np.asarray(msg.controls, dtype=float)
    if not sections:
        raise BagError(f"{bag}: no {section_topic}: not a wingbeat robot's flight (or another namespace: --namespace)")
    sections.sort(key=lambda s: s[0])
    n = len(sections) - 1
    missing = [k for k in range(n) if k not in controls]
    if missing:
        raise BagError(f"{bag}: {controls_topic} has no command for wingbeat {missing[0]} of {n}")
    return WingbeatFlight(np.array([s[1] for s in sections]), np.array([controls[k] for k in range(n)]))


@dataclass(frozen=True)
class FlightDifference:
    wingbeats: int
    max_state_difference: float      # over every section and body state (SI units)
    max_input_difference: float      # in the inputs' units
    identical: bool                  # bit for bit


def compare_flights(a: WingbeatFlight, b: WingbeatFlight, body_a: int = 0, body_b: int = 0) -> FlightDifference:
    """How far two flights are apart in their body states (from index ``body_a``/``body_b``
    of their sections: 0 for a bag's) and commands, over the wingbeats both flew."""
    n = min(len(a.inputs), len(b.inputs))
    if n == 0:
        raise ValueError("a flight without wingbeats cannot be compared")
    sa = a.sections[:n + 1, body_a:body_a + BODY_STATES]
    sb = b.sections[:n + 1, body_b:body_b + BODY_STATES]
    ua, ub = a.inputs[:n], b.inputs[:n]
    return FlightDifference(n, float(np.max(np.abs(sa - sb))), float(np.max(np.abs(ua - ub))),
                            bool(np.array_equal(sa, sb) and np.array_equal(ua, ub)))
