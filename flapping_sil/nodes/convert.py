"""Numerics <-> ROS messages, REP-103/105 frames (model frame = FLU body, ENU world).

The model's world frame (x forward, y left, z up) is published as ``odom`` (ENU with the
flight direction along east) and its body frame as ``base_link`` (FLU), so positions,
body velocities and rates go to topics unchanged; attitude becomes the quaternion of the
pitch rotation about +y. Converting back, pitch is unwrapped against the previous value
so a 360° flip keeps counting (the quaternion alone cannot tell 0 from 2π).

Frame ids come from :class:`flapping_sil.topics.Frames` (the robot's namespace as a
prefix); /tf carries odom → base_link, the same pose as /ground_truth, and /tf_static
the identities base_link → imu_link and mocap → odom (``topics.STATIC_TRANSFORMS``).
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import TransformStamped, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from flapping_sil.engine.faults import FaultTransition
from flapping_sil.frames import continuous_pitch, pitch_to_quaternion
from flapping_sil.models import plant as out
from flapping_sil.msg import FaultEvent
from flapping_sil.sensors import imu as imu_mod
from flapping_sil.sensors import mocap as mocap_mod
from flapping_sil.topics import DYNAMIC_TRANSFORM, STATIC_TRANSFORMS, Frames

ROOT_FRAMES = Frames()


def imu_message(imu: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> Imu:
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = frames.imu_link      # coincident with base_link (FLU)
    msg.orientation_covariance[0] = -1.0  # no orientation estimate on this topic (REP-145)
    g = msg.angular_velocity
    g.x, g.y, g.z = (float(v) for v in imu[imu_mod.IMU_OUT_GYRO:imu_mod.IMU_OUT_GYRO + 3])
    a = msg.linear_acceleration
    a.x, a.y, a.z = (float(v) for v in imu[imu_mod.IMU_OUT_ACCEL:imu_mod.IMU_OUT_ACCEL + 3])
    return msg


def imu_vector(msg: Imu) -> np.ndarray:
    g, a = msg.angular_velocity, msg.linear_acceleration
    return np.array([g.x, g.y, g.z, a.x, a.y, a.z])


def ground_truth_message(y: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frames.odom
    msg.child_frame_id = frames.base_link
    p = msg.pose.pose.position
    p.x, p.y, p.z = float(y[out.OUT_POS_X]), float(y[out.OUT_POS_Y]), float(y[out.OUT_POS_Z])
    q = msg.pose.pose.orientation
    q.w, q.x, q.y, q.z = pitch_to_quaternion(float(y[out.OUT_PITCH]))
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    v.x, v.y, v.z = float(y[out.OUT_VEL_U]), float(y[out.OUT_VEL_V]), float(y[out.OUT_VEL_W])
    w.x, w.y, w.z = float(y[out.OUT_RATE_P]), float(y[out.OUT_RATE_Q]), float(y[out.OUT_RATE_R])
    return msg


def body_state_message(x: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> Odometry:
    """A 6-DOF body state (flapping_sil.models.rigid_body layout: position, qw..qz, body
    velocity, body rate) as Odometry: pose in odom, twist in base_link (REP-105)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frames.odom
    msg.child_frame_id = frames.base_link
    p = msg.pose.pose.position
    p.x, p.y, p.z = float(x[0]), float(x[1]), float(x[2])
    q = msg.pose.pose.orientation
    q.w, q.x, q.y, q.z = float(x[3]), float(x[4]), float(x[5]), float(x[6])
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    v.x, v.y, v.z = float(x[7]), float(x[8]), float(x[9])
    w.x, w.y, w.z = float(x[10]), float(x[11]), float(x[12])
    return msg


