"""The four-bar robot's wingbeat-resolved model (Vejdani et al. §3-4): aerodynamic signs and
magnitudes against a hand sum of the blade elements, the passive rotation's flip, the
body's free fall, the robot's mirror symmetry, the kink-aligned integrator, and the
hovering limit cycle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flapping_sil.analysis.fourbar_trim import hover_orbit, quasi_steady_period
from flapping_sil.config import ConfigError
from flapping_sil.models import fourbar as fb
from flapping_sil.models.fourbar_wingbeat import from_control, wing_motion

MODEL = fb.default_model()
PLANT = fb.FourBarPlant(MODEL)
T = 0.057
SKEWED = np.array([0.010, 0.018, 0.016, 0.013, 0.015, 0.012])   # every segment different


def evaluate(x, u, plant=PLANT):
    xdot = np.empty(fb.N_STATE)
    y = np.empty(plant.n_output)
    fb.fourbar_evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), plant.params, xdot, y)
    return xdot, y


def at_time(t, u):
    x = fb.hover_state()
    x[fb.S_PHASE] = 2.0 * math.pi * t / float(np.sum(u[:4]))
    return x


def force(y):
    return y[fb.Y_FORCE:fb.Y_FORCE + 3], y[fb.Y_TORQUE:fb.Y_TORQUE + 3]


def hand_force_mid_stroke(model, rate):
    """|lift| = |drag| of both wings at mid-stroke, body at rest, by hand: α = θ_w = 45° on
    every strip (C_l = C_d = 1.75), U² = (σ̇ r)² + (σ̇ x)², x the quarter chord's offset
    from the rotation axis projected on the stroke direction (it turns about the flapping
    axis too)."""
    p = model.params
    n = p.strips
    dr = p.wing_length / n
    r = (np.arange(n) + 0.5) * dr
    offset = (p.pressure_centre_chord - p.pitch_axis_chord) * p.wing_chord * math.cos(math.radians(p.wing_pitch_deg))
    u2 = rate ** 2 * (r ** 2 + offset ** 2)
    return 2.0 * np.sum(0.5 * p.air_density * 1.75 * u2 * p.wing_chord * dr)


def test_mid_downstroke_lifts_up_and_drags_back_by_the_blade_element_sum():
    u = fb.symmetric_control(T)
    _, y = evaluate(at_time(u[0], u), u)          # the downstroke's peak, mid-swing
    f, tau = force(y)
    rate = y[fb.Y_SWEEP_RATE_R]
    assert y[fb.Y_SWEEP_R] == pytest.approx(0.0, abs=1e-12)
    assert rate == pytest.approx(4.0 * MODEL.phi0 / (u[0] + u[1]))
    expected = hand_force_mid_stroke(MODEL, rate)
    assert f[2] == pytest.approx(expected, rel=1e-12)          # lift up
    assert f[0] == pytest.approx(-expected, rel=1e-12)         # drag against the forward stroke
    assert f[1] == pytest.approx(0.0, abs=1e-12 * expected)    # the wings' lateral forces cancel
    assert tau[0] == pytest.approx(0.0, abs=1e-12) and tau[2] == pytest.approx(0.0, abs=1e-12)


def test_mid_upstroke_the_wing_has_flipped_lift_stays_up_and_drag_points_forward():
    u = fb.symmetric_control(T)
    _, y = evaluate(at_time(u[0] + u[1] + u[2], u), u)
    f, _ = force(y)
    assert y[fb.Y_SWEEP_RATE_R] < 0.0
    expected = hand_force_mid_stroke(MODEL, y[fb.Y_SWEEP_RATE_R])
    assert f[2] == pytest.approx(expected, rel=1e-12)
    assert f[0] == pytest.approx(expected, rel=1e-12)


def test_lift_peaks_at_45_degrees_and_drag_grows_to_90():
    u = fb.symmetric_control(T)
    x = at_time(u[0], u)

    def forces(deg):
        model = fb.FourBarModel(dataclasses.replace(MODEL.params, wing_pitch_deg=deg, pressure_centre_chord=0.0))
        f, _ = force(evaluate(x, u, fb.FourBarPlant(model))[1])
        return f[2], -f[0]

    lifts, drags = zip(*(forces(d) for d in (15.0, 30.0, 45.0, 60.0, 75.0, 90.0)))
    assert max(lifts) == lifts[2]
    assert lifts[0] == pytest.approx(lifts[4], rel=1e-12)        # sin 2α: 15° and 75° alike
    assert lifts[5] == pytest.approx(0.0, abs=1e-12 * lifts[2])  # a flat-on plate: drag only
    assert all(b > a for a, b in zip(drags, drags[1:]))
    assert drags[5] == pytest.approx(2.0 * drags[2], rel=1e-12)  # 1 − cos 2α: 2 at 90°, 1 at 45°


def test_no_force_at_a_reversal_from_rest():
    u = fb.symmetric_control(T)
    for t in (0.0, u[0] + u[1]):
        _, y = evaluate(at_time(t, u), u)
        assert np.allclose(force(y)[0], 0.0, atol=1e-15)


def test_the_model_wing_follows_the_wingbeat_module():
    """σ = −φ: the kernel's closed form of each segment equals fourbar_wingbeat's."""
    right, left = from_control(SKEWED)
    period = right.period
    t = np.linspace(0.0, period, 97, endpoint=False)
    for times, key, rate_key in ((right, fb.Y_SWEEP_R, fb.Y_SWEEP_RATE_R), (left, fb.Y_SWEEP_L, fb.Y_SWEEP_RATE_L)):
        phi, rate, _ = wing_motion(times, MODEL.phi0, t)
        got = np.array([evaluate(at_time(ti, SKEWED), SKEWED)[1][[key, rate_key]] for ti in t])
        assert np.allclose(got[:, 0], -phi, atol=1e-12)
        assert np.allclose(got[:, 1], -rate, atol=1e-9)


def test_free_fall_without_aerodynamics():
    plant = fb.FourBarPlant(MODEL, aerodynamics=False)
    u = fb.symmetric_control(T)
    x = fb.fly_wingbeat(plant, fb.hover_state(), u, 10)
    g = MODEL.params.gravity
    assert x[fb.S_W] == pytest.approx(-g * T, rel=1e-12)
    assert x[fb.S_Z] == pytest.approx(-0.5 * g * T * T, rel=1e-10)
    assert np.array_equal(x[fb.S_QW:fb.S_QZ + 1], [1.0, 0.0, 0.0, 0.0])


def test_a_symmetric_wingbeat_keeps_the_lateral_states_at_zero():
    x = fb.hover_state()
    for _ in range(5):
        x = fb.fly_wingbeat(PLANT, x, fb.symmetric_control(T, 0.45), 20)
    for i in (fb.S_Y, fb.S_QX, fb.S_QZ, fb.S_V, fb.S_P, fb.S_R):
        assert abs(x[i]) < 1e-14
    assert abs(x[fb.S_QY]) > 1e-3          # the asymmetric strokes do pitch it


def test_swapping_the_wings_mirrors_the_flight():
    """The robot is its own mirror image in the x-z plane: give the left wing the right's
    times and the lateral states change sign, the longitudinal ones stay."""
    right, left = from_control(SKEWED)
    swapped = np.array([left.t1, left.t2, left.t3, left.t4, right.t1, right.t3])
    a = fb.fly_wingbeat(PLANT, fb.hover_state(), SKEWED, 20)
    b = fb.fly_wingbeat(PLANT, fb.hover_state(), swapped, 20)
    lateral = [fb.S_Y, fb.S_QX, fb.S_QZ, fb.S_V, fb.S_P, fb.S_R]
    longitudinal = [fb.S_X, fb.S_Z, fb.S_QW, fb.S_QY, fb.S_U, fb.S_W, fb.S_Q]
    assert np.max(np.abs(a[lateral])) > 1e-4
    assert np.allclose(b[lateral], -a[lateral], rtol=1e-9, atol=1e-15)
    assert np.allclose(b[longitudinal], a[longitudinal], rtol=1e-9, atol=1e-15)


def test_the_kink_aligned_wingbeat_converges_and_agrees_with_fine_fixed_steps():
    """Aligned steps: 40 per piece (the trim's) against 160. The aerodynamics has kinks of
    its own (α passing 90° near a reversal, where the body's motion dominates the wing's),
    so the error is not a clean fourth-order one: the bound is absolute, in SI units of the
    states (m, m/s, rad/s), against states of order 0.01-1."""
    coarse = fb.fly_wingbeat(PLANT, fb.hover_state(), SKEWED, 40)
    fine = fb.fly_wingbeat(PLANT, fb.hover_state(), SKEWED, 160)
    assert np.max(np.abs(coarse[:13] - fine[:13])) < 2e-5
    assert np.max(np.abs(fine[:13])) > 0.05
    # the plant's generic fixed-step flow (kinks inside steps) converges to the same state
    from flapping_sil.analysis.wingbeat import flow
    period = float(np.sum(SKEWED[:4]))
    xf, _ = flow(PLANT, fb.hover_state(), SKEWED, period, period / 4000)
    assert np.max(np.abs(xf[:13] - fine[:13])) < 1e-4


def test_bad_control_vectors_and_parameter_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="positive durations"):
        fb.fly_wingbeat(PLANT, fb.hover_state(), [0.01, 0.01, 0.01, 0.01, 0.03, 0.01], 5)   # t_L2 < 0
    with pytest.raises(ValueError, match="positive durations"):
        fb.fly_wingbeat(PLANT, fb.hover_state(), [0.01, np.nan, 0.01, 0.01, 0.01, 0.01], 5)
    bad = tmp_path / "fourbar.yaml"
    bad.write_text("mass: -1.0\n")
    with pytest.raises(ConfigError, match="mass"):
        fb.load_model(bad)
    bad.write_text("pitch_axis_chord: 0.5\npressure_centre_chord: 0.25\n")
    with pytest.raises(ConfigError, match="behind the wing's rotation axis"):
        fb.load_model(bad)
    bad.write_text("mass: [1, 2\n")
    with pytest.raises(ConfigError):
        fb.load_model(bad)


@pytest.fixture(scope="module")
def orbit():
    return hover_orbit(MODEL)


def test_the_hover_limit_cycle_is_a_fixed_point_of_the_wingbeat_map(orbit):
    x1 = fb.fly_wingbeat(PLANT, orbit.state, orbit.control, orbit.steps_per_piece)
    assert np.max(np.abs(x1[:13] - orbit.state[:13])) < 1e-9
    # symmetric: equal segments, the downstroke half the period
    assert np.allclose(orbit.control, orbit.control[0], rtol=1e-6)
    # the frequency the paper leaves out, against the blade-element estimate at rest
    assert orbit.period == pytest.approx(quasi_steady_period(MODEL), rel=0.02)
    assert 15.0 < orbit.frequency < 20.0               # ±70°: about 18 Hz (parameter notes)


def test_the_peak_to_peak_reading_hovers_near_36_hz():
    model = fb.FourBarModel(dataclasses.replace(MODEL.params, flap_half_range_deg=35.0))
    orbit = hover_orbit(model)
    assert 30.0 < orbit.frequency < 40.0
    assert orbit.period == pytest.approx(quasi_steady_period(model), rel=0.02)
