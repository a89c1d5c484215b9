"""The four-bar robot's once-per-wingbeat control (Vejdani et al. §5.2, §6): the
linearised wingbeat map, the Eq. (5) design, the regulator's feasibility, the closed
loop's convergence in the nonlinear model, and the batch loop against the one-run loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flapping_sil.analysis import periodic
from flapping_sil.analysis.fourbar_control import RegulatorWeights, design_regulator, linearised_map
from flapping_sil.analysis.fourbar_recovery import PERTURBATIONS, perturbed_start, recovery
from flapping_sil.analysis.fourbar_trim import hover_orbit
from flapping_sil.autopilot.fourbar_regulator import (
    COORDINATES, FourBarGains, OncePerWingbeatRegulator, section_coordinates,
)
from flapping_sil.engine.fourbar_loop import RegulatedFlight, fly_regulated, fly_regulated_batch
from flapping_sil.models import fourbar as fb

MODEL = fb.default_model()
LONGITUDINAL = [COORDINATES.index(n) for n in ("x", "z", "rot_y", "u", "w", "q")]
LATERAL = [COORDINATES.index(n) for n in ("y", "rot_x", "rot_z", "v", "p", "r")]


@pytest.fixture(scope="module")
def orbit():
    return hover_orbit(MODEL)


@pytest.fixture(scope="module")
def design(orbit):
    return design_regulator(MODEL, orbit)


def test_the_linearised_map_predicts_a_small_perturbation(orbit, design):
    plant = fb.FourBarPlant(MODEL)
    space = periodic.TangentSpace(fb.STATE_NAMES)
    xi = np.zeros(12)
    xi[COORDINATES.index("rot_y")] = 1e-4
    xi[COORDINATES.index("v")] = 1e-4
    du = 1e-4 * orbit.period * np.array([1.0, -1.0, 0.5, 0.0, -0.5, 1.0])
    x1 = fb.fly_wingbeat(plant, space.retract(orbit.state, xi), orbit.control + du, orbit.steps_per_piece)
    x_ref = fb.fly_wingbeat(plant, orbit.state, orbit.control, orbit.steps_per_piece)
    predicted = design.a @ xi + design.b @ du
    actual = space.local(x1, x_ref)
    assert np.max(np.abs(actual - predicted)) < 1e-3 * np.max(np.abs(predicted))


def test_hover_is_unstable_open_loop_and_the_map_separates_into_two_planes(design):
    lam = np.abs(design.open_loop_eigenvalues)
    assert lam.max() > 1.05                     # hover needs control (§5)
    # translation and heading are neutral: four eigenvalues at 1
    assert np.sum(np.abs(lam - 1.0) < 1e-6) == 4
    a = design.a
    assert np.max(np.abs(a[np.ix_(LONGITUDINAL, LATERAL)])) < 1e-8
    assert np.max(np.abs(a[np.ix_(LATERAL, LONGITUDINAL)])) < 1e-8
    # t_R2 and t_R4 set both wings' stroke durations (the reversals are shared): symmetric inputs
    b = design.b
    assert np.max(np.abs(b[LATERAL][:, [1, 3]])) < 1e-8 * np.max(np.abs(b[LATERAL]))


def test_the_eq5_search_lowers_the_largest_closed_loop_eigenvalue(orbit, design):
    assert design.spectral_radius < design.bryson_radius < 1.0
    plain = design_regulator(MODEL, orbit, RegulatorWeights(decades=0.0))
    assert plain.spectral_radius == pytest.approx(design.bryson_radius, rel=1e-12)
    assert np.all(np.abs(design.log_scales) <= RegulatorWeights().decades + 1e-12)


def test_nose_down_recovery_in_about_ten_wingbeats_with_a_few_percent_period_change(orbit, design):
    """§6: "All the time intervals approach their nominal values ... after about ten
    wingbeats", and "the maximum change of the wingbeat period ... is about 4%". The paper
    gives no perturbation size: 10° nose down here (docs/fourbar.md sweeps the size)."""
    gains = design.gains
    flight = fly_regulated(MODEL, gains, perturbed_start(orbit, "nose_down", 10.0), 40, orbit.steps_per_piece)
    r = recovery(flight, orbit, gains.u_min, gains.u_max)
    assert r.settled_wingbeat is not None and 5 <= r.settled_wingbeat <= 20
    assert r.max_period_change < 0.05
    assert r.final_attitude_error < math.radians(0.5)
    assert r.final_position_error < 1e-3
    assert not r.saturated


def test_every_small_perturbation_is_recovered(orbit, design):
    gains = design.gains
    starts = np.array([perturbed_start(orbit, kind, 2.0 if PERTURBATIONS[kind][0] != "velocity" else 0.05)
                       for kind in PERTURBATIONS])
    sections, inputs = fly_regulated_batch(MODEL, gains, starts, 80, orbit.steps_per_piece)
    for i, kind in enumerate(PERTURBATIONS):
        r = recovery(RegulatedFlight(sections[i], inputs[i], None), orbit, gains.u_min, gains.u_max)
        assert r.settled_wingbeat is not None, kind
        assert r.final_attitude_error < math.radians(0.2), kind
        assert r.final_position_error < 5e-3, kind


def test_the_batch_loop_equals_the_one_run_loop_bit_for_bit(orbit, design):
    starts = np.array([perturbed_start(orbit, "nose_down", 5.0), perturbed_start(orbit, "roll", 2.0)])
    sections, inputs = fly_regulated_batch(MODEL, design.gains, starts, 12, orbit.steps_per_piece)
    for i in range(2):
        one = fly_regulated(MODEL, design.gains, starts[i], 12, orbit.steps_per_piece)
        assert np.array_equal(one.sections, sections[i])
        assert np.array_equal(one.inputs, inputs[i])


def test_without_control_the_nose_down_hover_diverges(orbit):
    plant = fb.FourBarPlant(MODEL)
    x = perturbed_start(orbit, "nose_down", 2.0)
    for _ in range(15):
        x = fb.fly_wingbeat(plant, x, orbit.control, orbit.steps_per_piece)
    assert abs(section_coordinates(x, orbit.state[fb.S_QW:fb.S_QZ + 1])[COORDINATES.index("rot_y")]) > math.radians(10)


def test_the_regulator_keeps_every_wingbeat_feasible_and_refuses_bad_input(design):
    reg = OncePerWingbeatRegulator(design.gains)
    g = design.gains
    assert np.array_equal(reg.step(g.x_star), g.u_star)
    wild = g.x_star + np.array([1, -1, 1, 2, -2, 3, 5, -5, 5, 50, -50, 50], dtype=float)
    for sign in (1.0, -1.0):
        u = reg.step(g.x_star + sign * (wild - g.x_star))
        assert np.all(u >= g.u_min - 1e-15) and np.all(u[:4] <= g.u_max[:4] + 1e-15)
        assert u[0] + u[1] - u[4] >= g.min_segment - 1e-15         # t_L2
        assert u[2] + u[3] - u[5] >= g.min_segment - 1e-15         # t_L4
        fb.fly_wingbeat(fb.FourBarPlant(MODEL), fb.hover_state(), u, 5)   # a wingbeat the model accepts
    with pytest.raises(ValueError, match="finite"):
        reg.step(np.full(12, np.nan))
    with pytest.raises(ValueError, match="12"):
        reg.step(np.zeros(11))


def test_gains_survive_a_file_round_trip(design, tmp_path):
    path = tmp_path / "fourbar_gains.npz"
    design.gains.save(path)
    back = FourBarGains.load(path)
    for name in design.gains.__dataclass_fields__:
        assert np.array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(design.gains, name)))
    assert isinstance(back.min_segment, float)
    other = tmp_path / "other.npz"
    np.savez(other, u_star=np.zeros(6))
    with pytest.raises(ValueError, match="not a FourBarGains file"):
        FourBarGains.load(other)


def test_linearised_map_uses_the_regulator_coordinates(orbit):
    a, b = linearised_map(MODEL, orbit)
    assert a.shape == (12, 12) and b.shape == (12, 6)
    assert periodic.TangentSpace(fb.STATE_NAMES).names == COORDINATES


def test_the_fourbar_hover_command_writes_its_report_and_refuses_bad_cases(tmp_path, capsys):
    from flapping_sil.cli.main import main

    out = tmp_path / "fb"
    assert main(["fourbar-hover", "--out", str(out), "--case", "nose_down=5", "--case", "vertical_gust=0.1",
                 "--wingbeats", "15", "--figure", "nose_down=5"]) == 0
    text = capsys.readouterr().out
    assert "hover limit cycle: T = 57." in text
    for name in ("fourbar_gains.npz", "recovery.csv", "limit_cycle.png", "recovery_nose_down.png"):
        assert (out / name).stat().st_size > 0
    rows = (out / "recovery.csv").read_text().splitlines()
    assert rows[1].startswith("nose_down,5.0,") and rows[2].startswith("vertical_gust,0.1,")
    FourBarGains.load(out / "fourbar_gains.npz")
    assert main(["fourbar-hover", "--out", str(out), "--case", "sideways=3"]) == 2
    assert "KIND=SIZE with KIND one of nose_down" in capsys.readouterr().err
    assert main(["fourbar-hover", "--out", str(out), "--case", "roll=inf"]) == 2
    assert "finite" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("strips: 0\n")
    assert main(["fourbar-hover", "--out", str(out), "--params", str(bad)]) == 2
    assert "strips" in capsys.readouterr().err
