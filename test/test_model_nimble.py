"""Physics of the Nimble model (Kajak et al. 2019 §3): trim, signs, damping, limits."""

from __future__ import annotations

import functools
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.config import ConfigError
from flapping_sil.models.integrators import new_work
from flapping_sil.models.kernels import rk4_step
from flapping_sil.models.nimble import (
    S_DIH, S_FL, S_FR, S_Q, S_THETA, S_U, S_W, S_X, S_Z, U_DIH, U_FL, U_FR, Y_THRUST,
    MassConfiguration, NimbleParams, NimblePlant, hover_frequency, hover_state,
    load_configurations, load_params,
)

CONFIG = Path(__file__).resolve().parents[1] / "config" / "nimble"
# Pendulum/damping tests isolate the rigid body + CoP geometry from the in-flight
# dihedral correction (c_corr couples u into the dihedral, Eq. 17).
NO_CORR = NimbleParams(dihedral_correction=0.0)


def derivative(params: NimbleParams, **state):
    plant = NimblePlant(params)
    x = hover_state(params)
    for name, value in state.items():
        x[plant.state_names.index(name)] = value
    cmd = np.array([x[S_DIH], x[S_FL], x[S_FR]])
    return plant.derivatives(x, cmd)


def test_hover_trim_frequency_balances_weight():
    p = NimbleParams()
    f = hover_frequency(p)
    assert 2 * (p.thrust_c1 * f + p.thrust_c2) == pytest.approx(p.mass * p.gravity, rel=1e-12)
    assert f == pytest.approx(16.6, abs=0.05)  # §2.4 quotes f ≈ 16.6 Hz
    xdot, y = derivative(p)
    assert y[Y_THRUST] == pytest.approx(p.mass * p.gravity, rel=1e-12)
    assert np.max(np.abs(xdot[:10])) < 1e-12  # every acceleration zero (phase advances)


def test_pitch_rate_is_damped_by_drag_at_offset_cop():
    h = 1e-4
    for params in (NO_CORR, NimbleParams()):
        dqdot_dq = (derivative(params, q=h)[0][S_Q] - derivative(params, q=-h)[0][S_Q]) / (2 * h)
        # Analytic hover damping -b_x f l_z²/I (l_d = 0), amplified by m/(m - k): with
        # c_corr, dl_d/dt carries c_corr·du/dt and k = b_x f l_w c_corr (Eq. 12 solved).
        f = hover_frequency(params)
        k = params.drag_bx * f * params.hinge_to_cop * params.dihedral_correction
        expected = (-params.drag_bx * f * params.cop_above_com ** 2 / params.inertia_yy
                    * params.mass / (params.mass - k))
        assert dqdot_dq < 0
        assert dqdot_dq == pytest.approx(expected, rel=1e-6)


def test_forward_speed_pitches_back_pendulum_effect():
    xdot, _ = derivative(NO_CORR, u=1.0)
    assert xdot[S_Q] < 0  # CoP above CoM: drag at the CoP pitches the nose back
    f = hover_frequency(NO_CORR)
    assert xdot[S_Q] == pytest.approx(-NO_CORR.drag_bx * f * NO_CORR.cop_above_com / NO_CORR.inertia_yy,
                                      rel=1e-9)
    # and decelerates: drag opposes the motion
    assert xdot[S_U] < 0


def test_positive_dihedral_pitches_forward_then_flies_forward():
    xdot, _ = derivative(NO_CORR, dihedral=math.radians(3))
    assert xdot[S_Q] > 0  # wings back: thrust behind the CoM -> forward pitch moment
    # Integrate open loop a short while: forward pitch, then forward speed.
    plant = NimblePlant(NO_CORR)
    x = hover_state(NO_CORR)
    cmd = np.array([math.radians(3), x[S_FL], x[S_FR]])
    step = functools.partial(rk4_step, plant.kind)
    work, ys = new_work(plant.n_state), np.empty(plant.n_output)
    for _ in range(256):  # 0.5 s
        step(x, cmd, plant.params, 1 / 512, 2, work, ys)
    assert x[S_THETA] > math.radians(20)
    assert x[S_U] > 0.5 and x[S_X] > 0.05


