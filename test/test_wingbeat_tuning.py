"""flapping-sil tune for the wingbeat robots (analysis/wingbeat_tuning.py): the four-bar
robot's and the RoboBee's once-per-wingbeat LQR weights searched against written
requirements, the measures checked against each robot's own analysis, Eq. (5) alone shown
to be a design the four-bar robot does not survive (docs/fourbar.md §7), the winner
flown through the node graph."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis import wingbeat_tuning as wt
from flapping_sil.config import ConfigError
from flapping_sil.engine.wingbeat_run import load_tunable_plant

ROOT = Path(__file__).resolve().parents[1]
TUNING = ROOT / "config" / "tuning"
SCENARIOS = ROOT / "config" / "scenarios"


@pytest.fixture(scope="module")
def fourbar():
    req = wt.load_requirements(TUNING / "fourbar_lqr.yaml")
    return req, load_tunable_plant(req.scenario)


@pytest.fixture(scope="module")
def robobee():
    req = wt.load_requirements(TUNING / "robobee_lqr.yaml")
    return req, load_tunable_plant(req.scenario)


def test_the_fourbar_measures_are_its_own_recovery_metrics(fourbar):
    """The robot-neutral measures of the scenario's design are §6's (analysis/fourbar_recovery,
    the hand sweep of docs/fourbar.md §7: the one-decade row)."""
    from flapping_sil.analysis.fourbar_recovery import sweep

    req, plant = fourbar
    run = plant.run
    gains, rho = plant.design(plant.shipped_scales)
    assert np.array_equal(gains.gain, run.design.gains.gain) and rho == run.design.spectral_radius
    measured = wt.measure_cases(plant, gains, req)
    own = sweep(run.model, run.orbit, gains, [(c.kind, c.size) for c in req.cases], req.recovery.wingbeats)
    for m, c in zip(measured, own):
        assert m.settled_wingbeat == c.result.settled_wingbeat
        assert m.final_attitude_deg == pytest.approx(math.degrees(c.result.final_attitude_error), abs=1e-9)
        assert m.final_position_m == pytest.approx(c.result.final_position_error, abs=1e-12)
        assert (m.saturated_wingbeats > 0) == c.result.saturated and not m.fell
    # docs/fourbar.md §7, one decade: nose-down 10° in 10 wingbeats, 30° in 12, roll 5° in 24, the gust in 16
    assert [m.settled_wingbeat for m in measured] == [10, 12, 24, 16]


def test_eq5_alone_is_a_design_the_fourbar_robot_does_not_survive(fourbar):
    """The least spectral radius in ±2 decades (0.883, docs/fourbar.md §7) falls from every case."""
    req, plant = fourbar
    e = wt.evaluate(plant, req, wt.linear_optimum(plant, 2.0))
    assert e.spectral_radius == pytest.approx(0.883, abs=0.002)
    assert all(m.fell for m in e.cases) and not e.meets and e.cost > 1.0


def test_a_feasible_candidate_always_costs_less_than_an_infeasible_one(fourbar):
    req, plant = fourbar
    shipped = wt.evaluate(plant, req, plant.shipped_scales)
    assert not shipped.meets and shipped.cost > 1.0          # a command touches its bound (nose-down 30°, roll 5°)
    loose = wt.Requirements(req.source, req.robot, req.scenario, req.max_spectral_radius,
                            wt.Recovery(max_saturated_wingbeats=5), req.cases, req.search)
    met = wt.evaluate(plant, loose, plant.shipped_scales)
    assert met.meets and met.cost == met.spectral_radius < 1.0
    with pytest.raises(wt.DesignFailed):                      # weights the LQR cannot stabilise with: refused
        plant.design(np.array([-40.0, -40.0, -40.0, -40.0]))


def test_the_robobee_design_reuses_its_linearisation_and_scales_q(robobee):
    """Zero scales are the scenario's own design, bit for bit; a scale z on a group is its
    Bryson deviation divided by 10^(z/2)."""
    from dataclasses import replace

    from flapping_sil.analysis.robobee_control import design_regulator

    _, plant = robobee
    sc = plant.sc
    gains, rho = plant.design(np.zeros(4))
    own = design_regulator(sc.model, sc.set_point, sc.weights)
    assert np.array_equal(gains.gain, own.gains.gain)
    assert rho == float(np.max(np.abs(own.closed_loop_eigenvalues)))
    scaled, _ = plant.design(np.array([2.0, 0.0, 0.0, 0.0]))
    by_hand = design_regulator(sc.model, sc.set_point, replace(sc.weights, position=sc.weights.position / 10.0))
    assert np.allclose(scaled.gain, by_hand.gains.gain, rtol=1e-12, atol=1e-12)


def test_the_robobee_errors_follow_its_moving_reference_point():
    """On the set point's own orbit in forward flight (0.5 m/s) the errors stay at the
    trim's residual: the reference point moves with the flight velocity."""
    plant = load_tunable_plant(SCENARIOS / "robobee_forward_05ms.yaml")
    gains, _ = plant.design(np.zeros(4))
    sections, _ = plant.fly(gains, plant.nominal[None, :], 20)
    attitude, position = plant.errors(gains, sections)
    xyz = slice(plant.body_index, plant.body_index + 3)
    assert np.linalg.norm(sections[0, -1, xyz] - sections[0, 0, xyz]) > 0.4 * 20 * plant.sc.model.period  # flown
    assert np.max(position) < 1e-4 and np.max(attitude) < 1e-4


