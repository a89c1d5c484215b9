"""The claims registry (flapping_sil.analysis.claims) and ``flapping-sil claims``: the
machinery, and that wrong parameters are caught. Which claims the shipped set passes is
the measurement ``flapping-sil claims`` makes, reported in docs/reproduction.md."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis import claims
from flapping_sil.analysis.claims import CLAIMS, ClaimError, Flights, Trial, check
from flapping_sil.models.nimble import NimbleParams, load_params

ROOT = Path(__file__).resolve().parents[1]
TABLE2 = ROOT / "config" / "nimble" / "closed_loop_table2.yaml"


def synthetic_trial(theta_deg: np.ndarray, sp_deg: float = 30.0, k0: int = 512, rate: float = 512.0) -> Trial:
    n = theta_deg.size
    sp = np.where(np.arange(n) >= k0, math.radians(sp_deg), 0.0)
    signals = {"time": np.arange(n) / rate, "theta": np.radians(theta_deg), "pitch_sp": sp,
               "u": np.zeros(n), "w": np.zeros(n)}
    return Trial(signals, k0, n)


def test_registry_is_complete_and_each_claim_cites_its_source():
    ids = [c.id for c in CLAIMS]
    assert len(ids) == len(set(ids))
    for c in CLAIMS:
        assert c.section.startswith("§") and c.paper and c.metric and c.tolerance and c.scenarios
        for name in c.scenarios:
            assert (ROOT / "config" / "scenarios" / f"{name}.yaml").is_file()
    # the list: hover, §3.6, §4.4 steps, configurations, gains, §4.6
    for needed in ("hover_trim_frequency", "ol_flip", "step_60_tracks", "front_heavy_forward_at_zero",
                   "bottom_heavy_under_reaches", "lower_kp_slower_overdamped", "higher_kp_more_oscillation",
                   "lower_kd_less_damped", "fast_forward_kd_nominal_oscillates", "fast_forward_kd_2p5x_stable",
                   "kd_2p5x_stabilises_hover"):
        assert needed in ids


def test_oscillation_measures_a_known_sine():
    t = np.arange(20 * 512) / 512
    theta = 52.0 + 30.0 * np.sin(2 * np.pi * 0.8 * t)
    amp, freq = claims.oscillation(synthetic_trial(theta, 70.0, k0=0), 8.0, 12.0)
    assert amp == pytest.approx(30.0, abs=0.05)
    assert freq == pytest.approx(0.8, rel=0.01)


def test_step_figures_on_a_known_response():
    t = np.arange(4 * 512) / 512
    step = np.where(t >= 1.0, 1.0, 0.0)
    tau = t - 1.0
    # second-order underdamped response to 30°: overshoot and swings, then settled
    theta = 30.0 * step * (1 - np.exp(-3 * tau) * np.cos(12 * tau))
    trial = synthetic_trial(theta)
    assert claims.hold_pitch_deg(trial) == pytest.approx(30.0, abs=0.05)
    assert claims.overshoot_deg(trial) > 5.0
    assert claims.swings(trial) >= 3
    first = np.flatnonzero(theta >= 27.0)[0]
    assert claims.response_time_s(trial) == pytest.approx((first - 512) / 512)
    monotone = synthetic_trial(30.0 * step * (1 - np.exp(-4 * tau)))
    assert claims.swings(monotone) == 0 and claims.overshoot_deg(monotone) <= 0.0


def test_table_2_literal_set_fails_the_papers_tracking_claims():
    verdicts = {v.claim.id: v for v in check(Flights(load_params(TABLE2)))}
    for cid in ("step_30_tracks", "bottom_heavy_under_reaches", "fast_forward_kd_2p5x_stable"):
        assert not verdicts[cid].passed
    assert verdicts["step_30_tracks"].value > 15.0    # the ≈ 55° overshoot the issue describes
    assert verdicts["hover_trim_frequency"].passed


@pytest.mark.parametrize("wrong, failing", [
    ({"dihedral_correction": 0.0}, "step_30_tracks"),          # no correction: settles near 18°
    ({"cop_above_com": 0.0}, "fast_forward_kd_nominal_oscillates"),   # no pendulum moment
    ({"thrust_c1": 0.0114 * 1.3}, "hover_trim_frequency"),     # hovers at 13 Hz
])
def test_a_deliberately_wrong_parameter_set_fails(wrong, failing):
    import dataclasses

    params = dataclasses.replace(load_params(ROOT / "config" / "nimble" / "closed_loop.yaml"), **wrong)
    (verdict,) = check(Flights(params, repeats=2), [failing])
    assert not verdict.passed, verdict.shown


def test_overrides_reach_the_closed_loop_scenarios_only():
    flights = Flights(overrides={"dihedral_correction": 0.0})
    assert flights.scenario("step_30_nominal").plant_params.dihedral_correction == 0.0
    assert flights.scenario("open_loop_flip").plant_params.dihedral_correction == 0.175   # Table 2's OL set
    assert flights.params.dihedral_correction == 0.0


def test_too_short_a_hold_and_unknown_claims_are_clear_errors(tmp_path):
    for name in ("fast_forward_70", "hover_hold"):
        shutil.copy(ROOT / "config" / "scenarios" / f"{name}.yaml", tmp_path)
    short = tmp_path / "fast_forward_70.yaml"
    text = short.read_text().replace("duration: 12.0, pitch_deg: 70", "duration: 3.0, pitch_deg: 70")
    short.write_text(text.replace("duration_s: 15.0", "duration_s: 6.0").replace("params: nimble/", f"params: {ROOT}/config/nimble/").replace("params: autopilot/", f"params: {ROOT}/config/autopilot/"))
    with pytest.raises(ClaimError, match="holds it 3.00 s"):
        check(Flights(scenario_dir=tmp_path, repeats=1), ["fast_forward_kd_2p5x_stable"])
    with pytest.raises(ClaimError, match="unknown claim 'no_such'"):
        check(Flights(), ["no_such"])


def test_calibration_finds_the_admissible_c_corr_and_the_best_inside():
    cal = claims.calibrate([0.175, 0.0, 0.094], repeats=2)
    assert [p.c_corr for p in cal.points] == [0.0, 0.094, 0.175]
    assert [p.passed for p in cal.points] == [False, True, False]
    assert cal.best == 0.094 and cal.admissible == (0.094, 0.094)
    assert cal.points[1].objective < min(cal.points[0].objective, cal.points[2].objective)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flapping_sil.cli.main", "claims", *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_cli_json_has_one_object_per_claim_and_the_exit_status_follows_the_verdicts():
    done = _cli("--json", "--params", str(TABLE2))
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r["id"] for r in records] == [c.id for c in CLAIMS]
    for r in records:
        assert {"id", "paper", "value", "tolerance", "pass"} <= set(r)
        assert isinstance(r["pass"], bool) and (r["value"] is None or isinstance(r["value"], float))
    assert done.returncode == (0 if all(r["pass"] for r in records) else 1) == 1


def test_cli_table_and_bad_input(tmp_path):
    done = _cli("--only", "hover_trim_frequency", "step_15_tracks")
    assert "| claim | paper | this model | tolerance | verdict |" in done.stdout
    assert "claims pass" in done.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("dihedral_correction: [1\n")
    done = _cli("--params", str(bad))
    assert done.returncode == 2 and "malformed YAML" in done.stderr and "Traceback" not in done.stderr
    done = _cli("--only", "nope")
    assert done.returncode == 2 and "unknown claim" in done.stderr
