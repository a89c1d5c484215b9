"""Score a controller against the shipped reference bags, in one command.

Each reference bag (``bags/<scenario>/<variant>/``, written by ``flapping-sil reproduce``)
names the scenario and the run it holds (metadata.yaml ``custom_data``: ``scenario``,
``variant``, ``graph_run``). ``score`` flies that run of that scenario through the node
graph with the controller under test, records it, and compares the recording with the
reference as ``flapping-sil compare`` does: the reference is the "measured" group, the
new controller the "simulated" one (Kajak et al. 2019 §4.3 alignment; Table 3 metrics
for closed-loop scenarios, the §3.6 set for open-loop ones). Held-command scenarios do
not involve the controller, so only closed-loop references are flown unless named.
"""

from __future__ import annotations

import csv
import io
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, TextIO

from flapping_sil.analysis import compare
from flapping_sil.analysis.flight_data import MODE_CLOSED_LOOP
from flapping_sil.bags.reader import BagError, iter_decoded, read_metadata
from flapping_sil.paths import config_dir
from flapping_sil.topics import TOPIC_SETPOINT


class ScoreError(ValueError):
    """Bad references or options; the message says what to change."""


@dataclass(frozen=True)
class Reference:
    path: Path
    scenario: str
    variant: str
    graph_run: int
    scenario_file: Path
    closed_loop: bool

    @property
    def label(self) -> str:
        return f"{self.scenario}/{self.variant}"


def default_reference_dir() -> Path:
    """The shipped bags/ folder: next to config/ in the source tree and in share/flapping_sil."""
    return config_dir().parent / "bags"


def find_references(root: Path, scenarios: Sequence[str] | None = None) -> list[Reference]:
    """The reference bags under ``root`` (one per ``<scenario>/<variant>/`` folder).

    ``scenarios``: only these scenario names (any loop type); default every closed-loop one.
    """
    if not root.is_dir():
        raise ScoreError(f"reference folder {root} does not exist; give --reference (bags/ of the repository, "
                         "or the --out-bags folder of 'flapping-sil reproduce')")
    found = []
    for meta in sorted(root.glob("*/*/metadata.yaml")):
        found.append(_reference(meta.parent))
    if not found:
        raise ScoreError(f"no reference bags (<scenario>/<variant>/metadata.yaml) under {root}; "
                         "write them with 'flapping-sil reproduce --out-bags DIR'")
    if scenarios is None:
        chosen = [r for r in found if r.closed_loop]
    else:
        unknown = sorted(set(scenarios) - {r.scenario for r in found})
        if unknown:
            raise ScoreError(f"no reference bag for scenario(s) {', '.join(unknown)} under {root}; "
                             f"there are: {', '.join(sorted({r.scenario for r in found}))}")
        chosen = [r for r in found if r.scenario in scenarios]
    if not chosen:
        raise ScoreError(f"no closed-loop reference bag under {root}; name scenarios with --scenarios")
    return chosen


def _reference(path: Path) -> Reference:
    try:
        custom = read_metadata(path).get("custom_data") or {}
    except BagError as exc:
        raise ScoreError(str(exc)) from None
    missing = [k for k in ("scenario", "variant", "graph_run") if k not in custom]
    if missing:
        raise ScoreError(f"{path}/metadata.yaml: custom_data lacks {', '.join(missing)}: not a reference bag "
                         "of 'flapping-sil reproduce'")
    scenario_file = config_dir() / "scenarios" / f"{custom['scenario']}.yaml"
    if not scenario_file.is_file():
        raise ScoreError(f"{path}: its scenario {custom['scenario']!r} is not in {scenario_file.parent}")
    try:
        setpoints = [(int(msg.mode), msg.pitch) for _, msg in iter_decoded(path, [TOPIC_SETPOINT])]
    except BagError as exc:
        raise ScoreError(str(exc)) from None
    if not setpoints:
        raise ScoreError(f"{path}: no {TOPIC_SETPOINT} messages: cannot tell the scenario's loop type")
    # scored as Table 3 scores a flight: closed loop throughout, aligned on a pitch step
    # (the §3.6 climb holds θ_sp = 0 in closed loop: no step to align on)
    step = len({pitch for _, pitch in setpoints}) > 1
    return Reference(path, str(custom["scenario"]), str(custom["variant"]), int(custom["graph_run"]),
                     scenario_file, step and {mode for mode, _ in setpoints} == {MODE_CLOSED_LOOP})