def test_gravity_pulls_forward_when_pitched_forward():
    xdot, _ = derivative(NO_CORR, theta=0.3)
    # Thrust tilted forward at rest: gravity along body x is g·sinθ forward, and along
    # body z the thrust mg now exceeds the weight component mg·cosθ.
    assert xdot[S_U] == pytest.approx(NO_CORR.gravity * math.sin(0.3), rel=1e-9)
    assert xdot[S_W] == pytest.approx(NO_CORR.gravity * (1 - math.cos(0.3)), rel=1e-9)


def test_energy_is_conserved_without_drag_or_thrust():
    # Flapping stopped (f = 0): no thrust, no drag; tumbling free flight keeps
    # kinetic + potential energy. Fails if the rigid-body coupling or gravity signs are off.
    p = dataclasses.replace(NO_CORR, freq_min_hz=0.0)
    plant = NimblePlant(p)
    x = np.zeros(plant.n_state)
    x[S_U], x[S_W], x[S_Q], x[S_THETA] = 1.3, -0.4, 7.0, 0.2
    cmd = np.zeros(plant.n_input)

    def energy(s):
        return 0.5 * p.mass * (s[S_U] ** 2 + s[S_W] ** 2) + 0.5 * p.inertia_yy * s[S_Q] ** 2 + p.mass * p.gravity * s[S_Z]

    e0 = energy(x)
    step = functools.partial(rk4_step, plant.kind)
    work, ys = new_work(plant.n_state), np.empty(plant.n_output)
    for _ in range(1024):
        step(x, cmd, plant.params, 1 / 512, 4, work, ys)
    assert abs(energy(x) - e0) / e0 < 1e-9
    # ... while the motion is not trivial
    assert abs(x[S_THETA] - 0.2) > 10.0


@pytest.mark.parametrize("c_corr", [0.0, 0.094, 0.175])
def test_rk4_converges_at_fourth_order(c_corr):
    plant = NimblePlant(NimbleParams(dihedral_correction=c_corr))
    step = functools.partial(rk4_step, plant.kind)

    def final(n_sub):
        x = hover_state(plant.record)
        x[S_Q] = 2.0
        x[S_U] = 0.5
        cmd = np.array([0.2, 20.0, 20.0])
        work, ys = new_work(plant.n_state), np.empty(plant.n_output)
        for _ in range(64):
            step(x, cmd, plant.params, 1 / 32, n_sub, work, ys)
        return x.copy()

    # steps of 1/64 and 1/128 s: at 1/32 s the error ratio is not yet asymptotic (6-21
    # depending on c_corr), from 1/64 s on it is 13.7-16
    ref = final(64)
    e2 = np.linalg.norm(final(2) - ref)
    e4 = np.linalg.norm(final(4) - ref)
    assert 12 < e2 / e4 < 20  # 2^4 = 16 for a 4th-order method


def test_actuator_limits_and_dynamics():
    p = NimbleParams()
    plant = NimblePlant(p)
    x = hover_state(p)
    cmd = np.array([math.radians(90), 40.0, -5.0])
    step = functools.partial(rk4_step, plant.kind)
    work, ys = new_work(plant.n_state), np.empty(plant.n_output)
    for _ in range(2048):  # 4 s: servo and motors settle
        step(x, cmd, plant.params, 1 / 512, 1, work, ys)
    assert x[S_DIH] == pytest.approx(math.radians(p.dihedral_limit_deg), rel=1e-6)
    assert x[S_FL] == pytest.approx(p.freq_max_hz, rel=1e-6)
    assert x[S_FR] == pytest.approx(p.freq_min_hz, abs=1e-6)


