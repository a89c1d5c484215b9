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