def score(references: Sequence[Reference], out: Path, controller: str | None = None, name: str | None = None,
          node_params: dict[str, list[str]] | None = None, params_file: Path | None = None,
          log: TextIO = sys.stdout) -> tuple[int, list[compare.Comparison]]:
    """Fly and compare every reference; returns (exit status, comparisons).

    Writes ``out/<scenario>/<variant>/`` (the recording ``bag/``, ``metrics.md``,
    ``metrics.csv``, ``compare.png``) and ``out/score.md`` / ``out/score.csv``.
    Status 1 if any flight failed (the others are still scored)."""
    from flapping_sil.analysis.compare_figures import plot_comparison
    from flapping_sil.cli.graph import run_graph
    from flapping_sil.cli.reproduce import PUBLISHED

    label = name or (controller or "flapping_sil autopilot")
    taken = [out / r.scenario / r.variant for r in references if (out / r.scenario / r.variant).exists()]
    if taken:       # checked before flying: a score never overwrites an earlier one
        raise ScoreError(f"{taken[0]} already exists; choose a new --out folder")
    results: list[tuple[Reference, compare.Comparison | None, str]] = []
    for ref in references:
        folder = out / ref.scenario / ref.variant
        log.write(f"[score] {ref.label}: flying run {ref.graph_run} of {ref.scenario_file.name} with {label}\n")
        code = run_graph(ref.scenario_file, ref.graph_run, node_params, controller=controller,
                         params_file=params_file, bag=folder / "bag", log=log)
        if code != 0:
            results.append((ref, None, f"the node graph failed (exit {code}); see its log above"))
            continue
        try:
            result = compare.compare_bags([ref.path], [folder / "bag"], open_loop=not ref.closed_loop,
                                          name=f"{label} vs reference {ref.label}",
                                          published=PUBLISHED.get((ref.scenario, ref.variant)))
        except compare.INPUT_ERRORS as exc:
            results.append((ref, None, f"not comparable: {exc}"))
            continue
        compare.write_tables(result, folder)
        plot_comparison(result, folder / "compare.png")
        results.append((ref, result, ""))
    out.mkdir(parents=True, exist_ok=True)
    (out / "score.md").write_text(summary_markdown(results, label))
    (out / "score.csv").write_text(summary_csv(results))
    log.write(summary_markdown(results, label))
    log.write(f"[score] wrote {out / 'score.md'}, {out / 'score.csv'} and one folder per reference\n")
    return (1 if any(c is None for _, c, _ in results) else 0), [c for _, c, _ in results if c is not None]


def summary_markdown(results: Sequence[tuple[Reference, compare.Comparison | None, str]], label: str) -> str:
    lines = [f"# {label} against the reference bags", "",
             "Each row: the reference run flown again through the node graph with this controller, compared "
             "with the reference bag (Pearson correlation and range-normalised RMSE, Kajak et al. 2019 Table 3; "
             "open-loop rows: the §3.6 set). Per-run tables and figures are in the `<scenario>/<variant>/` "
             "folders.", ""]
    for closed in (True, False):
        rows = [(r, c) for r, c, _ in results if c is not None and r.closed_loop == closed]
        if not rows:
            continue
        signals = rows[0][1].signals
        names = [compare.LABELS[s] for s in signals]
        lines += ["| reference | " + " | ".join(f"corr {n}" for n in names) + " | "
                  + " | ".join(f"NRMSE {n}" for n in names) + " |",
                  "|---|" + "---|" * (2 * len(signals))]
        for ref, c in rows:
            scores = [c.scores[s] for s in signals]
            corr = [compare.format_score(None if sc is None else sc.corr, corr=True) for sc in scores]
            nrmse = [compare.format_score(None if sc is None else sc.nrmse, corr=False) for sc in scores]
            lines.append(f"| {ref.label} | " + " | ".join(corr + nrmse) + " |")
        lines.append("")
    failed = [(r, why) for r, c, why in results if c is None]
    if failed:
        lines += ["Not scored:", ""] + [f"- {r.label}: {why}" for r, why in failed] + [""]
    return "\n".join(lines)


def summary_csv(results: Sequence[tuple[Reference, compare.Comparison | None, str]]) -> str:
    """One row per reference and signal, full precision; empty scores where there are none."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["scenario", "variant", "loop", "signal", "corr", "nrmse", "error"])
    for ref, c, why in results:
        loop = "closed" if ref.closed_loop else "open"
        if c is None:
            writer.writerow([ref.scenario, ref.variant, loop, "", "", "", why])
            continue
        for s in c.signals:
            sc = c.scores[s]
            writer.writerow([ref.scenario, ref.variant, loop, s, "" if sc is None else repr(sc.corr),
                             "" if sc is None else repr(sc.nrmse), ""])
    return buf.getvalue()
