"""The RoboBee's wingbeat regulator: design on the linearised map, nonlinear closed loop."""

import math

import numpy as np
import pytest

from flapping_sil.analysis import robobee_control as rc
from flapping_sil.analysis import robobee_trim as tr
from flapping_sil.analysis.periodic import TangentSpace
from flapping_sil.autopilot.robobee_regulator import RegulatorGains, WingbeatRegulator, body_coordinates
from flapping_sil.engine.robobee_loop import fly_regulated, fly_regulated_batch
from flapping_sil.models import robobee as rb

MODEL = rb.default_model()


@pytest.fixture(scope="module")
def hover():
    sp = tr.hover_set_point(MODEL)
    return sp, rc.design_regulator(MODEL, sp)


def _deviation(flight, gains, wingbeat):
    body = body_coordinates(flight.states[wingbeat * flight.ticks_per_wingbeat], gains.attitude_star)
    return body - WingbeatRegulator(gains).reference(wingbeat)


def test_the_regulator_stabilises_the_unstable_hover_map(hover):
    _, design = hover
    assert np.abs(design.open_loop_eigenvalues).max() > 1.04        # the longitudinal mode
    assert np.abs(design.closed_loop_eigenvalues).max() < 0.95


def test_hover_recovers_from_a_large_perturbation(hover):
    """10° of pitch, −8° of roll and 0.2 m/s forward, open-loop unstable (§VII): the robot
    is back within a millimetre and a tenth of a degree of its set point in one second,
    with the input back at its trim."""
    sp, design = hover
    space = TangentSpace(rb.STATE_NAMES)
    xi = np.zeros(len(space.names))
    xi[space.names.index("rot_y")] = math.radians(10.0)
    xi[space.names.index("rot_x")] = math.radians(-8.0)
    xi[space.names.index("u")] = 0.2
    flight = fly_regulated(MODEL, design.gains, space.retract(sp.state, xi), 121)
    early = _deviation(flight, design.gains, 30)
    late = _deviation(flight, design.gains, 120)
    assert np.abs(early[:3]).max() > 1e-3                 # it did fly off
    assert np.abs(late[:3]).max() < 1e-3                  # m
    assert np.degrees(np.abs(late[3:5])).max() < 0.1
    assert np.abs(late[5:8]).max() < 1e-3                 # m/s
    omega_w2 = (2.0 * math.pi * MODEL.params.actuator_frequency_hz) ** 2
    scale = np.array([sp.cmd[rb.U_A], omega_w2, omega_w2, sp.cmd[rb.U_A]])
    assert np.abs(flight.inputs[-1] - sp.cmd).max() < 1e-3 * scale.min()
    assert np.all(flight.inputs >= design.gains.u_min) and np.all(flight.inputs <= design.gains.u_max)


def test_a_longitudinal_set_point_is_reached_from_hover(hover):
    """The 0.5 m/s set point's regulator, started from hover: the robot accelerates, then
    flies with the moving reference point (position within a millimetre after 2 s)."""
    sp, _ = hover
    forward = tr.longitudinal_set_point(MODEL, 0.5, 0.0, guess=sp)
    design = rc.design_regulator(MODEL, forward)
    flight = fly_regulated(MODEL, design.gains, sp.state, 241)
    final = flight.states[-1]
    assert final[rb.S_X] == pytest.approx(0.5 * flight.time[-1], abs=1e-3)
    assert abs(final[rb.S_Z]) < 1e-3
    assert final[rb.S_U] == pytest.approx(forward.state[rb.S_U], abs=0.02)
    assert abs(_deviation(flight, design.gains, 240)[0]) < 1e-3


def test_the_regulator_refuses_bad_measurements_and_keeps_its_state(hover):
    _, design = hover
    reg = WingbeatRegulator(design.gains)
    body = design.gains.body_star.copy()
    reg.step(body)
    before = (reg.k, reg.stroke.copy())
    bad = body.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        reg.step(bad)
    with pytest.raises(ValueError, match="11"):
        reg.step(body[:5])
    assert reg.k == before[0] and np.array_equal(reg.stroke, before[1])


def test_at_the_set_point_the_regulator_commands_the_trim(hover):
    sp, design = hover
    reg = WingbeatRegulator(design.gains)
    for _ in range(3):
        u = reg.step(reg.reference(reg.k))
        assert np.array_equal(u, np.clip(sp.cmd, design.gains.u_min, design.gains.u_max))


def test_gains_round_trip_through_a_file(hover, tmp_path):
    _, design = hover
    path = tmp_path / "gains.npz"
    design.gains.save(path)
    again = RegulatorGains.load(path)
    for field in RegulatorGains.__dataclass_fields__:
        assert np.array_equal(np.asarray(getattr(again, field)), np.asarray(getattr(design.gains, field)))


def test_the_batch_flies_each_run_as_the_single_loop_does(hover):
    """Three perturbed starts in the compiled, parallel batch: every run equals the
    one-run loop from the same start, bit for bit (states at each wingbeat, inputs)."""
    sp, design = hover
    space = TangentSpace(rb.STATE_NAMES)
    starts = []
    for k, angle in enumerate((4.0, -6.0, 9.0)):
        xi = np.zeros(len(space.names))
        xi[space.names.index("rot_y")] = math.radians(angle)
        xi[space.names.index("v")] = 0.05 * k
        starts.append(space.retract(sp.state, xi))
    states, inputs = fly_regulated_batch(MODEL, design.gains, np.array(starts), 12)
    for r, x0 in enumerate(starts):
        single = fly_regulated(MODEL, design.gains, x0, 12)
        assert np.array_equal(states[r], single.states[::single.ticks_per_wingbeat])
        assert np.array_equal(inputs[r], single.inputs)
    with pytest.raises(ValueError, match="finite rows"):
        fly_regulated_batch(MODEL, design.gains, np.full((1, rb.N_STATE), np.nan), 2)