def test_flapping_first_order_time_constant():
    p = NimbleParams()
    plant = NimblePlant(p)
    x = hover_state(p)
    f0 = x[S_FL]
    cmd = np.array([0.0, 20.0, 20.0])
    step = functools.partial(rk4_step, plant.kind)
    work, ys = new_work(plant.n_state), np.empty(plant.n_output)
    n = round(p.flapping_tau * 4096)
    for _ in range(n):
        step(x, cmd, plant.params, 1 / 4096, 1, work, ys)
    # after one time constant: 1 - 1/e of the step
    assert (x[S_FL] - f0) / (20.0 - f0) == pytest.approx(1 - math.exp(-n / 4096 / p.flapping_tau), rel=1e-6)


def test_dihedral_servo_second_order_overshoot():
    p = NimbleParams()
    plant = NimblePlant(p)
    x = hover_state(p)
    cmd = np.array([0.1, x[S_FL], x[S_FR]])
    step = functools.partial(rk4_step, plant.kind)
    work, ys = new_work(plant.n_state), np.empty(plant.n_output)
    peak = 0.0
    for _ in range(1024):
        step(x, cmd, plant.params, 1 / 2048, 1, work, ys)
        peak = max(peak, x[S_DIH])
    zeta = p.dihedral_zeta
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    assert (peak - 0.1) / 0.1 == pytest.approx(expected, rel=1e-3)


def test_shipped_parameter_sets_are_table_2():
    cl = load_params(CONFIG / "closed_loop.yaml")
    table2 = load_params(CONFIG / "closed_loop_table2.yaml")
    ol = load_params(CONFIG / "open_loop.yaml")
    assert cl == NimbleParams()
    # the shipped default differs from Table 2's CL column in the calibrated c_corr only
    assert table2.dihedral_correction == 0.175
    assert dataclasses.replace(table2, dihedral_correction=cl.dihedral_correction) == cl
    assert (ol.inertia_yy, ol.cop_above_com) == (1.00e-4, 0.011)
    assert dataclasses.replace(ol, inertia_yy=cl.inertia_yy, cop_above_com=cl.cop_above_com) == table2


def test_configurations_shift_cop_and_inertia():
    configs = load_configurations(CONFIG / "configurations.yaml")
    base = NimbleParams()
    assert configs["balanced"].apply(base) == base
    front = configs["front_heavy"].apply(base)
    bottom = configs["bottom_heavy"].apply(base)
    assert front.cop_forward_of_com == pytest.approx(-0.0048)
    assert bottom.cop_above_com == pytest.approx(base.cop_above_com + 0.006)
    # parallel axis: battery moved d = mΔ/m_b; I += m_b d² (1 - m_b/m)
    mb, m = 0.0075, base.mass
    d = m * 0.006 / mb
    assert bottom.inertia_yy - base.inertia_yy == pytest.approx(mb * d * d * (1 - mb / m), rel=1e-12)
    assert front.inertia_yy > base.inertia_yy
    # front heavy hovers level with dihedral that puts the CoP over the CoM
    xdot, _ = derivative(front)
    assert abs(xdot[S_Q]) < 1e-12 and hover_state(front)[S_DIH] < 0


@pytest.mark.parametrize("text, key", [
    ("mass: -0.1\n", "mass"),
    ("mas: 0.03\n", "mas"),
    ("mass: fast\n", "mass"),
    ("freq_max_hz: 10.0\n", "freq_max_hz"),  # cannot hover
    ("dihedral_correction: .nan\n", "dihedral_correction"),
])
def test_bad_parameter_files_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_params(path)
    assert err.value.key == key
    assert str(path) in str(err.value)


def test_malformed_and_missing_files(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("mass: [0.1\n")
    with pytest.raises(ConfigError, match="malformed YAML: line"):
        load_params(path)
    with pytest.raises(ConfigError, match="file not found"):
        load_params(tmp_path / "absent.yaml")


def test_output_names_are_unique_so_results_name_each_signal_once():
    plant = NimblePlant()
    assert len(set(plant.output_names)) == len(plant.output_names)
