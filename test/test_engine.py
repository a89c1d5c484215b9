"""The closed-loop batch engine: batch == single, determinism, tick semantics, errors."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.config import ConfigError
from flapping_sil.engine.batch import EngineSettings, simulate
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.models.nimble import NimblePlant, hover_state
from flapping_sil.sensors.mocap import MOCAP_OUT_QW, MOCAP_OUT_QY
from flapping_sil.engine.wingbeat_run import scenario_robot

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
NOMINAL = SCENARIOS / "step_30_nominal.yaml"


@pytest.fixture(scope="module")
def nominal():
    return load_scenario(NOMINAL)


def with_source(run, source):
    return dataclasses.replace(run, autopilot=dataclasses.replace(run.autopilot, attitude_source=source))


def test_batch_equals_single_runs(nominal):
    runs = build_runs(nominal, repeats=2)
    # Different robots, gains and attitude sources inside one batch.
    runs.append(dataclasses.replace(runs[0], plant=NimblePlant(dataclasses.replace(
        runs[0].plant.record, dihedral_correction=0.0, inertia_yy=1.4e-4)), seed=99))
    runs.append(with_source(runs[1], "estimator"))
    runs.append(with_source(dataclasses.replace(runs[1], autopilot=dataclasses.replace(
        runs[1].autopilot, pd=dataclasses.replace(runs[1].autopilot.pd, kd=0.03))), "truth"))
    n = 1024
    batch = simulate(runs, n, nominal.settings(), progress=False)
    for i, run in enumerate(runs):
        alone = simulate([run], n, nominal.settings(), progress=False)
        assert np.max(np.abs(batch.data[i] - alone.data[0])) <= 1e-12
        np.testing.assert_array_equal(np.isnan(batch.mocap["measurement"][i]),
                                      np.isnan(alone.mocap["measurement"][0][: batch.mocap["measurement"].shape[1]]))
    # ... and the runs really differ from each other
    assert np.max(np.abs(batch["theta"][0] - batch["theta"][2])) > 1e-3


def test_runs_sharing_set_point_arrays_share_a_table_and_others_keep_their_own(nominal):
    run = build_runs(nominal, repeats=1)[0]
    n = 600
    other = {k: np.asarray(v, dtype=float).copy() for k, v in run.setpoints.items()}
    other["pitch_sp"][200:] = math.radians(-10.0)            # a different profile, in equal-valued arrays' place
    runs = [run, dataclasses.replace(run, seed=7), dataclasses.replace(run, setpoints=other)]
    batch = simulate(runs, n, nominal.settings(), progress=False)
    for i, r in enumerate(runs):
        np.testing.assert_array_equal(batch["pitch_sp"][i], np.asarray(r.setpoints["pitch_sp"], dtype=float)[:n])
    assert batch["theta"][2][-1] < 0.0 < batch["theta"][0][-1]


def test_page_advice_changes_nothing_but_the_pages_and_is_restored(nominal):
    from numpy._core import multiarray

    runs = build_runs(nominal, repeats=1)
    before = multiarray._set_madvise_hugepage(True)
    try:
        small = simulate(runs, 300, nominal.settings(), progress=False)
        huge = simulate(runs, 300, dataclasses.replace(nominal.settings(), huge_pages=True), progress=False)
        assert multiarray._set_madvise_hugepage(True) is True       # simulate() put numpy's setting back
    finally:
        multiarray._set_madvise_hugepage(before)
    np.testing.assert_array_equal(small.data, huge.data)


def test_same_seed_is_bit_identical_and_seeds_matter(nominal):
    runs = build_runs(nominal, repeats=1)
    a = simulate(runs, 600, nominal.settings(), progress=False)
    b = simulate(runs, 600, nominal.settings(), progress=False)
    np.testing.assert_array_equal(a.data, b.data)
    c = simulate([dataclasses.replace(runs[0], seed=runs[0].seed + 1)], 600, nominal.settings(), progress=False)
    assert not np.array_equal(a["gyro_y"], c["gyro_y"])


def test_chunking_does_not_change_results(nominal):
    runs = build_runs(nominal, repeats=1)
    a = simulate(runs, 1000, dataclasses.replace(nominal.settings(), chunk_ticks=512), progress=False)
    b = simulate(runs, 1000, dataclasses.replace(nominal.settings(), chunk_ticks=97), progress=False)
    np.testing.assert_array_equal(a.data, b.data)


def test_hover_holds_and_pitch_step_flies_forward(nominal):
    run = with_source(build_runs(nominal, repeats=1)[0], "truth")
    run = dataclasses.replace(run, initial_state=hover_state(run.plant.record))
    res = simulate([run], nominal.n_ticks, nominal.settings(), progress=False)
    t = res.time
    hover = t < 1.0
    assert np.max(np.abs(res["theta"][0][hover])) < 1e-9
    assert np.max(np.abs(res["u"][0][hover])) < 1e-9
    # after the step the reference reaches 30° and the robot pitches and flies forward
    assert res["theta_ref"][0][np.searchsorted(t, 1.8)] == pytest.approx(math.radians(30), abs=1e-3)
    assert res["theta"][0][np.searchsorted(t, 1.5)] > math.radians(10)
    assert res["u"][0][np.searchsorted(t, 2.5)] > 0.5


def test_command_delay_applies_previous_tick_command(nominal):
    run = with_source(build_runs(nominal, repeats=1)[0], "truth")
    now = simulate([run], 800, nominal.settings(), progress=False)
    late = simulate([run], 800, dataclasses.replace(nominal.settings(), command_delay_ticks=1), progress=False)
    # With the delay the applied dihedral command at tick k is the one computed at k-1.
    np.testing.assert_array_equal(late["cmd_dihedral_cmd"][0][1:], late["cmd_filtered"][0][:-1])
    np.testing.assert_array_equal(now["cmd_dihedral_cmd"][0], now["cmd_filtered"][0])


def test_mocap_source_feeds_latent_samples(nominal):
    run = build_runs(nominal, repeats=1)[0]
    assert run.autopilot.attitude_source == "mocap"
    res = simulate([run], 1024, nominal.settings(), progress=False)
    stamps = res.mocap["stamp"][0]
    arrivals = res.mocap["arrival"][0]
    valid = res.mocap["valid"][0]
    pitch = res.mocap["measurement"][0][:, 4]
    latency = run.mocap.latency_s
    np.testing.assert_allclose(arrivals[valid] - stamps[valid], latency)
    # theta_meas at each tick is the pitch of the newest valid sample that has arrived, as
    # the autopilot decodes it from the sample's quaternion: 2 atan2(q_y, q_w), which the
    # roll and yaw noise move from the Euler pitch by O(σ²) (docs/architecture.md)
    quat = res.mocap["measurement"][0]
    for k in range(100, 1024, 37):
        t = res.time[k]
        newest = np.flatnonzero(valid & (arrivals <= t))[-1]
        decoded = 2.0 * math.atan2(quat[newest, MOCAP_OUT_QY], quat[newest, MOCAP_OUT_QW])
        assert abs(res["theta_meas"][0][k] - decoded) <= 1e-15
        assert abs(res["theta_meas"][0][k] - pitch[newest]) < 5 * run.mocap.attitude_noise_std ** 2


def test_open_loop_segments_command_the_dihedral():
    scenario = load_scenario(SCENARIOS / "open_loop_pitch.yaml")
    run = build_runs(scenario, repeats=1)[0]
    res = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    open_loop = res["mode"][0] == 1.0
    assert open_loop.any()
    np.testing.assert_array_equal(res["cmd_dihedral_cmd"][0][open_loop], res["dihedral_sp"][0][open_loop])


def test_every_shipped_scenario_loads_and_expands():
    files = [p for p in sorted(SCENARIOS.glob("*.yaml")) if scenario_robot(p) == "nimble"]
    assert len(files) >= 9
    for path in files:
        scenario = load_scenario(path)
        runs = build_runs(scenario)
        assert len(runs) == scenario.repeats.count * len(scenario.variants) >= 5
        assert all(len(r.setpoints["pitch_sp"]) >= scenario.n_ticks for r in runs)


@pytest.mark.parametrize("edit, key", [
    (("repeats:\n  count: 5", "repeats:\n  count: 0"), "repeats.count"),
    (("engine:\n  substeps: 1", "engine:\n  substep: 1"), "engine.substep"),
    (("pitch_deg: 30", "pitch_deg: .inf"), "pilot.segments[1].pitch_deg"),
    (("kind: step, duration: 2.0", "kind: jump, duration: 2.0"), "pilot.segments[1].kind"),
    (("configuration: balanced", "configuration: upside_down"), "plant.configuration"),
])
def test_bad_scenarios_name_the_key(tmp_path, edit, key):
    text = NOMINAL.read_text()
    assert edit[0] in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key and str(path) in str(err.value)


def test_setpoints_shorter_than_the_run_are_refused(nominal):
    run = build_runs(nominal, repeats=1)[0]
    with pytest.raises(ValueError, match="fewer than"):
        simulate([run], nominal.n_ticks + 10, nominal.settings(), progress=False)


def test_numerical_core_does_not_import_rclpy():
    code = ("import sys, flapping_sil.engine.batch, flapping_sil.engine.scenario, flapping_sil.analysis.metrics, "
            "flapping_sil.cli.fly; assert 'rclpy' not in sys.modules, 'rclpy imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_flip_recapture_event_ends_the_segment_at_the_integrated_pitch():
    scenario = load_scenario(SCENARIOS / "open_loop_flip.yaml")
    (start, end, threshold), = scenario.profile.events()
    assert threshold == pytest.approx(math.radians(270))
    run = build_runs(scenario, repeats=1)[0]
    res = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    t = res.time
    mode = res["mode"][0]
    gyro_pitch = run.initial_state[4] + np.cumsum(res["gyro_y"][0]) / scenario.engine.control_rate_hz
    delay = run.metadata["setpoint_delay_s"]
    # the free-rotation segment (open loop) ends early, at the first tick where the
    # integrated gyro pitch reaches 270°, well before its 1 s maximum
    k_switch = np.flatnonzero((t > start + delay) & (mode == 0.0))[0]
    assert t[k_switch] < end + delay - 0.1
    assert gyro_pitch[k_switch] >= threshold > gyro_pitch[k_switch - 1]
    # ... then the next segment's set points apply, and the reference starts at the
    # measured attitude (no jump) instead of at the old set point
    assert res["pitch_sp"][0][k_switch] == pytest.approx(2 * math.pi)
    assert res["freq_sp"][0][k_switch] == pytest.approx(16.6)
    assert res["theta_ref"][0][k_switch] == pytest.approx(res["theta_meas"][0][k_switch], abs=1e-12)


def test_event_segment_without_event_runs_its_full_duration():
    scenario = load_scenario(SCENARIOS / "open_loop_flip.yaml")
    run = build_runs(scenario, repeats=1)[0]
    never = dataclasses.replace(run, events=tuple((s, e, 100.0) for s, e, _ in run.events))
    res = simulate([never], scenario.n_ticks, scenario.settings(), progress=False)
    (start, end, _), = run.events
    t, mode = res.time, res["mode"][0]
    first_closed = np.flatnonzero((t > start) & (mode == 0.0))[0]
    assert t[first_closed] == pytest.approx(end, abs=1.5 / scenario.engine.control_rate_hz)


def test_event_threshold_must_be_nonzero(tmp_path):
    text = (SCENARIOS / "open_loop_flip.yaml").read_text().replace("until_integrated_pitch_deg: 270",
                                                                    "until_integrated_pitch_deg: 0")
    path = tmp_path / "flip.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == "pilot.segments[3].until_integrated_pitch_deg"


def test_a_late_repeat_starts_from_the_initial_set_points_not_the_final_ones():
    from flapping_sil.engine.setpoints import parse_profile

    profile = parse_profile({"initial_pitch_deg": 0.0, "segments": [
        {"kind": "hold", "duration": 1.0}, {"kind": "step", "duration": 2.0, "pitch_deg": 30.0}]},
        "test", freq_max=25.0)
    out = profile.sample(np.array([-0.05, -0.001, 0.5, 1.5, 9.0]), hover_frequency=16.0)
    assert np.degrees(out["pitch_sp"]).round(9).tolist() == [0.0, 0.0, 0.0, 30.0, 30.0]
    assert out["freq_sp"].tolist() == [16.0] * 5 and out["mode"].tolist() == [0.0] * 5
    # and so in a scenario's repeats, whose set points come a little late or early
    scenario = load_scenario(SCENARIOS / "step_30_nominal.yaml")
    for run in build_runs(scenario, repeats=4):
        assert run.setpoints["pitch_sp"][0] == run.setpoints["pitch_sp"][1] == 0.0
