"""RoboBee model physics (Clawson et al. 2020 §III-IV): conservation laws with the
aerodynamics off, symmetry, the sign of each input's torque, lift against amplitude."""

import dataclasses
import math

import numpy as np
import pytest

from flapping_sil.analysis.robobee_clamped import clamped_wingbeat, sideslip_velocity
from flapping_sil.analysis.wingbeat import flow
from flapping_sil.config import ConfigError
from flapping_sil.models import robobee as rb
from flapping_sil.models.kernels import KINDS
from flapping_sil.models.plant import PLANT_ROBOBEE

MODEL = rb.default_model()
T = MODEL.period
OMEGA_W = 2.0 * math.pi * MODEL.params.actuator_frequency_hz
HOVERISH = 2.9e5     # amplitude input near hover (about 33° of stroke)


def _perturbed_state(model, u_a=HOVERISH, u_p=0.0):
    x = rb.initial_state(model, u_a, u_p)
    x[rb.S_PSI_R] = 0.3
    x[rb.S_PSI_L] = -0.2
    x[rb.S_DPSI_L] = 50.0
    x[[rb.S_U, rb.S_V, rb.S_W]] = (0.1, -0.05, 0.2)
    x[[rb.S_P, rb.S_Q, rb.S_R]] = (3.0, -2.0, 1.5)
    return x


def _conservation_error(model, x0, cmd, steps):
    plant = rb.RoboBeePlant(model, aerodynamics=False)
    a = rb.mechanical_state(model, x0)
    xf, _ = flow(plant, x0, cmd, 2 * T, T / steps)
    b = rb.mechanical_state(model, xf)
    return a, b


def test_the_control_period_step_and_the_flow_take_the_same_steps():
    """``Plant.step`` (a 1 ms control tick of 24 sub-steps, what a plant node will call)
    and ``Plant.flow`` (the analysis' wingbeat map) are the same RK4 on the same kernel:
    bit-identical after a wingbeat. The RoboBee is not a branch of the batch engine's
    dispatch (its wingbeat-resolved kernel would slow that loop's compilation)."""
    plant = rb.RoboBeePlant(MODEL)
    assert plant.kind == PLANT_ROBOBEE and PLANT_ROBOBEE not in KINDS
    cmd = np.array([HOVERISH, 1e4, 2e4, 1e4])
    x0 = _perturbed_state(MODEL)
    x_step = x0.copy()
    work, ys = np.empty((5, rb.N_STATE)), np.empty(plant.n_output)
    for _ in range(25):                       # 25 ms = 3 wingbeats
        plant.step(x_step, cmd, plant.params, 1e-3, 24, work, ys)
    x_flow, _ = flow(plant, x0, cmd, 25e-3, 1e-3 / 24)
    assert np.array_equal(x_step, x_flow)


def test_momentum_is_conserved_under_internal_actuation():
    """Without gravity and air, the actuators and hinges are internal forces: the total
    linear momentum and the angular momentum about a fixed point stay constant while the
    wings flap asymmetrically (all four inputs on, a tumbling body). The error falls at
    RK4's h⁴: the equations of motion, not just the integrator, conserve them."""
    model = rb.RoboBeeModel(dataclasses.replace(MODEL.params, gravity=0.0), MODEL.wing)
    x0 = _perturbed_state(model)
    cmd = np.array([HOVERISH, 0.05 * OMEGA_W ** 2, 0.1 * OMEGA_W ** 2, 0.2 * HOVERISH])
    errors = []
    for steps in (100, 200):
        a, b = _conservation_error(model, x0, cmd, steps)
        lin = np.abs(b["linear_momentum"] - a["linear_momentum"]).max() / np.abs(a["linear_momentum"]).max()
        ang = np.abs(b["angular_momentum"] - a["angular_momentum"]).max() / np.abs(a["angular_momentum"]).max()
        errors.append((lin, ang))
    assert errors[1][0] < 1e-6 and errors[1][1] < 1e-5
    assert errors[0][0] / errors[1][0] > 10.0 and errors[0][1] / errors[1][1] > 10.0


