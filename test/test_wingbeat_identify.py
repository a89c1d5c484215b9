"""flapping-sil identify for the wingbeat robots (analysis/wingbeat_identify.py): the
four-bar robot's parameters from recorded wingbeat flights by one-step prediction,
recovered from synthetic bags flown with perturbed values, clean and with estimator-like
noise, through the bag path a user's flight takes (the node graph's logger, the reader)."""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from flapping_sil.analysis import wingbeat_identify as wi
from flapping_sil.analysis.identify import FreeParameter, IdentifyError
from flapping_sil.bags.wingbeat import export_flight, read_flight
from flapping_sil.config import ConfigError
from flapping_sil.engine.wingbeat_run import load_identifiable_plant, load_wingbeat_run
from flapping_sil.frames import quaternion_multiply, rotation_exp

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "fourbar_perturbation_nose_down.yaml"
#: The perturbed truth: the pitch inertia 25 % up, the stroke plane 4 mm above the CoM.
TRUTH = {"inertia_yy": 6.25e-6, "shoulder_height": 0.004}
FREE = [FreeParameter("inertia_yy", 2.5e-6, 1e-5), FreeParameter("shoulder_height", -0.01, 0.01)]


def _truth_scenario(folder: Path) -> Path:
    params = yaml.safe_load((ROOT / "config" / "fourbar" / "fourbar.yaml").read_text())
    (folder / "truth.yaml").write_text(yaml.safe_dump({**params, **TRUTH}))
    scenario = yaml.safe_load(SCENARIO.read_text())
    scenario["plant"]["params"] = str(folder / "truth.yaml")
    path = folder / "truth_scenario.yaml"
    path.write_text(yaml.safe_dump(scenario))
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wingbeat_identify")
    run = load_wingbeat_run(_truth_scenario(folder))
    export_flight(run, folder / "bag")
    return read_flight(folder / "bag", run.input_names)


def test_the_attitude_residual_is_the_rotation_between_them():
    q = quaternion_multiply(np.array([1.0, 0.0, 0.0, 0.0]), rotation_exp(np.array([0.1, -0.2, 0.3])))
    body_a = np.zeros(13)
    body_a[3] = 1.0
    body_b = body_a.copy()
    body_b[3:7] = quaternion_multiply(body_a[3:7], rotation_exp(np.array([1e-4, -2e-4, 3e-4])))
    r = wi.one_step_residuals(body_b, body_a)
    assert np.allclose(r[3:6], [1e-4, -2e-4, 3e-4], rtol=1e-6, atol=1e-14)
    assert np.allclose(wi.one_step_residuals(body_a, body_b)[3:6], [-1e-4, 2e-4, -3e-4], rtol=1e-6, atol=1e-14)
    body_c = body_a.copy()
    body_c[3:7] = -q                                   # the same attitude, the other sign
    body_d = body_a.copy()
    body_d[3:7] = q
    assert np.allclose(wi.one_step_residuals(body_c, body_d), 0.0, atol=1e-15)


def test_clean_wingbeats_give_the_truth_back(recorded):
    predictor = load_identifiable_plant(SCENARIO)
    problem = wi.WingbeatProblem(predictor, [wi.RecordedFlight("clean", recorded.sections, recorded.inputs)], FREE)
    fit = wi.fit_wingbeats(problem, generations=10, population=8, landscape_points=0)
    assert fit.values == pytest.approx([TRUTH["inertia_yy"], TRUTH["shoulder_height"]], rel=1e-6, abs=1e-9)
    assert fit.fit.rms < 1e-9 < 0.1 < fit.fit.start_rms      # the nominal model mispredicts every wingbeat