@pytest.mark.parametrize("text, key", [
    ("robot: fourbar\nscenario: fourbar_hover\n", "cases"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: none}]\n", "cases"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: tumble, size: 3}]\n", "cases[0].kind"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\nmax_spectral_radius: 1.2\n",
     "max_spectral_radius"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\n"
     "recovery: {wingbeats: 10, settle_wingbeats: 20}\n", "recovery.settle_wingbeats"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\nsearch: {decades: 9}\n",
     "search.decades"),
    ("robot: fourbar\ncases: [{kind: roll, size: 5}]\n", "scenario"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\ngains: {}\n", "gains"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\nrobust: {samples: 3}\n",
     "robust.samples"),
    ("robot: fourbar\nscenario: fourbar_hover\ncases: [{kind: roll, size: 5}]\nuncertainty: {mass: -1}\n",
     "uncertainty.mass"),
])
def test_bad_requirements_say_what_is_wrong(tmp_path, text, key):
    path = tmp_path / "req.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        wt.load_requirements(path)
    assert err.value.key == key


def test_a_robobee_schedule_and_a_nimble_schedule_flag_are_refused(tmp_path, capsys):
    from flapping_sil.cli.main import main

    assert main(["tune", str(TUNING / "fourbar_lqr.yaml"), "--schedule", "--out", str(tmp_path)]) == 2
    assert "--schedule tunes the Nimble's scheduled_pd" in capsys.readouterr().err
    req = tmp_path / "turn.yaml"
    req.write_text("robot: robobee\nscenario: robobee_turn\ncases: [{kind: roll, size: 5}]\n")
    assert main(["tune", str(req), "--out", str(tmp_path / "out")]) == 2
    assert "one set_point" in capsys.readouterr().err


def test_tune_finds_fourbar_weights_that_recover_and_the_graph_flies_them(tmp_path, capsys):
    """The shipped requirements (6 generations of 5 per dimension; the default 12 × 8 is
    docs/tuning.md's): the scenario's hand-picked design touches a bound, Eq. (5) alone falls
    from every case, the tuned design meets them all, and the node graph flies its gains file
    as the batch loop does, bit for bit."""
    from flapping_sil.autopilot.fourbar_regulator import FourBarGains
    from flapping_sil.cli.main import main

    code = main(["tune", str(TUNING / "fourbar_lqr.yaml"), "--out", str(tmp_path), "--generations", "6",
                 "--population", "5", "--verify-in-graph"])
    report = capsys.readouterr().out
    assert code == 0, report
    assert "The tuned design meets every requirement" in report
    rows = {line.split("|")[1].strip(): line for line in report.splitlines() if line.startswith("| ")}
    assert "yes" not in rows["scenario's"] and rows["tuned"].rstrip().endswith("| yes |")
    assert rows["nose_down 30"].count("falls") == 1             # Eq. 5 alone's column
    assert "(identical, bit for bit)" in report
    gains = FourBarGains.load(tmp_path / "fourbar_gains.npz")
    assert gains.gain.shape == (6, 12) and np.all(np.isfinite(gains.gain))
    assert (tmp_path / "report.md").read_text() == report.split(f"wrote {tmp_path}")[0]


def test_tune_writes_robobee_gains_the_node_graph_flies(tmp_path, capsys):
    from flapping_sil.autopilot.robobee_regulator import RegulatorGains
    from flapping_sil.cli.main import main

    code = main(["tune", str(TUNING / "robobee_lqr.yaml"), "--out", str(tmp_path), "--generations", "1",
                 "--population", "2", "--verify-in-graph"])
    report = capsys.readouterr().out
    assert code in (0, 1), report
    assert ("meets every requirement" in report) == (code == 0)
    assert "(identical, bit for bit)" in report
    gains = RegulatorGains.load(tmp_path / "robobee_gains.npz")
    assert gains.gain.shape == (4, 15)


def test_robust_requirements_judge_every_candidate_under_the_drawn_models_too(fourbar):
    """With ``robust.samples`` each candidate also flies every case under models drawn from
    ``uncertainty`` (the same draws for every candidate): a violation under a drawn model
    is named by it, and the nominal model's own measures are unchanged."""
    import dataclasses

    req, plant = fourbar
    robust = dataclasses.replace(req, uncertainty=(wt.Uncertainty("inertia_yy", 0.3, True),),
                                 robust=wt.Robust(samples=3, seed=1))
    models = wt.robust_models(plant, robust)
    assert [m.inertia_yy for m in models] == [m.inertia_yy for m in wt.robust_models(plant, robust)]
    assert len({m.inertia_yy for m in models}) == 3 and all(m.mass == plant.base_params.mass for m in models)
    plain, judged = (wt.evaluate(plant, r, plant.shipped_scales) for r in (req, robust))
    assert judged.cases == plain.cases
    assert set(plain.violations) <= set(judged.violations)
    extra = [v for v in judged.violations if v not in plain.violations]
    assert extra and all(v.startswith("model ") for v in extra) and judged.cost > plain.cost
    bad = dataclasses.replace(robust, uncertainty=(wt.Uncertainty("shoulder_height", 0.1, True),))
    with pytest.raises(ConfigError, match="absolute"):
        wt.evaluate(plant, bad, plant.shipped_scales)