def test_energy_is_conserved_with_the_strokes_held():
    """Strokes held at zero (no drive), no air: body, wings, hinge springs and gravity form
    a conservative system; kinetic + potential energy stays constant over two wingbeats of
    free tumbling and hinge oscillation."""
    x0 = _perturbed_state(MODEL, u_a=0.0)
    a, b = _conservation_error(MODEL, x0, np.zeros(4), 200)
    e0 = a["kinetic"] + a["potential"]
    e1 = b["kinetic"] + b["potential"]
    assert abs(e1 - e0) < 1e-8 * a["kinetic"]
    # and it is a real exchange, not a frozen state
    assert abs(b["kinetic"] - a["kinetic"]) > 1e-3 * a["kinetic"]


def test_a_free_hinge_with_aerodynamics_off_oscillates_at_its_natural_frequency():
    """Body clamped, strokes held: the wing pitches on its spring at √(k_w / I_hinge)."""
    plant = rb.RoboBeePlant(MODEL, aerodynamics=False, clamped=True)
    model_g0 = rb.RoboBeeModel(dataclasses.replace(MODEL.params, gravity=0.0), MODEL.wing)
    plant = rb.RoboBeePlant(model_g0, aerodynamics=False, clamped=True)
    x = rb.initial_state(model_g0)
    x[rb.S_PSI_R] = 1e-4
    step = T / 400
    _, states = flow(plant, x, np.zeros(4), 4 * T, step, record_every=1)
    psi = states[:, rb.S_PSI_R]
    crossings = np.nonzero(np.diff(np.sign(psi)) > 0)[0]
    measured = 2.0 * math.pi / (np.mean(np.diff(crossings)) * step)
    expected = math.sqrt(MODEL.params.hinge_stiffness / MODEL.wing_mass.pitch_inertia)
    assert measured == pytest.approx(expected, rel=2e-3)


def test_symmetric_inputs_give_no_lateral_motion():
    """u_y = u_r = 0 from a symmetric state: over ten wingbeats of free flight the robot
    stays in its sagittal plane and the wings mirror each other, to rounding."""
    plant = rb.RoboBeePlant(MODEL)
    x0 = rb.initial_state(MODEL, HOVERISH, 0.02 * OMEGA_W ** 2)
    x0[rb.S_U] = 0.3
    x0[rb.S_QW:rb.S_QZ + 1] = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)
    cmd = np.array([HOVERISH, 0.02 * OMEGA_W ** 2, 0.0, 0.0])
    _, states = flow(plant, x0, cmd, 10 * T, T / 200, record_every=50)
    lateral = states[:, [rb.S_Y, rb.S_QX, rb.S_QZ, rb.S_V, rb.S_P, rb.S_R]]
    assert np.abs(lateral).max() < 1e-12
    assert np.abs(states[:, rb.S_PSI_R] - states[:, rb.S_PSI_L]).max() < 1e-12
    # while the longitudinal motion is large
    assert np.abs(states[:, rb.S_Q]).max() > 1.0


def _clamped_means(cmd, forward_speed=0.0):
    """Wingbeat means of the aerodynamic force and torque with the body clamped."""
    means = clamped_wingbeat(MODEL, cmd, np.array([forward_speed, 0.0, 0.0]))
    return means.force, means.torque


def test_a_symmetric_hover_wingbeat_has_no_mean_torque_or_side_force():
    """x-mirror symmetry with a half-period shift (φ(t+T/2) = −φ(t)) cancels the mean
    forward force and all mean torques of a clamped hovering robot; the lift remains."""
    force, torque = _clamped_means(np.array([HOVERISH, 0.0, 0.0, 0.0]))
    weight = MODEL.params.mass * MODEL.params.gravity
    assert force[2] > 0.9 * weight
    assert np.abs(force[:2]).max() < 1e-6 * force[2]
    assert np.abs(torque).max() < 1e-6 * force[2] * MODEL.params.hinge_height


