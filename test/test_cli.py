"""The demo/simulate command end to end, and its error path."""

from __future__ import annotations

import json
from pathlib import Path

from flapping_sil.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def test_simulate_writes_figure_metrics_and_results(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", str(ROOT / "config/scenarios/step_15.yaml"), "--out", str(out), "--repeats", "2"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["runs"] == 2
    step = summary["variants"]["nominal"]["step"]
    assert step["rise_time_s"]["mean"] > 0 and step["peak_speed_ms"]["mean"] > 0
    png = out / "step_15_nominal.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "results.npz").stat().st_size > 0
    assert "| rise_time_s |" in (out / "metrics.md").read_text()


def test_bad_scenario_is_a_clear_error_exit(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration_s: 1.0\npilot: {segments: [{kind: hold}]}\n")
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "pilot.segments[0].duration" in err and str(bad) in err


def test_stability_map_command_writes_png(tmp_path):
    assert main(["stability-map", "--out", str(tmp_path), "--max-speed", "2"]) == 0
    assert (tmp_path / "stability_map.png").read_bytes()[:4] == b"\x89PNG"


def test_simulate_bags_are_the_runs_and_never_overwrite(tmp_path, capsys):
    from flapping_sil.bags.reader import iter_decoded, read_metadata
    from flapping_sil.engine.results import Results

    scenario = str(ROOT / "config/scenarios/step_15.yaml")
    bags = tmp_path / "bags"
    assert main(["simulate", scenario, "--out", str(tmp_path / "a"), "--repeats", "2", "--bags", str(bags)]) == 0
    assert sorted(p.name for p in bags.iterdir()) == ["nominal_r0", "nominal_r1"]
    results = Results.load(tmp_path / "a" / "results.npz")
    for i in range(2):
        info = read_metadata(bags / f"nominal_r{i}")
        assert info["custom_data"]["repeat"] == str(i) and info["custom_data"]["scenario_file"] == scenario
        pitch = [m.pitch_ref for _, m in iter_decoded(bags / f"nominal_r{i}", ["/autopilot/status"])]
        assert pitch == list(results["theta_ref"][i])                    # the run's own numbers
    # an existing bag is refused before anything flies: no results are written either
    assert main(["simulate", scenario, "--out", str(tmp_path / "b"), "--repeats", "2", "--bags", str(bags)]) == 2
    assert "nominal_r0 already exists (2 of the 2 bags do); choose a new --bags folder" in capsys.readouterr().err
    assert not (tmp_path / "b" / "results.npz").exists()
