"""The paper reproduction: repeat variation, response figures, the PD equilibrium, and
`flapping-sil reproduce` end to end (small: two scenarios, two repeats, into tmp)."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from flapping_sil.analysis.reproduce import (
    ReproduceError, Stat, pd_equilibrium, run_scenario, step_response, sweep_dihedral_correction,
)
from flapping_sil.bags.reader import iter_decoded, read_metadata
from flapping_sil.cli.main import main
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.scenario import RepeatSpec, build_runs, load_scenario
from flapping_sil.models import nimble
from flapping_sil.paths import config_dir
from flapping_sil.engine.wingbeat_run import scenario_robot

SCENARIOS = config_dir() / "scenarios"


def nominal():
    return load_scenario(SCENARIOS / "step_30_nominal.yaml")


# ------------------------------------------------------------- repeat variation
def test_repeats_differ_and_the_same_seed_gives_identical_runs():
    sc = dataclasses.replace(nominal(), duration_s=1.5)
    a, b = build_runs(sc, repeats=3), build_runs(sc, repeats=3)
    x0 = np.stack([r.initial_state for r in a])
    assert np.all(np.ptp(x0[:, [nimble.S_THETA, nimble.S_Q, nimble.S_U, nimble.S_W]], axis=0) > 0)
    delays = [r.metadata["setpoint_delay_s"] for r in a]
    assert len(set(delays)) == 3 and max(map(abs, delays)) < 5 * sc.repeats.setpoint_delay_std_s
    ra, rb = (simulate(runs, sc.n_ticks, sc.settings(), progress=False) for runs in (a, b))
    np.testing.assert_array_equal(ra.data, rb.data)
    assert np.max(np.abs(ra["theta"][0] - ra["theta"][1])) > 1e-4
    other = simulate(build_runs(sc, repeats=3, seed=sc.repeats.seed + 1), sc.n_ticks, sc.settings(), progress=False)
    assert np.max(np.abs(other["theta"][0] - ra["theta"][0])) > 1e-4


def test_zero_variation_leaves_only_sensor_noise():
    sc = nominal()
    quiet = dataclasses.replace(sc, repeats=RepeatSpec(count=3, seed=7, initial_pitch_std_deg=0.0,
                                                       initial_rate_std_deg_s=0.0, initial_speed_std=0.0,
                                                       setpoint_delay_std_s=0.0))
    runs = build_runs(quiet)
    assert all(np.array_equal(r.initial_state, runs[0].initial_state) for r in runs)
    assert {r.metadata["setpoint_delay_s"] for r in runs} == {0.0}
    assert len({r.seed for r in runs}) == 3


def test_scenario_files_state_their_variation():
    import yaml

    keys = {"count", "seed", "initial_pitch_std_deg", "initial_rate_std_deg_s", "initial_speed_std",
            "setpoint_delay_std_s"}
    for path in [p for p in sorted(SCENARIOS.glob("*.yaml")) if scenario_robot(p) == "nimble"]:
        written = yaml.safe_load(path.read_text())["repeats"]
        assert set(written) == keys, path.name    # stated in the file, not left to defaults
        rep = load_scenario(path).repeats
        assert rep.count >= 5, path.name          # the paper's ≥ 5 repeats
        assert all(getattr(rep, k) == written[k] for k in keys), path.name


# ------------------------------------------------------------ response figures
def _trial(theta_fn, t_end=5.0, dt=1 / 512, step_at=1.0, step_to=math.radians(30), back_at=3.0):
    t = np.arange(0.0, t_end, dt)
    sp = np.where((t >= step_at) & (t < back_at), step_to, 0.0)
    theta = theta_fn(t)
    return {"time": t, "theta": theta, "theta_ref": sp.copy(), "pitch_sp": sp, "q": np.gradient(theta, t),
            "u": np.clip(t - step_at, 0, None) * 0.5, "z": -0.1 * t, "cmd_saturated": np.zeros_like(t)}


def test_step_response_of_a_known_trajectory():
    tau, target = 0.2, math.radians(30)
    trial = _trial(lambda t: np.where(t >= 1.0, target * (1 - np.exp(-(t - 1.0) / tau)), 0.0))
    r = step_response(trial, t0=1.0)
    end = target * (1 - math.exp(-(2.0 - 1 / 512) / tau))
    assert r["theta_end_deg"] == pytest.approx(math.degrees(end), abs=1e-9)
    assert r["overshoot_pct"] == 0.0 and r["swings"] == 0
    # |θ − θ_end| ≤ 2° from t = 1 + τ ln(θ_step / 2°) on (end ≈ target)
    assert r["settling_time_s"] == pytest.approx(tau * math.log(target / math.radians(2.0)), abs=2 / 512)
    assert r["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=2 / 512)
    assert r["u_end"] == pytest.approx(0.5 * (2.0 - 1 / 512))
    # mean |q| over the last 0.25 s of the hold (which ends at 2 s after the step)
    mean_q = target / 0.25 * (math.exp(-1.75 / tau) - math.exp(-2.0 / tau))
    assert r["end_rate_deg_s"] == pytest.approx(math.degrees(mean_q), rel=0.02)


def test_step_response_counts_overshoot_and_swings():
    target = math.radians(30)
    # damped oscillation about the target: ζ = 0.2, ω = 10 rad/s
    def theta(t):
        s = np.clip(t - 1.0, 0, None)
        wd = 10 * math.sqrt(1 - 0.04)
        return np.where(t >= 1.0, target * (1 - np.exp(-2.0 * s) * (np.cos(wd * s) + 0.2 / math.sqrt(0.96) * np.sin(wd * s))), 0.0)
    r = step_response(_trial(theta), t0=1.0)
    assert r["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * 0.2 / math.sqrt(0.96)), rel=1e-3)
    assert r["swings"] >= 4
    assert r["theta_peak_deg"] > 30


def test_a_step_needs_a_set_point_change():
    trial = _trial(lambda t: 0 * t)
    trial["pitch_sp"][:] = 0.0
    with pytest.raises(ReproduceError, match="never changes"):
        step_response(trial, 0.0)


def test_stat_ignores_nan_and_reports_values():
    s = Stat.of([1.0, 3.0, math.nan])
    assert (s.mean, s.std) == (2.0, pytest.approx(math.sqrt(2.0)))
    assert math.isnan(s.values[2])


# ------------------------------------------------------ the PD equilibrium
@pytest.mark.parametrize("c_corr, side", [(0.0, -1), (0.175, +1)])
def test_pd_equilibrium_balances_the_servo_against_the_pitch_error(c_corr, side):
    params = dataclasses.replace(nimble.load_params(config_dir() / "nimble" / "closed_loop.yaml"),
                                 dihedral_correction=c_corr)
    f = nimble.hover_frequency(params)
    sp = math.radians(30)
    eq = pd_equilibrium(params, sp, 0.511, 0.0654, f)
    assert eq is not None
    assert eq.trim.dihedral == pytest.approx(0.511 * (sp - eq.trim.pitch), abs=1e-8)
    assert eq.trim.frequency == pytest.approx(f)
    assert np.sign(eq.trim.pitch - sp) == side       # below θ_sp without c_corr, above with +0.175
    assert eq.trim.speed > 0 and eq.max_real < 0


def test_sweep_rejects_bad_values():
    with pytest.raises(ReproduceError, match="outside"):
        sweep_dihedral_correction(nominal(), [2.0], repeats=2)
    with pytest.raises(ReproduceError, match="no c_corr"):
        sweep_dihedral_correction(nominal(), [], repeats=2)


def test_one_repeat_is_not_enough():
    with pytest.raises(ReproduceError, match="at least 2"):
        run_scenario(nominal(), repeats=1)


def test_scenario_summary_is_consistent_with_its_runs():
    sc = dataclasses.replace(nominal(), duration_s=3.5)
    result = run_scenario(sc, repeats=3)
    (vr,) = result.variants
    assert vr.closed_loop and vr.run_indices == (0, 1, 2) and vr.graph_runs == (0, 1, 2)
    peaks = [math.degrees(result.results["theta"][i][(result.results.time >= 1.0) & (result.results.time < 3.0)].max())
             for i in range(3)]
    assert vr.metrics["theta_peak_deg"].values == pytest.approx(peaks)
    assert vr.metrics["theta_peak_deg"].mean == pytest.approx(np.mean(peaks))
    # aligned: θ_ref passes 10° at t = 0 in every repeat
    i0 = int(np.argmin(np.abs(vr.aligned.time)))
    assert np.all(np.abs(vr.aligned.signals["theta_ref"][:, i0] - math.radians(10)) < math.radians(0.5))
    assert set(vr.repeatability) == {"u", "w", "q", "theta"}
    assert all(0.9 < s["corr"] <= 1.0 and 0 < s["nrmse"] < 0.1 for s in vr.repeatability.values())


# ------------------------------------------------ flapping-sil reproduce, small
SHIPPED_C_CORR = nimble.load_params(config_dir() / "nimble" / "closed_loop.yaml").dihedral_correction

@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    args = ["reproduce", "--out-bags", str(root / "bags"), "--report", str(root / "docs" / "reproduction.md"),
            "--out", str(root / "out"), "--scenarios", "step_30_nominal", "open_loop_flip", "--repeats", "2",
            "--c-corr", "0", str(SHIPPED_C_CORR), "0.175"]
    assert main(args) == 0
    return root


def test_reproduce_writes_report_figures_and_bags(reproduced):
    report = (reproduced / "docs" / "reproduction.md").read_text()
    summary = json.loads((reproduced / "out" / "summary.json").read_text())
    for name in ("step_30_nominal", "open_loop_flip"):
        assert f"## {name}" in report
        assert (reproduced / "docs" / "figures" / "reproduction" / f"{name}.png").stat().st_size > 10_000
        assert f"(figures/reproduction/{name}.png)" in report
    assert "## The c_corr sweep" in report and (reproduced / "docs" / "figures" / "reproduction" / "c_corr_sweep.png").is_file()
    # the numbers in the report are the runs' numbers
    peak = summary["scenarios"]["step_30_nominal"]["nominal"]["metrics"]["theta_peak_deg"]
    assert f"| step_30_nominal | nominal | {peak['mean']:.1f} ± {peak['std']:.1f} |" in report
    sweep = {p["c_corr"]: p for p in summary["c_corr_sweep"]}
    assert set(sweep) == {0.0, SHIPPED_C_CORR, 0.175}
    assert sweep[0.175]["metrics"]["theta_end_deg"]["mean"] > sweep[0.0]["metrics"]["theta_end_deg"]["mean"]
    assert re.search(r"\| \+0\.175 \| " + re.escape(f"{sweep[0.175]['metrics']['theta_peak_deg']['mean']:.1f}"), report)
    # the sweep used the same runs as the scenario for the shipped c_corr
    assert sweep[SHIPPED_C_CORR]["metrics"]["theta_peak_deg"]["values"] == pytest.approx(peak["values"])
    total = sum(f.stat().st_size for f in (reproduced / "bags").rglob("*") if f.is_file())
    assert f"**{total / 1e6:.2f} MB**" in report
    # every run has its full bag; the chain check ran on them
    runs = sorted(p.name for p in (reproduced / "out" / "runs" / "step_30_nominal").iterdir())
    assert runs == ["nominal_r0", "nominal_r1"]
    assert summary["compare_check"]["scores"]["theta"]["corr"] > 0.99


def test_reference_bags_hold_repeat_zero_at_128_hz(reproduced):
    sc = nominal()
    bag = reproduced / "bags" / "step_30_nominal" / "nominal"
    info = read_metadata(bag)
    custom = info["custom_data"]
    assert json.loads(custom["graph_run"]) == 0 and json.loads(custom["repeat"]) == 0
    assert {t["topic_metadata"]["name"] for t in info["topics_with_message_count"]} == \
        {"/ground_truth", "/pilot/setpoint", "/autopilot/status", "/actuator_state"}
    run0 = build_runs(sc)[0]
    assert json.loads(custom["seed"]) == run0.seed
    batch = simulate([run0], sc.n_ticks, sc.settings(), progress=False)
    theta_ref = [m.pitch_ref for raw, m in iter_decoded(bag, ["/autopilot/status"])]
    np.testing.assert_array_equal(theta_ref, batch["theta_ref"][0][::4])
    u = [m.twist.twist.linear.x for raw, m in iter_decoded(bag, ["/ground_truth"])]
    np.testing.assert_array_equal(u, batch["u"][0][::4])


def test_reproduce_is_rerunnable_and_refuses_foreign_folders(reproduced, tmp_path):
    before = (reproduced / "bags" / "step_30_nominal" / "nominal" / "metadata.yaml").read_text()
    args = ["reproduce", "--out-bags", str(reproduced / "bags"), "--report", str(tmp_path / "r.md"),
            "--out", str(tmp_path / "out"), "--scenarios", "step_30_nominal", "--repeats", "2", "--c-corr"]
    assert main(args) == 0
    assert (reproduced / "bags" / "step_30_nominal" / "nominal" / "metadata.yaml").read_text() == before
    assert "c_corr sweep" not in (tmp_path / "r.md").read_text()
    foreign = tmp_path / "bags" / "step_30_nominal" / "nominal"
    foreign.mkdir(parents=True)
    (foreign / "notes.txt").write_text("mine")
    args[2] = str(tmp_path / "bags")
    assert main(args) == 2
    assert (foreign / "notes.txt").read_text() == "mine"


def test_reproduce_bad_arguments_exit_2(tmp_path, capsys):
    base = ["reproduce", "--out-bags", str(tmp_path / "b"), "--report", str(tmp_path / "r.md"), "--out", str(tmp_path / "o")]
    assert main(base + ["--scenarios", "no_such_scenario"]) == 2
    assert "no scenario 'no_such_scenario'" in capsys.readouterr().err
    assert main(base + ["--scenarios", "step_30_nominal", "--repeats", "1"]) == 2
    assert "at least 2" in capsys.readouterr().err


def test_drag_model_trims_find_the_fast_steady_flights_for_both_models():
    # continuation along speed: every set point of §4.4/§4.6 has its steady flight, and the
    # quasi-steady drag, equal below U, flies slower wherever the speed exceeds U
    from flapping_sil.analysis.reproduce import drag_model_trims
    from flapping_sil.models.nimble import NimbleParams

    p = NimbleParams()
    rows = drag_model_trims(p, [math.radians(s) for s in (15, 30, 60, 70)], 0.511, 0.1635, 22.0)
    assert all(r.equilibrium is not None for r in rows)
    by = {(r.drag_model, round(math.degrees(r.pitch_sp))): r for r in rows}
    for sp in (30, 60, 70):
        lin, qs = by[("linear", sp)], by[("quasi_steady", sp)]
        assert lin.w_ratio > 1.0
        assert qs.equilibrium.trim.speed < lin.equilibrium.trim.speed