def test_each_input_torques_the_body_as_derived():
    """Signs of Fig. 3 in the FLU body frame (docs/robobee.md, Inputs): u_p > 0 moves both
    mean strokes back, lift acts behind G and tilts the thrust forward (+y torque, and a
    forward force); u_r > 0 raises the right wing's amplitude, its extra lift rolls the
    right side up (−x torque) and adds a force to the left (+y); u_y shifts the mean
    strokes oppositely, which in hover only rotates the wingbeat about the body axis and
    so leaves every torque unchanged — its yaw authority appears with airspeed."""
    base_f, base_t = _clamped_means(np.array([HOVERISH, 0.0, 0.0, 0.0]))
    lever = MODEL.params.hinge_height * base_f[2]
    f, t = _clamped_means(np.array([HOVERISH, 0.1 * OMEGA_W ** 2, 0.0, 0.0]))
    assert t[1] > 0.05 * lever and f[0] > 0.0
    assert abs(t[0]) < 1e-6 * lever and abs(t[2]) < 1e-6 * lever
    f, t = _clamped_means(np.array([HOVERISH, 0.0, 0.0, 0.1 * HOVERISH]))
    assert t[0] < -0.05 * lever and f[1] > 0.0
    assert abs(t[1]) < 1e-6 * lever and abs(t[2]) < 1e-6 * lever
    yaw = np.array([HOVERISH, 0.0, 0.1 * OMEGA_W ** 2, 0.0])
    f, t = _clamped_means(yaw)
    assert np.abs(t).max() < 1e-6 * lever
    _, t_plus = _clamped_means(yaw, forward_speed=1.0)
    _, t_minus = _clamped_means(yaw * np.array([1, 1, -1, 1]), forward_speed=1.0)
    assert t_plus[2] != pytest.approx(t_minus[2], abs=1e-3 * abs(t_plus[2]))
    assert t_plus[2] == pytest.approx(-t_minus[2], rel=1e-6)


def test_lift_grows_with_stroke_amplitude_and_hover_is_inside_the_joint_limit():
    lifts = [_clamped_means(np.array([u, 0.0, 0.0, 0.0]))[0][2] for u in (2.0e5, 2.9e5, 3.8e5)]
    assert lifts[0] < lifts[1] < lifts[2]
    # lift ∝ amplitude² for quasi-steady forces at fixed pitch kinematics: roughly
    assert lifts[2] / lifts[0] == pytest.approx((3.8 / 2.0) ** 2, rel=0.25)
    weight = MODEL.params.mass * MODEL.params.gravity
    assert lifts[0] < weight < lifts[2]
    assert math.degrees(rb.stroke_amplitude(MODEL, 3.8e5)) < MODEL.params.stroke_limit_deg


def test_the_stroke_follows_eq_14():
    """Steady stroke of Eq. 14: amplitude (u_a/2)/|ω_w² − ω_f² + 2iζω_wω_f|, bias −u_p/ω_w²."""
    plant = rb.RoboBeePlant(MODEL)
    u_p = 0.05 * OMEGA_W ** 2
    x = rb.initial_state(MODEL, HOVERISH, u_p)
    _, states = flow(plant, x, np.array([HOVERISH, u_p, 0.0, 0.0]), T, T / 200, record_every=1)
    phi = states[:, rb.S_PHI_R]
    assert 0.5 * (phi.max() - phi.min()) == pytest.approx(rb.stroke_amplitude(MODEL, HOVERISH), rel=1e-4)
    assert phi[:-1].mean() == pytest.approx(-u_p / OMEGA_W ** 2, abs=1e-6)