def test_noisy_wingbeats_recover_within_their_standard_errors(recorded):
    """State-estimate noise of 0.5 mm, 0.2°, 5 mm/s and 0.02 rad/s on every section:
    each value within 3 standard errors of the truth, the errors 10 % of I_yy and 1 mm
    of the height at most; the pair is strongly correlated (the pitch moment of a raised
    stroke plane against the inertia it turns)."""
    rng = np.random.default_rng(7)
    bodies = recorded.sections.copy()
    bodies[:, 0:3] += rng.normal(0.0, 5e-4, (len(bodies), 3))
    for row in bodies:
        row[3:7] = quaternion_multiply(row[3:7], rotation_exp(rng.normal(0.0, math.radians(0.2), 3)))
    bodies[:, 7:10] += rng.normal(0.0, 5e-3, (len(bodies), 3))
    bodies[:, 10:13] += rng.normal(0.0, 0.02, (len(bodies), 3))
    predictor = load_identifiable_plant(SCENARIO)
    problem = wi.WingbeatProblem(predictor, [wi.RecordedFlight("noisy", bodies, recorded.inputs)], FREE)
    fit = wi.fit_wingbeats(problem, generations=12, population=8, landscape_points=0)
    truth = np.array([TRUTH["inertia_yy"], TRUTH["shoulder_height"]])
    error = np.abs(np.array(fit.values) - truth)
    assert np.all(error < 3.0 * fit.fit.std), (fit.values, fit.fit.std)
    assert fit.fit.std[0] < 0.1 * TRUTH["inertia_yy"] and fit.fit.std[1] < 1e-3
    assert fit.fit.correlation[0, 1] < -0.5


def test_bad_requests_say_what_is_wrong(recorded):
    predictor = load_identifiable_plant(SCENARIO)
    flight = wi.RecordedFlight("clean", recorded.sections, recorded.inputs)
    with pytest.raises(IdentifyError, match="choose from"):
        wi.WingbeatProblem(predictor, [flight], [FreeParameter("wingspan", 0.1, 0.2)])
    with pytest.raises(IdentifyError, match="empty"):
        wi.WingbeatProblem(predictor, [flight], [FreeParameter("mass", 0.02, 0.01)])
    with pytest.raises(IdentifyError, match="too few"):
        wi.WingbeatProblem(predictor, [wi.RecordedFlight("short", recorded.sections[:3], recorded.inputs[:2])], FREE)
    with pytest.raises(IdentifyError, match="no recorded flights"):
        wi.WingbeatProblem(predictor, [], FREE)
    with pytest.raises(ConfigError, match="not available for the robobee"):
        load_identifiable_plant(ROOT / "config" / "scenarios" / "robobee_hover.yaml")


def test_the_cli_identifies_from_a_bag_the_node_graph_recorded(tmp_path, capsys):
    """A flight with the perturbed truth through the wingbeat node graph, recorded by the
    logger; identify from that bag starting from the shipped parameters; the identified
    parameter file is one the scenario flies."""
    from flapping_sil.cli.graph import run_wingbeat_graph
    from flapping_sil.cli.main import main
    from flapping_sil.models import fourbar as fb

    truth = _truth_scenario(tmp_path)
    log = io.StringIO()
    assert run_wingbeat_graph(truth, bag=tmp_path / "bag", log=log) == 0, log.getvalue()[-2000:]
    out = tmp_path / "out"
    code = main(["identify", "--wingbeats", str(tmp_path / "bag"), "--scenario", str(SCENARIO), "--out", str(out),
                 "--generations", "10", "--population", "8"])
    report = capsys.readouterr().out
    assert code == 0, report
    assert "| inertia_yy | 5e-06 | 6.25e-06 |" in report and "| shoulder_height | 0 | 0.004 |" in report
    assert (out / "landscape.png").stat().st_size > 1000
    identified = fb.load_model(out / "identified_params.yaml").params
    assert identified.inertia_yy == pytest.approx(TRUTH["inertia_yy"], rel=1e-6)
    assert identified.shoulder_height == pytest.approx(TRUTH["shoulder_height"], abs=1e-8)
    assert identified.inertia_xx == fb.load_model(ROOT / "config" / "fourbar" / "fourbar.yaml").params.inertia_xx
    assert main(["identify", "--wingbeats", str(tmp_path / "bag"), "--out", str(out)]) == 2
    assert "--scenario" in capsys.readouterr().err
    assert main(["identify", "--wingbeats", str(tmp_path / "bag"), "--scenario", str(SCENARIO), "--free",
                 "shoulder_offset", "--out", str(out)]) == 2
    assert "give its range" in capsys.readouterr().err
    assert os.path.exists(out / "report.md")
