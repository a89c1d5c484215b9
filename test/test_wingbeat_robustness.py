"""flapping-sil robustness for the wingbeat robots (analysis/wingbeat_robustness.py): a
seeded Monte-Carlo over model uncertainty and perturbed starts, the regulator unchanged;
samples reproducible one by one, the worst written as scenarios that fly them again."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from flapping_sil.analysis import wingbeat_robustness as wr
from flapping_sil.config import ConfigError
from flapping_sil.engine.wingbeat_run import load_tunable_plant, load_wingbeat_run

ROOT = Path(__file__).resolve().parents[1]
FOURBAR = ROOT / "config" / "robustness" / "fourbar_hover.yaml"


@pytest.fixture(scope="module")
def fourbar():
    spec = wr.load_spec(FOURBAR)
    return spec, load_tunable_plant(spec.scenario)


def test_a_sample_is_the_same_whatever_the_sample_count(fourbar):
    spec, plant = fourbar
    few = wr.run_robustness(dataclasses.replace(spec, samples=6), plant)
    more = wr.run_robustness(dataclasses.replace(spec, samples=12), plant)
    assert few.outcomes == more.outcomes[:6]
    assert len({o.perturbation for o in more.outcomes}) == 12          # every sample its own draw


def test_the_nominal_model_from_its_own_orbit_always_recovers(fourbar):
    """No uncertainty, no perturbation: every sample is the hover itself and succeeds (the
    command, never moved, counts as settled at once)."""
    spec, plant = fourbar
    still = dataclasses.replace(spec, samples=3, perturbations=(),
                                parameters=tuple(dataclasses.replace(u, sigma=0.0) for u in spec.parameters))
    result = wr.run_robustness(still, plant)
    assert result.successes == 3
    assert all(o.measures.settled_wingbeat == 0 and o.measures.final_attitude_deg < 1e-6 for o in result.outcomes)


def test_a_lighter_pitch_inertia_is_what_the_fourbar_failures_share(fourbar):
    """The four-bar regulator's open-loop pitch divergence (1.38x a wingbeat) leaves it
    sensitive to the pitch inertia: 20 % lighter, the nominal design tumbles from a small
    gust; 20 % heavier, it recovers."""
    from flapping_sil.analysis.perturbations import perturb
    from flapping_sil.analysis.wingbeat_tuning import measure_starts

    spec, plant = fourbar
    gains, _ = plant.design(plant.shipped_scales)
    start = perturb(plant.nominal, plant.body_index, "forward_gust", 0.07)[None, :]
    base = plant.base_params
    light, heavy = (measure_starts(plant, gains, start, ["gust"], spec.success,
                                   dataclasses.replace(base, inertia_yy=f * base.inertia_yy))[0] for f in (0.8, 1.2))
    assert light.fell and not heavy.fell
    result = wr.run_robustness(dataclasses.replace(spec, samples=60), plant)
    succeeded, failed = result.shift(base)["inertia_yy"]
    assert failed < 0.0 < succeeded


def test_the_worst_samples_fly_again_from_their_scenario_files(tmp_path, capsys):
    from flapping_sil.cli.main import main

    out = tmp_path / "out"
    assert main(["robustness", str(FOURBAR), "--samples", "24", "--out", str(out)]) == 0
    report = capsys.readouterr().out
    assert "of 24 (" in report and "Wilson 95 % interval" in report
    rows = [line for line in (out / "samples.csv").read_text().splitlines()[1:]]
    assert len(rows) == 24
    files = sorted(out.glob("sample_*[0-9].yaml"))
    assert files, report
    spec, plant = wr.load_spec(FOURBAR), None
    for path in files[:2]:
        index = int(path.stem.split("_")[1])
        row = next(r.split(",") for r in rows if r.split(",")[0] == str(index))
        run = load_wingbeat_run(path)
        flight = run.fly_batch()
        plant = load_tunable_plant(path)
        attitude, _ = plant.errors(plant.design(plant.shipped_scales)[0], flight.sections[None])
        fell = not np.all(np.isfinite(flight.sections)) or bool(np.nanmax(attitude) > np.pi / 2)
        assert fell == (row[4] == "1"), (path, row)
        assert run.wingbeats == spec.success.wingbeats


def test_a_gains_file_of_the_same_design_gives_the_same_outcomes(fourbar, tmp_path, capsys):
    from flapping_sil.cli.main import main

    spec, plant = fourbar
    gains, _ = plant.design(plant.shipped_scales)
    gains.save(tmp_path / "g.npz")
    assert main(["robustness", str(FOURBAR), "--samples", "8", "--out", str(tmp_path / "a")]) == 0
    assert main(["robustness", str(FOURBAR), "--samples", "8", "--gains", str(tmp_path / "g.npz"),
                 "--out", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    assert (tmp_path / "a" / "samples.csv").read_text() == (tmp_path / "b" / "samples.csv").read_text()
    nimble = ROOT / "config" / "robustness" / "nimble_step.yaml"
    assert main(["robustness", str(nimble), "--gains", str(tmp_path / "g.npz"), "--out", str(tmp_path / "c")]) == 2
    assert "--gains is a wingbeat robot's" in capsys.readouterr().err


@pytest.mark.parametrize("text, key", [
    ("robot: fourbar\n", "scenario"),
    ("robot: fourbar\nscenario: fourbar_hover\nfaults: []\n", "faults"),
    ("robot: fourbar\nscenario: fourbar_hover\nsamples: 0\n", "samples"),
    ("robot: fourbar\nscenario: fourbar_hover\nparameters: {mass: -0.1}\n", "parameters.mass"),
    ("robot: fourbar\nscenario: fourbar_hover\nperturbations: [{kind: tumble, size: 3}]\n", "perturbations[0].kind"),
    ("robot: fourbar\nscenario: fourbar_hover\nperturbations: [{kind: roll, size: [5, -5]}]\n",
     "perturbations[0].size"),
    ("robot: fourbar\nscenario: fourbar_hover\nsuccess: {wingbeats: 0}\n", "success.wingbeats"),
])
def test_bad_specs_say_what_is_wrong(tmp_path, text, key):
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        wr.load_spec(path)
    assert err.value.key == key


def test_a_parameter_at_zero_needs_an_absolute_sigma(tmp_path, fourbar):
    _, plant = fourbar
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump({"robot": "fourbar", "scenario": "fourbar_hover", "samples": 2,
                                    "parameters": {"shoulder_height": 0.1}}))
    with pytest.raises(ConfigError, match="absolute"):
        wr.run_robustness(wr.load_spec(path), plant)
    path.write_text(yaml.safe_dump({"robot": "fourbar", "scenario": "fourbar_hover", "samples": 2,
                                    "parameters": {"strips": 0.1}}))
    with pytest.raises(ConfigError, match="not a float parameter"):
        wr.run_robustness(wr.load_spec(path), plant)