def body_state(msg: Odometry) -> np.ndarray:
    """The 13 body states of an Odometry (:func:`body_state_message`'s inverse, bit for bit)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z, w.x, w.y, w.z])


def velocity_setpoint_message(velocity: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> TwistStamped:
    """A commanded flight velocity [m/s, world frame] as TwistStamped in odom (no rotation
    commanded: angular zero)."""
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frames.odom
    v = msg.twist.linear
    v.x, v.y, v.z = (float(c) for c in velocity)
    return msg


def velocity_setpoint(msg: TwistStamped, frames: Frames = ROOT_FRAMES) -> np.ndarray:
    """The commanded velocity of a TwistStamped (:func:`velocity_setpoint_message`'s
    inverse, bit for bit); ValueError for another frame or a rotation command, which no
    wingbeat controller here flies."""
    if msg.header.frame_id != frames.odom:
        raise ValueError(f"the velocity set point must be in {frames.odom}, not {msg.header.frame_id!r}")
    w = msg.twist.angular
    if (w.x, w.y, w.z) != (0.0, 0.0, 0.0):
        raise ValueError(f"a rotation set point ({w.x}, {w.y}, {w.z}) rad/s: the controller flies velocities only")
    v = msg.twist.linear
    return np.array([v.x, v.y, v.z])


def tf_message(y: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> TFMessage:
    """/tf: odom → base_link, the ground-truth pose (the same numbers as /ground_truth)."""
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id, t.child_frame_id = (frames[f] for f in DYNAMIC_TRANSFORM)
    v = t.transform.translation
    v.x, v.y, v.z = float(y[out.OUT_POS_X]), float(y[out.OUT_POS_Y]), float(y[out.OUT_POS_Z])
    q = t.transform.rotation
    q.w, q.x, q.y, q.z = pitch_to_quaternion(float(y[out.OUT_PITCH]))
    return TFMessage(transforms=[t])


def body_tf_message(x: np.ndarray, stamp, frames: Frames = ROOT_FRAMES) -> TFMessage:
    """/tf of a 6-DOF body state (:func:`body_state_message`'s layout): odom → base_link."""
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id, t.child_frame_id = (frames[f] for f in DYNAMIC_TRANSFORM)
    v = t.transform.translation
    v.x, v.y, v.z = float(x[0]), float(x[1]), float(x[2])
    q = t.transform.rotation
    q.w, q.x, q.y, q.z = float(x[3]), float(x[4]), float(x[5]), float(x[6])
    return TFMessage(transforms=[t])


def tf_static_message(stamp, frames: Frames = ROOT_FRAMES) -> TFMessage:
    """/tf_static: every static transform in one message, as tf2's static broadcaster
    sends them; all identities (the message default)."""
    transforms = []
    for parent, child in STATIC_TRANSFORMS:
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id, t.child_frame_id = frames[parent], frames[child]
        transforms.append(t)
    return TFMessage(transforms=transforms)


class PitchUnwrapper:
    """Continuous pitch from quaternions: each reading is taken on the branch closest to
    the previous one."""

    def __init__(self, initial: float) -> None:
        self.value = initial

    def __call__(self, q) -> float:
        # the batch engine decodes with the same kernel (flapping_sil.frames), bit for bit
        self.value = continuous_pitch(float(q.w), float(q.y), self.value)
        return self.value


def pose_vector(msg: Odometry, pitch: float) -> np.ndarray:
    """The mocap's true-pose input (x, y, z, roll, pitch, yaw) from ground truth."""
    p = msg.pose.pose.position
    return np.array([p.x, p.y, p.z, 0.0, pitch, 0.0])


def mocap_message(sample: mocap_mod.MocapSample, stamp, params: mocap_mod.MocapParams,
                  frames: Frames = ROOT_FRAMES) -> Odometry:
    """A mocap sample as Odometry stamped at exposure time; pose only (covariances from
    the noise model), twist unknown (covariance -1, OptiTrack measures no velocity)."""
    m = sample.measurement
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frames.mocap          # the lab's motion-capture world, aligned with odom
    msg.child_frame_id = frames.base_link
    p = msg.pose.pose.position
    p.x, p.y, p.z = (float(m[mocap_mod.MOCAP_OUT_X + i]) for i in range(3))
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = (float(m[mocap_mod.MOCAP_OUT_QX + i]) for i in range(4))
    cov = np.zeros(36)
    cov[[0, 7, 14]] = params.position_noise_std ** 2
    cov[[21, 28, 35]] = params.attitude_noise_std ** 2
    msg.pose.covariance = cov.tolist()
    msg.twist.covariance[0] = -1.0
    return msg


def fault_message(transition: FaultTransition, stamp) -> FaultEvent:
    """A fault starting or ending (flapping_sil.engine.faults.FaultTransition)."""
    return FaultEvent(header=Header(stamp=stamp), name=transition.name, kind=transition.kind,
                      active=transition.active, start_s=float(transition.start_s), end_s=float(transition.end_s),
                      settings=transition.settings_json)


def actuator_state_message(x: np.ndarray, state_names, stamp) -> JointState:
    """Dihedral (angle, rate) and each wing pair's stroke (phase, 2π f) as joints."""
    msg = JointState()
    msg.header.stamp = stamp
    i = state_names.index
    msg.name = ["dihedral", "flapping_left", "flapping_right"]
    phase = float(x[i("flap_phase")])
    msg.position = [float(x[i("dihedral")]), phase, phase]
    msg.velocity = [float(x[i("dihedral_rate")]), 2 * math.pi * float(x[i("freq_left")]),
                    2 * math.pi * float(x[i("freq_right")])]
    return msg
