"""Pitch across topics (flapping_sil.frames): the quaternion round trip is not exact, so
the batch engine applies the very decoding the nodes do, and both see the same bits."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time

from flapping_sil.frames import continuous_pitch, pitch_quaternion, pitch_to_quaternion, transported_pitch
from flapping_sil.models import plant as out
from flapping_sil.nodes import convert
from flapping_sil.sensors.mocap import MOCAP_N_OUT, MOCAP_OUT_PITCH, MOCAP_OUT_QW, MOCAP_OUT_QY, MocapParams, MocapSample


def walk(n: int = 20000) -> np.ndarray:
    """A pitch history with small steps and two full forward flips."""
    rng = np.random.default_rng(7)
    return np.cumsum(rng.normal(0.0, 0.01, n)) + np.linspace(0.0, 4.0 * math.pi, n)


def test_the_round_trip_moves_some_pitches_by_an_ulp():
    # why the engine must model it: one ulp can flip a step of the integer command filter
    thetas = np.random.default_rng(3).uniform(-3.0, 3.0, 20000)
    moved = [t for t in thetas if 2.0 * math.atan2(*reversed(pitch_quaternion(t))) != t]
    assert moved and all(abs(2.0 * math.atan2(*reversed(pitch_quaternion(t))) - t) < 1e-14 for t in moved)


def test_ground_truth_decoded_by_a_node_equals_the_engines_transport_bit_for_bit():
    thetas = walk()
    unwrap = convert.PitchUnwrapper(float(thetas[0]))
    engine = float(thetas[0])
    y = np.zeros(out.N_RIGID_BODY_OUTPUTS)
    for theta in thetas:
        y[out.OUT_PITCH] = theta
        node = unwrap(convert.ground_truth_message(y, Time()).pose.pose.orientation)
        engine = transported_pitch(float(theta), engine)
        assert node == engine
    assert abs(engine - thetas[-1]) < 1e-12           # kept counting through both flips


def test_mocap_sample_decoded_by_the_autopilot_equals_the_engines_bit_for_bit():
    params = MocapParams()
    unwrap = convert.PitchUnwrapper(0.0)
    engine = 0.0
    for theta in walk(5000):
        m = np.zeros(MOCAP_N_OUT)
        m[MOCAP_OUT_PITCH] = theta
        m[MOCAP_OUT_QW], m[MOCAP_OUT_QY] = pitch_quaternion(float(theta))
        msg = convert.mocap_message(MocapSample(0, 0.0, 0.0, m), Time(), params)
        engine = continuous_pitch(m[MOCAP_OUT_QW], m[MOCAP_OUT_QY], engine)
        assert unwrap(msg.pose.pose.orientation) == engine


def test_quaternion_is_a_pure_pitch_rotation():
    w, x, y, z = pitch_to_quaternion(0.7)
    assert (x, z) == (0.0, 0.0) and math.isclose(w * w + y * y, 1.0, rel_tol=1e-15)
    assert math.isclose(2.0 * math.atan2(y, w), 0.7, rel_tol=1e-15)


# ------------------------------------------------------------------ frame names (topics.py)
def test_robot_frames_carry_the_namespace_and_the_mocap_world_does_not():
    import pytest

    from flapping_sil import topics

    assert [topics.frame_id(f, "/") for f in topics.ALL_FRAMES] == ["odom", "base_link", "imu_link", "mocap"]
    assert [topics.frame_id(f, "") for f in topics.ALL_FRAMES] == ["odom", "base_link", "imu_link", "mocap"]
    assert [topics.frame_id(f, "/nimble1") for f in topics.ALL_FRAMES] == \
        ["nimble1/odom", "nimble1/base_link", "nimble1/imu_link", "mocap"]
    assert topics.frame_id("base_link", "/lab/nimble2/") == "lab/nimble2/base_link"   # tf2: no leading slash
    assert topics.Frames.of("/nimble1") == topics.Frames("nimble1/odom", "nimble1/base_link", "nimble1/imu_link",
                                                         "mocap")
    assert topics.Frames.of("/") == topics.Frames() and topics.Frames.of("/nimble1")["imu_link"] == "nimble1/imu_link"
    with pytest.raises(ValueError, match="'map' is not one of the SIL's frames"):
        topics.frame_id("map", "/nimble1")
    with pytest.raises(KeyError, match="'world'"):
        topics.Frames()["world"]


def test_every_message_of_a_namespaced_robot_names_its_own_frames():
    from flapping_sil import topics

    frames = topics.Frames.of("/nimble1")
    y = np.zeros(out.N_RIGID_BODY_OUTPUTS)
    y[out.OUT_POS_X], y[out.OUT_POS_Z], y[out.OUT_PITCH] = 1.25, -0.5, 0.3
    assert convert.imu_message(np.zeros(6), Time(), frames).header.frame_id == "nimble1/imu_link"
    truth = convert.ground_truth_message(y, Time(), frames)
    assert (truth.header.frame_id, truth.child_frame_id) == ("nimble1/odom", "nimble1/base_link")
    mocap = convert.mocap_message(MocapSample(0, 0.0, 0.0, np.zeros(MOCAP_N_OUT)), Time(), MocapParams(), frames)
    assert (mocap.header.frame_id, mocap.child_frame_id) == ("mocap", "nimble1/base_link")
    (tf,) = convert.tf_message(y, Time(sec=2), frames).transforms
    assert (tf.header.frame_id, tf.child_frame_id, tf.header.stamp.sec) == ("nimble1/odom", "nimble1/base_link", 2)
    assert (tf.transform.translation.x, tf.transform.translation.z) == (1.25, -0.5)
    assert tf.transform.rotation == truth.pose.pose.orientation       # the pose of /ground_truth
    static = convert.tf_static_message(Time(), frames).transforms
    assert [(t.header.frame_id, t.child_frame_id) for t in static] == \
        [("nimble1/base_link", "nimble1/imu_link"), ("mocap", "nimble1/odom")]
    assert all(t.transform.rotation.w == 1.0 and t.transform.translation.x == 0.0 for t in static)


def test_tf_rate_must_be_a_whole_divisor_of_the_tick_rate():
    import pytest

    from flapping_sil import topics

    assert [topics.tf_every(r, 512.0) for r in (512.0, 256.0, 128.0, 1.0, 0.0)] == [1, 2, 4, 512, 0]
    for bad in (100.0, 1024.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="Hz must be 0 .no /tf. or the tick rate 512 Hz divided by a whole number"):
            topics.tf_every(bad, 512.0)
    assert topics.tf_depth(4) == 1024 and topics.tf_depth(1) == 4096 and topics.tf_depth(512) == 100


def test_the_motion_captures_euler_angles_are_the_zyx_angles_of_the_quaternion():
    """frames.quaternion_to_euler (the wingbeat mocap's pose): R = Rz(ψ)·Ry(θ)·Rx(φ) built
    from the angles gives the quaternion back, and each single rotation reads as itself."""
    from flapping_sil.frames import quaternion_multiply, quaternion_to_euler

    def axis(angle, i):
        q = np.zeros(4)
        q[0], q[1 + i] = math.cos(angle / 2), math.sin(angle / 2)
        return q

    for roll, pitch, yaw in ((0.3, -0.2, 1.1), (-2.5, 1.2, -3.0), (0.0, 0.5, 0.0)):
        q = quaternion_multiply(quaternion_multiply(axis(yaw, 2), axis(pitch, 1)), axis(roll, 0))
        np.testing.assert_allclose(quaternion_to_euler(q), (roll, pitch, yaw), atol=1e-12)
    np.testing.assert_allclose(quaternion_to_euler(axis(0.7, 0)), (0.7, 0.0, 0.0), atol=1e-15)