def test_wing_mass_properties_match_the_published_inertias():
    wm = MODEL.wing_mass
    assert 45e-12 <= wm.stroke_inertia <= 51e-12       # kg m², published 45-51 mg mm²
    assert wm.pitch_inertia == pytest.approx(1.5e-12, rel=0.05)
    assert MODEL.wing.area() == pytest.approx(55e-6, rel=0.01)
    assert MODEL.wing.moment(2) == pytest.approx(5.14e-9, rel=0.01)
    assert MODEL.wing.moment(3) == pytest.approx(5.71e-11, rel=0.01)


@pytest.mark.parametrize("chord, problem", [
    ("wing_chord: {stations_mm: [1, 2], chords_mm: [1]}", "one chord per station"),
    ("wing_chord: {stations_mm: [2, 1], chords_mm: [1, 1]}", "increase"),
    ("wing_chord: {stations_mm: [1, 2], chords_mm: [1, -1]}", "non-negative"),
    ("wing_chord: {stations_mm: [1, .nan], chords_mm: [1, 1]}", "finite"),
    ("wing_chord: [1, 2]", "stations_mm and chords_mm"),
    ("", "stations_mm and chords_mm"),
])
def test_a_malformed_chord_table_is_refused(tmp_path, chord, problem):
    path = tmp_path / "bee.yaml"
    path.write_text(chord + "\n")
    with pytest.raises(ConfigError, match=problem):
        rb.load_model(path)


def test_unknown_keys_and_heavy_wings_are_refused(tmp_path):
    table = "wing_chord: {stations_mm: [3, 15], chords_mm: [4, 1]}\n"
    (tmp_path / "a.yaml").write_text(table + "wing_mas: 1e-6\n")
    with pytest.raises(ConfigError, match="unknown key"):
        rb.load_model(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text(table + "wing_mass: 5.0e-5\n")
    with pytest.raises(ConfigError, match="outweigh"):
        rb.load_model(tmp_path / "b.yaml")


def test_a_sideslip_lowers_the_mean_wing_pitch_windward_first():
    """§VIII, Fig. 19 (the model's prediction): in a 0.5 m/s wind the magnitudes of both
    wings' mean pitch angles are largest in a direct headwind (β = 0, equal on both wings)
    and fall as the sideslip grows, asymmetrically: the windward (left, β > 0) wing's more."""
    cmd = np.array([HOVERISH, 0.0, 0.0, 0.0])
    head = clamped_wingbeat(MODEL, cmd, sideslip_velocity(0.5, 0.0))
    side = clamped_wingbeat(MODEL, cmd, sideslip_velocity(0.5, 30.0))
    assert abs(head.pitch_right) > math.radians(1.0)
    assert head.pitch_right == pytest.approx(head.pitch_left, rel=1e-9)
    assert abs(side.pitch_left) < abs(head.pitch_left) and abs(side.pitch_right) < abs(head.pitch_right)
    assert abs(side.pitch_left) < abs(side.pitch_right)


def test_a_sideslip_makes_the_restoring_roll_and_yaw_of_the_lateral_mode():
    """§VIII, Fig. 20 and its sentence: at β = 30° both ΔF₁ and ΔF₃ (Eq. 70, the paper's
    body frame: x forward, z down) decrease as the wind grows, giving positive roll and yaw
    torques (paper frame: right wing down, nose right) — the roll-yaw coupling of the
    lateral mode. In FLU: ΔF₃ (z up) grows, roll torque > 0, yaw torque < 0."""
    cmd = np.array([HOVERISH, 0.0, 0.0, 0.0])
    runs = [clamped_wingbeat(MODEL, cmd, sideslip_velocity(v, 30.0)) for v in (0.25, 0.5, 1.0)]
    df1 = [r.delta_force[0] for r in runs]
    df3_paper = [-r.delta_force[2] for r in runs]
    assert df1[0] > df1[1] > df1[2] and df3_paper[0] > df3_paper[1] > df3_paper[2]
    for r in runs:
        assert r.torque[0] > 0.0 and r.torque[2] < 0.0
