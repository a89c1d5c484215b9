"""flapping-sil tune: the Nimble's pitch PD gains against written requirements. The search
must find the paper's §4.6 lesson by itself: the nominal K_D oscillates in the 70° flight,
a higher one does not."""

from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis.stability import NOMINAL_KD, NOMINAL_KP
from flapping_sil.analysis.tuning import Tuner, load_requirements, tune
from flapping_sil.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS = ROOT / "config" / "tuning" / "nimble_pd.yaml"


@pytest.fixture(scope="module")
def tuner():
    return Tuner(load_requirements(REQUIREMENTS))


def test_the_papers_gains_oscillate_at_70_degrees_and_its_fix_does_not(tuner):
    nominal, paper_fix = tuner.evaluate([(NOMINAL_KP, NOMINAL_KD), (NOMINAL_KP, 2.5 * NOMINAL_KD)])
    assert tuner.nominal_gains == (NOMINAL_KP, NOMINAL_KD)
    # the nominal K_D: the step is fine, the 70° flight oscillates by tens of degrees (§4.6's ~30°)
    assert [v.split()[0] for v in nominal.violations] == ["fast-flight"] and nominal.oscillation_deg > 20.0
    # 2.5 × K_D, the paper's fix: no oscillation; its least damping (a lightly damped mode the
    # command filter brings in) misses this file's 0.05: the requirements are a trade-off
    assert paper_fix.oscillation_deg < 1.0 and paper_fix.min_damping < 0.05
    assert [v.split()[0] for v in paper_fix.violations] == ["least"]
    assert nominal.cost > 1.0 > paper_fix.cost - 1.0


def test_tune_rediscovers_a_higher_kd_on_its_own(tuner):
    """The default search (12 generations of 16, 209 candidates, each over every repeat)
    from the file's box, seeded: the winner meets every requirement with a K_D about twice
    the nominal (the paper's fix was 2.5×)."""
    result = tune(load_requirements(REQUIREMENTS), seed=0)
    best = result.best
    assert best.meets and not result.nominal.meets
    assert 1.8 * NOMINAL_KD < best.kd < 3.0 * NOMINAL_KD
    assert best.oscillation_deg <= 2.0 and best.min_damping >= 0.05 and best.overshoot_deg <= 15.0
    assert result.evaluations == 209
    again = tuner.evaluate([(best.kp, best.kd)])[0]
    assert again == best                            # the batch engine is deterministic


@pytest.mark.parametrize("text, key", [
    ("gains: {kp_min: 1.0, kp_max: 0.5}\n", "gains.kp_min"),
    ("stability: {min_damping: high}\n", "stability.min_damping"),
    ("step: {max_overshoot_deg: -1}\n", "step.max_overshoot_deg"),
    ("speed: 3\n", "speed"),
    ("fast_flight: {scenario: nope}\n", "nope"),
])
def test_bad_requirements_say_what_is_wrong(tmp_path, text, key):
    path = tmp_path / "req.yaml"
    path.write_text(text)
    with pytest.raises((ConfigError, FileNotFoundError), match=key.replace(".", r"\.")):
        Tuner(load_requirements(path))


