"""flapping-sil robustness: the shipped gains under faults and parameter uncertainty."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import yaml

from flapping_sil.analysis import robustness as rb
from flapping_sil.cli.main import main
from flapping_sil.config import ConfigError
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.scenario import build_runs, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "config" / "robustness" / "nimble_step.yaml"


def _spec(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(SPEC.read_text())
    data.update(changes)
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_samples_are_seeded_draws_that_do_not_depend_on_the_sample_count(tmp_path):
    few = rb.draw_samples(rb.load_spec(_spec(tmp_path, samples=5)))
    many = rb.draw_samples(rb.load_spec(_spec(tmp_path, samples=40)))
    assert few == many[:5]
    kinds = [f.kind for s in many for f in s.faults]
    assert {"wind", "imu_bias", "mocap_dropout"} <= set(kinds)
    # the ranges hold, the probabilities show (wind at 0.5 of 40)
    winds = [f for s in many for f in s.faults if f.kind == "wind"]
    assert all(-1.5 <= f.spec.x <= 1.5 and 0.8 <= f.start_s <= 3.5 for f in winds)
    assert 10 <= len(winds) <= 30
    spread = np.array([s.parameters["drag_bx"] for s in many]) / load_scenario(
        ROOT / "config" / "scenarios" / "step_30_nominal.yaml").plant_params.drag_bx - 1
    assert 0.04 < spread.std() < 0.16 and np.abs(spread).max() <= 0.3 + 1e-12


def test_the_report_judges_each_sample_and_its_worst_cases_fly_again(tmp_path):
    out = tmp_path / "out"
    assert main(["robustness", str(_spec(tmp_path, samples=24)), "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    rows = list(csv.DictReader((out / "samples.csv").open()))
    assert len(rows) == 24 and "Wilson 95 % interval" in report
    ok = sum(int(r["success"]) for r in rows)
    assert f"**{ok} of 24" in report
    # each row's verdict follows from its figures and the spec's limits
    limits = rb.load_spec(SPEC).success
    for r in rows:
        fails = (float(r["max_tracking_error_deg"]) > limits.max_tracking_error_deg
                 or float(r["max_pitch_deg"]) > limits.max_pitch_deg
                 or float(r["final_error_deg"]) > limits.final_error_deg
                 or float(r["altitude_loss_m"]) > limits.max_altitude_loss_m)
        assert int(r["success"]) == (not fails)
    # the worst sample's scenario file flies exactly that sample
    worst = max(rows, key=lambda r: (1 - int(r["success"]), float(r["max_tracking_error_deg"])))
    path = out / f"sample_{worst['sample']}.yaml"
    scenario = load_scenario(path)
    run = build_runs(scenario)[int(worst["sample"])]
    res = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    error = np.degrees(np.abs(res["theta"][0] - res["theta_ref"][0]))[res.time >= 0.5]
    assert error.max() == pytest.approx(float(worst["max_tracking_error_deg"]), abs=1e-3)
    assert (out / "tracking_errors.png").stat().st_size > 10_000


def test_a_clean_robot_with_the_shipped_gains_always_succeeds(tmp_path):
    spec = rb.load_spec(_spec(tmp_path, samples=6, faults=[], parameters={}))
    result = rb.run_robustness(spec)
    assert result.success_rate == 1.0 and all(not s.sample.faults for s in result.outcomes)
    assert rb.wilson_interval(6, 6)[0] > 0.5 and rb.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-3)


def test_losing_all_thrust_fails_on_the_fall_though_the_attitude_holds(tmp_path):
    spec = rb.load_spec(_spec(tmp_path, samples=3, parameters={},
                              faults=[{"kind": "thrust_loss", "start_s": 1.0, "fraction": 1.0, "propulsor": "all"}]))
    result = rb.run_robustness(spec)
    assert result.success_rate == 0.0
    assert all(any(f.startswith("altitude loss") for f in o.failures) for o in result.outcomes)
    assert all(o.altitude_loss_m > 5.0 for o in result.outcomes)     # 4 s of free fall, less the drag


@pytest.mark.parametrize("change, key", [
    ({"parameters": {"drag_qx": 0.1}}, "parameters.drag_qx"),
    ({"parameters": {"drag_bx": 2.0}}, "parameters.drag_bx"),
    ({"faults": [{"kind": "hail"}]}, "faults[0]"),
    ({"faults": [{"kind": "wind", "x": [2.0, 1.0]}]}, "faults[0].x"),
    ({"faults": [{"kind": "thrust_loss", "fraction": [0.5, 1.5]}]}, "fraction"),
    ({"faults": [{"kind": "wind", "probability": 2}]}, "probability"),
    ({"samples": 0}, "samples"),
    ({"scenario": "no_such_scenario"}, ""),
    ({"colour": "red"}, "colour"),
])
def test_a_bad_spec_says_which_key(tmp_path, change, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        rb.load_spec(_spec(tmp_path, **change))
