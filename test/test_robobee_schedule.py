"""The RoboBee's set points as a pilot commands them: flight velocities, the trim map that
turns each into a trim and a regulator, the regulator switching between them in flight,
and the turn scenario that flies a schedule of them."""

import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis import robobee_control as rc
from flapping_sil.analysis import robobee_trim as tr
from flapping_sil.autopilot.robobee_regulator import ScheduledRegulator, WingbeatRegulator, body_coordinates
from flapping_sil.config import ConfigError
from flapping_sil.engine.wingbeat_run import fly_parts, load_wingbeat_run
from flapping_sil.models import robobee as rb

MODEL = rb.default_model()
SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"


@pytest.fixture(scope="module")
def designs():
    hover = tr.hover_set_point(MODEL)
    forward = tr.longitudinal_set_point(MODEL, 0.5, 0.0, guess=hover)
    sideways = tr.lateral_set_point(MODEL, 0.5, 0.0, guess=hover)
    return {name: (sp, rc.design_regulator(MODEL, sp).gains)
            for name, sp in (("hover", hover), ("forward", forward), ("sideways", sideways))}


def test_a_set_points_flight_velocity_points_its_way(designs):
    """Regression: the regulator's reference point of a sideways set point moved forward
    (every design took the longitudinal direction)."""
    assert designs["sideways"][1].velocity_world.tolist() == [0.0, 0.5, 0.0]
    assert designs["forward"][1].velocity_world.tolist() == [0.5, 0.0, 0.0]
    climb = tr.flight_velocity(1.0, 30.0, "longitudinal")
    np.testing.assert_allclose(climb, [math.sqrt(3) / 2, 0.0, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.flight_velocity(1.0, -90.0, "lateral"), [0.0, 0.0, -1.0], atol=1e-15)
    with pytest.raises(ValueError, match="direction"):
        tr.flight_velocity(1.0, 0.0, "backward")


def test_a_velocity_gives_back_its_set_point(designs):
    hover = designs["hover"][0]
    sideways = tr.set_point_of_velocity(MODEL, tr.flight_velocity(0.5, 0.0, "lateral"), guess=hover)
    assert (sideways.direction, sideways.speed, sideways.climb_deg) == ("lateral", 0.5, 0.0)
    np.testing.assert_allclose(sideways.state, designs["sideways"][0].state, atol=1e-9)
    climbing = tr.set_point_of_velocity(MODEL, tr.flight_velocity(0.3, 20.0, "longitudinal"), guess=hover)
    assert climbing.direction == "longitudinal"
    assert climbing.speed == pytest.approx(0.3, abs=1e-15) and climbing.climb_deg == pytest.approx(20.0, abs=1e-12)
    for velocity in ([-0.2, 0.0, 0.0], [0.0, -0.2, 0.0], [0.2, 0.2, 0.0], [math.nan, 0.0, 0.0]):
        with pytest.raises(ValueError):
            tr.set_point_of_velocity(MODEL, np.array(velocity))


def test_switching_set_points_keeps_the_reference_point_and_the_stroke(designs):
    hover, forward = designs["hover"][1], designs["forward"][1]
    regulator = WingbeatRegulator(hover)
    x = designs["hover"][0].state.copy()
    x[rb.S_Z] += 0.01                                   # 1 cm high: the feedback moves the stroke
    for _ in range(5):
        regulator.step(body_coordinates(x, hover.attitude_star))
    before, stroke = regulator.reference(5), regulator.stroke.copy()
    assert np.any(stroke != 0.0)
    regulator.switch_to(forward)
    after = regulator.reference(5)
    np.testing.assert_array_equal(after[:3], before[:3])                 # no jump in position
    np.testing.assert_array_equal(after[3:], forward.body_star[3:])     # the new orbit's attitude and velocity
    np.testing.assert_array_equal(regulator.stroke, stroke)
    np.testing.assert_allclose(regulator.reference(25)[:3] - after[:3], 20 * forward.period * np.array([0.5, 0, 0]),
                               atol=1e-15)
    # a scheduled regulator with one set point is the plain one, bit for bit
    plain, scheduled = WingbeatRegulator(hover), ScheduledRegulator(hover)
    for _ in range(3):
        assert np.array_equal(plain.step(body_coordinates(x, hover.attitude_star)), scheduled.step(x, hover))


def test_the_turn_flies_its_schedule_and_the_graphs_parts_fly_it_alike():
    """robobee_turn: hover, 0.5 m/s forward from wingbeat 20, 0.5 m/s to the left from
    wingbeat 80, hover from 140. At the end of each leg the robot flies the commanded
    velocity (averaged over a wingbeat) within 10 % of the 0.5 m/s, and it is back within
    a millimetre of the moving reference point at the end; the graph's parts (pilot set
    points through the trim map) equal the batch loop bit for bit."""
    run = load_wingbeat_run(SCENARIOS / "robobee_turn.yaml")
    flight = run.fly_batch()
    period = MODEL.period
    position = flight.sections[:, rb.S_X:rb.S_Z + 1]
    for end, commanded in ((79, [0.5, 0.0, 0.0]), (139, [0.0, 0.5, 0.0]), (259, [0.0, 0.0, 0.0])):
        velocity = (position[end + 1] - position[end]) / period
        np.testing.assert_allclose(velocity, commanded, atol=0.05, err_msg=f"wingbeat {end}")
        np.testing.assert_array_equal(run.set_point_at(end), commanded)
    assert position[259, 0] > 0.1 and position[259, 1] > 0.1           # it went forward, then left
    assert float(run.describe(flight).split("final position error ")[1].split(" mm")[0]) < 1.0
    parts = fly_parts(run)
    assert np.array_equal(parts.sections, flight.sections) and np.array_equal(parts.inputs, flight.inputs)


def test_the_controller_designs_a_new_set_point_when_it_is_first_commanded(tmp_path):
    run = load_wingbeat_run(SCENARIOS / "robobee_hover.yaml")
    controller = run.make_controller(None)
    body = run.body(run.make_plant().x)
    u_hover = controller.step(body, np.zeros(3))
    u_forward = controller.step(body, tr.flight_velocity(0.25, 0.0, "longitudinal"))   # not in the scenario
    assert np.all(np.isfinite(u_forward)) and not np.array_equal(u_hover, u_forward)
    with pytest.raises(ValueError, match=r"\+x \(longitudinal\) or \+y"):
        controller.step(body, np.array([0.2, 0.2, 0.0]))
    # saved gains fly their own set point only
    gains = tmp_path / "hover.npz"
    rc.design_regulator(MODEL, tr.hover_set_point(MODEL)).gains.save(gains)
    saved = run.make_controller(str(gains))
    assert np.all(np.isfinite(saved.step(body, np.zeros(3))))
    with pytest.raises(ValueError, match="saved gains fly at"):
        saved.step(body, np.array([0.5, 0.0, 0.0]))


@pytest.mark.parametrize("edit, key, message", [
    (("set_points:", "set_point: {speed: 0.0}\nset_points:"), "set_points", "not both"),
    (("from_wingbeat: 80", "from_wingbeat: 20"), "set_points", "must start at 0 and increase"),
    (("direction: lateral", "direction: sideways"), r"set_points\[2\]\.direction", "sideways"),
    (("{from_wingbeat: 0, speed: 0.0}", "{from_wingbeat: 5, speed: 0.0}"), "set_points", "start at 0"),
    (("set_points:\n", "set_points: []\nx:\n"), "x", "unknown key"),
])
def test_a_bad_schedule_says_what_is_wrong(tmp_path, edit, key, message):
    text = (SCENARIOS / "robobee_turn.yaml").read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError, match=key) as info:
        load_wingbeat_run(bad)
    assert message in str(info.value)