def test_the_cli_writes_a_report_and_a_params_file_the_autopilot_flies(tmp_path, capsys):
    import yaml

    from flapping_sil.cli.main import main

    req = tmp_path / "req.yaml"
    req.write_text(REQUIREMENTS.read_text())
    assert main(["tune", str(req), "--out", str(tmp_path / "out"), "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "| scenario's | 0.5110 | 0.0654 | 15.00 |" in text and "| tuned |" in text and "x the scenario's" in text
    params = yaml.safe_load((tmp_path / "out" / "autopilot_params.yaml").read_text())["autopilot"]["ros__parameters"]
    assert set(params) == {"pd.kp", "pd.kd"} and params["pd.kd"] > 1.8 * NOMINAL_KD
    assert main(["tune", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_the_node_graph_flies_the_tuned_params_file(tmp_path):
    """The params file tune writes, given to the node graph (flapping-sil run
    --params-file), flies those gains from tick 0: the recorded pitch equals the batch
    engine's with them, to 1e-9 rad (the graph's tolerance)."""
    import dataclasses
    import io

    import numpy as np

    from flapping_sil.bags.reader import iter_decoded
    from flapping_sil.cli.graph import run_graph
    from flapping_sil.engine.batch import simulate
    from flapping_sil.engine.scenario import build_runs, load_scenario
    from flapping_sil.frames import quaternion_to_pitch

    kp, kd = 0.5435, 0.1463
    params = tmp_path / "autopilot_params.yaml"
    params.write_text(f"autopilot:\n  ros__parameters:\n    pd.kp: {kp}\n    pd.kd: {kd}\n")
    text = (ROOT / "config" / "scenarios" / "step_30_nominal.yaml").read_text().replace("duration_s: 5.0",
                                                                                          "duration_s: 1.5")
    scenario = tmp_path / "step.yaml"
    scenario.write_text(text.replace("  params: nimble/", f"  params: {ROOT}/config/nimble/")
                        .replace("  params: autopilot/", f"  params: {ROOT}/config/autopilot/"))
    log = io.StringIO()
    assert run_graph(scenario, 0, params_file=params, bag=tmp_path / "bag", log=log) == 0, log.getvalue()[-3000:]
    theta = [quaternion_to_pitch(m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                                 m.pose.pose.orientation.z) for _, m in iter_decoded(tmp_path / "bag", ["/ground_truth"])]
    sc = load_scenario(scenario)
    run = build_runs(sc)[0]
    tuned = dataclasses.replace(run, autopilot=dataclasses.replace(
        run.autopilot, pd=dataclasses.replace(run.autopilot.pd, kp=kp, kd=kd)))
    batch = simulate([tuned], sc.n_ticks, sc.settings(), progress=False).run(0)["theta"]
    nominal = simulate([run], sc.n_ticks, sc.settings(), progress=False).run(0)["theta"]
    assert len(theta) == sc.n_ticks
    assert np.max(np.abs(np.unwrap(theta) - batch[:len(theta)])) < 1e-9
    assert np.max(np.abs(batch - nominal)) > np.radians(1.0)     # the gains do change the flight


def test_tune_schedules_kd_for_scheduled_pd_and_finds_the_high_speed_gain(tmp_path, capsys):
    """--schedule: K_D over scheduled_pd's own schedule speeds (its start-up design's), linear
    between 3 knots. The controller's start-up design (best-damped linear design per speed)
    still oscillates at 70°, as the constant nominal K_D does; the tuned schedule does not,
    with a K_D at the top of the schedule (held beyond it, where the 70° flight is) of about
    twice the nominal."""
    import yaml

    from flapping_sil.autopilot.schedule import design_kd_schedule
    from flapping_sil.cli.main import main
    from flapping_sil.engine.scenario import build_runs, load_scenario

    out = tmp_path / "out"
    assert main(["tune", str(REQUIREMENTS), "--schedule", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| scheduled_pd's start-up design |" in text and "| constant nominal K_D |" in text
    params = yaml.safe_load((out / "scheduled_pd_params.yaml").read_text())["autopilot"]["ros__parameters"]
    run = build_runs(load_scenario(ROOT / "config" / "scenarios" / "step_30_nominal.yaml"), repeats=1)[0]
    speeds = design_kd_schedule(run.plant.record, NOMINAL_KP).speeds
    kd = params["schedule.kd"]
    assert set(params) == {"schedule.kd"} and len(kd) == len(speeds)
    assert kd[-1] > 1.8 * NOMINAL_KD
    # linear between the 3 knots (0, 2, 4 m/s)
    assert np.allclose(np.interp(speeds, [speeds[0], speeds[len(speeds) // 2], speeds[-1]],
                                 [kd[0], kd[len(speeds) // 2], kd[-1]]), kd)
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if line.startswith("| ")}
    assert rows["scheduled_pd's start-up design"].endswith("|") and "fast-flight" in rows["scheduled_pd's start-up design"]
    assert rows["tuned"].rstrip().endswith("yes |")
    assert main(["tune", str(REQUIREMENTS), "--schedule", "--knots", "1", "--out", str(out)]) == 2


def test_tune_verifies_its_winner_in_the_node_graph(tmp_path, capsys):
    """--verify-in-graph: run 0 of both scenarios through the node graph with the written
    params file, recorded; the requirements' measures from the bags go to the report."""
    import yaml

    from flapping_sil.cli.main import main

    scenarios = ROOT / "config" / "scenarios"
    step = tmp_path / "step.yaml"
    fast = tmp_path / "fast.yaml"
    for src, dst, changes in ((scenarios / "step_30_nominal.yaml", step, {"duration_s": 3.0}),
                              (scenarios / "fast_forward_70.yaml", fast, {"duration_s": 13.2})):
        data = yaml.safe_load(src.read_text())
        data.update(changes)
        data["plant"]["params"] = str(ROOT / "config" / data["plant"]["params"])
        data["autopilot"]["params"] = str(ROOT / "config" / data["autopilot"]["params"])
        data["repeats"]["count"] = 2
        dst.write_text(yaml.safe_dump(data))
    req = tmp_path / "req.yaml"
    req.write_text(yaml.safe_dump({"step": {"scenario": str(step)}, "fast_flight": {"scenario": str(fast)},
                                   "gains": {"kp_min": 0.45, "kp_max": 0.6, "kd_min": 0.12, "kd_max": 0.2}}))
    out = tmp_path / "out"
    main(["tune", str(req), "--out", str(out), "--generations", "1", "--population", "2", "--verify-in-graph"])
    report = (out / "report.md").read_text()
    assert "The winner through the node graph" in report, capsys.readouterr().err
    graph_rows = [line.split("|") for line in report.splitlines() if " run 0 |" in line]
    assert len(graph_rows) == 2 and (out / "graph_step" / "metadata.yaml").is_file()
    t90, overshoot = float(graph_rows[0][2]), float(graph_rows[0][3])
    assert 0.1 < t90 < 0.4 and 0.0 <= overshoot < 20.0
    assert float(graph_rows[1][4]) < 2.0          # K_D in 0.12-0.2: no oscillation at 70°, in the graph too


def test_the_command_filters_cutoff_is_searched_when_the_box_has_one(tmp_path, capsys):
    import yaml

    from flapping_sil.cli.main import main

    data = yaml.safe_load(REQUIREMENTS.read_text())
    data["gains"].update({"cutoff_min_hz": 4.0, "cutoff_max_hz": 40.0})
    path = tmp_path / "req.yaml"
    path.write_text(yaml.safe_dump(data))
    tuner = Tuner(load_requirements(path))
    slow, fast = tuner.evaluate([(NOMINAL_KP, 0.15, 4.0), (NOMINAL_KP, 0.15, 40.0)])
    assert (slow.cutoff_hz, fast.cutoff_hz) == (4.0, 40.0)
    # a 4 Hz filter lags: the step comes later and the loop is less damped than through 40 Hz
    assert slow.response_time_s > fast.response_time_s and slow.min_damping < fast.min_damping
    # the scenario's own cut-off is the default
    assert tuner.evaluate([(NOMINAL_KP, 0.15, 15.0)]) == tuner.evaluate([(NOMINAL_KP, 0.15)])
    assert main(["tune", str(path), "--out", str(tmp_path / "out"), "--generations", "2", "--population", "3"]) in (0, 1)
    params = yaml.safe_load((tmp_path / "out" / "autopilot_params.yaml").read_text())["autopilot"]["ros__parameters"]
    assert set(params) == {"pd.kp", "pd.kd", "command_filter.cutoff_hz"} and 4.0 <= params["command_filter.cutoff_hz"] <= 40.0
    data["gains"].update({"cutoff_min_hz": 0.0})
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="cutoff_min_hz"):
        load_requirements(path)
