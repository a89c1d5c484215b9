"""``flapping-sil score``: a controller flown through the reference scenarios and compared
with the shipped reference bags in one command."""

from __future__ import annotations

import csv
import io
import shutil

import pytest

from flapping_sil.bags.reader import read_metadata
from flapping_sil.cli.main import main
from flapping_sil.cli.score import ScoreError, default_reference_dir, find_references, score

REFERENCES = default_reference_dir()


def test_references_are_the_shipped_bags_closed_loop_by_default():
    refs = find_references(REFERENCES)
    assert len(refs) == 15 and all(r.closed_loop for r in refs)
    assert {r.scenario for r in refs} == {"step_15", "step_30_nominal", "step_45", "step_60", "configurations_30",
                                          "gains_kp_30", "gains_kd_30", "fast_forward_70"}
    kd = {r.variant: r.graph_run for r in refs if r.scenario == "gains_kd_30"}
    assert kd == {"kd_nominal": 0, "kd_lower": 5, "kd_even_lower": 10}      # the run each bag holds
    named = find_references(REFERENCES, ["open_loop_flip", "step_15"])
    assert [(r.scenario, r.closed_loop) for r in named] == [("open_loop_flip", False), ("step_15", True)]


def test_bad_references_are_clear_errors(tmp_path):
    with pytest.raises(ScoreError, match="does not exist"):
        find_references(tmp_path / "nowhere")
    with pytest.raises(ScoreError, match="no reference bags"):
        find_references(tmp_path)
    with pytest.raises(ScoreError, match="no reference bag for scenario.*step_99.*there are"):
        find_references(REFERENCES, ["step_99"])
    shutil.copytree(REFERENCES / "step_15" / "nominal", tmp_path / "step_15" / "nominal")
    meta = tmp_path / "step_15" / "nominal" / "metadata.yaml"
    meta.write_text(meta.read_text().replace("graph_run:", "graph_rum:"))
    with pytest.raises(ScoreError, match="custom_data lacks graph_run"):
        find_references(tmp_path)


def test_cli_refuses_bad_input_before_flying(tmp_path, capsys):
    assert main(["score", "--out", str(tmp_path / "o"), "--reference", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "taken" / "step_15" / "nominal").mkdir(parents=True)
    assert main(["score", "--out", str(tmp_path / "taken"), "--scenarios", "step_15"]) == 2
    assert "already exists; choose a new --out" in capsys.readouterr().err


def test_the_autopilot_scores_perfectly_and_a_failing_controller_is_reported(tmp_path):
    pytest.importorskip("rclpy")
    refs = find_references(REFERENCES, ["step_30_nominal"])
    log = io.StringIO()
    code, comparisons = score(refs, tmp_path / "stock", log=log)
    assert code == 0, log.getvalue()[-3000:]
    recording = tmp_path / "stock" / "step_30_nominal" / "nominal" / "bag"
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(recording)["topics_with_message_count"]}
    assert counts["/ground_truth"] == 2560                      # a new flight, every tick recorded
    (c,) = comparisons
    assert [str(b) for b in c.simulated.bags] == [str(recording)]      # scored: the recording, not the reference
    # the reference is this run of the batch engine; the graph equals it to 1e-9 rad
    for s in ("u", "w", "q", "theta"):
        assert c.scores[s].corr > 0.9999 and c.scores[s].nrmse < 1e-3, (s, c.scores[s])
    rows = list(csv.DictReader(open(tmp_path / "stock" / "score.csv")))
    assert [r["signal"] for r in rows] == ["u", "w", "q", "theta"] and all(not r["error"] for r in rows)
    assert "step_30_nominal/nominal | 1.00 | 1.00 | 1.00 | 1.00" in (tmp_path / "stock" / "score.md").read_text()

    code, comparisons = score(refs, tmp_path / "broken", controller="flapping_sil.nodes.no_such_controller",
                              log=io.StringIO())
    assert code == 1 and comparisons == []
    assert "step_30_nominal/nominal: the node graph failed" in (tmp_path / "broken" / "score.md").read_text()
