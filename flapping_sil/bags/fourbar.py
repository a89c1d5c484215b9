"""Four-bar flights as rosbag2 bags (MCAP), without rclpy: the batch flight written as the
node graph records it, and a recorded flight read back.

:func:`export_flight` flies a four-bar run with the graph's own parts
(flapping_sil.engine.fourbar_loop.FourBarPlantSide and the once-per-wingbeat regulator) and
writes what the plant and controller nodes publish, in their order and with their stamps:
``/clock``, ``/imu``, ``/ground_truth``, ``/section_state`` and ``/actuator_controls``.
:func:`read_flight` takes the sections and commands back out of any such bag (a graph
recording or an export) with the bag's own schemas, so two flights compare number for
number (:func:`compare_flights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flapping_sil.bags import cdr
from flapping_sil.bags.reader import BagError, iter_decoded
from flapping_sil.bags.writer import BagWriter, qos_profile
from flapping_sil.engine.fourbar_loop import FourBarPlantSide, RegulatedFlight
from flapping_sil.engine.fourbar_scenario import FourBarRun
from flapping_sil.models import fourbar as fb
from flapping_sil.topics import (FRAME_BASE_LINK, FRAME_IMU, FRAME_ODOM, TOPIC_ACTUATOR_CONTROLS, TOPIC_CLOCK,
                                 TOPIC_GROUND_TRUTH, TOPIC_IMU, TOPIC_SECTION_STATE, in_namespace, topic_qos)

__all__ = ["FlightDifference", "TOPIC_TYPES", "compare_flights", "export_flight", "read_flight"]

TOPIC_TYPES = {
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_IMU: "sensor_msgs/msg/Imu",
    TOPIC_GROUND_TRUTH: "nav_msgs/msg/Odometry",
    TOPIC_SECTION_STATE: "nav_msgs/msg/Odometry",
    TOPIC_ACTUATOR_CONTROLS: "flapping_sil/msg/ActuatorControls",
}


def _vector3(v: np.ndarray) -> Any:
    return cdr.new("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))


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


def _imu(imu: np.ndarray, stamp: Any) -> Any:
    """nodes.convert.imu_message, without rclpy."""
    cov = np.zeros(9)
    cov[0] = -1.0
    return cdr.new("sensor_msgs/msg/Imu", header=cdr.new("std_msgs/msg/Header", stamp=stamp, frame_id=FRAME_IMU),
                   orientation=cdr.new("geometry_msgs/msg/Quaternion", w=1.0), orientation_covariance=cov,
                   angular_velocity=_vector3(imu[0:3]), linear_acceleration=_vector3(imu[3:6]))


def export_flight(run: FourBarRun, bag: str | Path, compression: str = "zstd") -> RegulatedFlight:
    """Fly ``run`` and write it to the new bag folder ``bag`` (module docstring); returns the
    flight (sections and commands)."""
    from flapping_sil.autopilot.fourbar_regulator import OncePerWingbeatRegulator, section_coordinates

    writer = BagWriter(Path(bag), compression=compression, flush_interval_s=0.0,
                       custom_data={"robot": "fourbar", "scenario": run.name})
    for topic, type_name in TOPIC_TYPES.items():
        spec = topic_qos(topic, "lockstep")
        writer.add_topic(topic, type_name, [qos_profile(depth=spec.depth, reliability=spec.reliability,
                                                        durability=spec.durability)])
    plant = FourBarPlantSide(run)
    regulator = OncePerWingbeatRegulator(run.design.gains)
    sections = [plant.x.copy()]
    inputs = []

    def put(topic: str, msg: Any, ns: int) -> None:
        writer.write(topic, cdr.serialize(msg), ns, ns)

    def section() -> int:
        ns = round(plant.time * 1e9)
        put(TOPIC_CLOCK, cdr.new("rosgraph_msgs/msg/Clock", clock=cdr.stamp(ns)), ns)
        if plant.k == 0:
            put(TOPIC_GROUND_TRUTH, _body_state(plant.x, cdr.stamp(ns)), ns)
        put(TOPIC_SECTION_STATE, _body_state(plant.x, cdr.stamp(ns)), ns)
        return ns

    try:
        ns = section()
        for k in range(run.wingbeats):
            u = regulator.step(section_coordinates(plant.x, run.design.gains.attitude_star))
            inputs.append(u)
            put(TOPIC_ACTUATOR_CONTROLS, cdr.new(
                "flapping_sil/msg/ActuatorControls",
                header=cdr.new("std_msgs/msg/Header", stamp=cdr.stamp(ns), frame_id=FRAME_BASE_LINK),
                tick=k, controls=np.asarray(u, dtype=np.float64), names=list(fb.INPUT_NAMES)), ns)
            samples = plant.fly(u)
            for t, x, imu in zip(samples.time, samples.states, samples.imu):
                t_ns = round(float(t) * 1e9)
                put(TOPIC_CLOCK, cdr.new("rosgraph_msgs/msg/Clock", clock=cdr.stamp(t_ns)), t_ns)
                put(TOPIC_IMU, _imu(imu, cdr.stamp(t_ns)), t_ns)
                put(TOPIC_GROUND_TRUTH, _body_state(x, cdr.stamp(t_ns)), t_ns)
            sections.append(plant.x.copy())
            ns = section()
    finally:
        writer.close()
    return RegulatedFlight(np.array(sections), np.array(inputs), None)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def read_flight(bag: str | Path, namespace: str = "/") -> RegulatedFlight:
    """Sections (from ``section_state``) and commands (from ``actuator_controls``, by tick)
    of a four-bar bag; BagError if the bag has neither or they do not fit together."""
    section_topic = in_namespace(TOPIC_SECTION_STATE, namespace)
    controls_topic = in_namespace(TOPIC_ACTUATOR_CONTROLS, namespace)
    sections: list[tuple[int, np.ndarray]] = []
    controls: dict[int, np.ndarray] = {}
    for meta, msg in iter_decoded(bag, [section_topic, controls_topic]):
        if meta.topic == section_topic:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            v, w = msg.twist.twist.linear, msg.twist.twist.angular
            x = np.zeros(fb.N_STATE)
            x[:13] = [p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z, w.x, w.y, w.z]
            sections.append((_stamp_ns(msg.header), x))
        else:
            if list(msg.names) != list(fb.INPUT_NAMES):
                raise BagError(f"{bag}: {controls_topic} tick {msg.tick}: names {list(msg.names)} are not the "
                               f"four-bar's {list(fb.INPUT_NAMES)}")
            controls[int(msg.tick)] = np.asarray(msg.controls, dtype=float)
    if not sections:
        raise BagError(f"{bag}: no {section_topic}: not a four-bar flight (or another namespace: --namespace)")
    sections.sort(key=lambda s: s[0])
    n = len(sections) - 1
    missing = [k for k in range(n) if k not in controls]
    if missing:
        raise BagError(f"{bag}: {controls_topic} has no command for wingbeat {missing[0]} of {n}")
    return RegulatedFlight(np.array([s[1] for s in sections]), np.array([controls[k] for k in range(n)]), None)


@dataclass(frozen=True)
class FlightDifference:
    wingbeats: int
    max_state_difference: float      # over every section and body state (SI units)
    max_input_difference: float      # s
    identical: bool                  # bit for bit


def compare_flights(a: RegulatedFlight, b: RegulatedFlight) -> FlightDifference:
    """How far two four-bar flights are apart, over the wingbeats both flew."""
    n = min(len(a.inputs), len(b.inputs))
    if n == 0:
        raise ValueError("a flight without wingbeats cannot be compared")
    sa, sb = a.sections[:n + 1, :13], b.sections[:n + 1, :13]
    ua, ub = a.inputs[:n], b.inputs[:n]
    return FlightDifference(n, float(np.max(np.abs(sa - sb))), float(np.max(np.abs(ua - ub))),
                            bool(np.array_equal(sa, sb) and np.array_equal(ua, ub)))
