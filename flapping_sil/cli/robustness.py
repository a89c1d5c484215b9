"""``flapping-sil robustness``: the shipped controller under faults and parameter uncertainty
(flapping_sil.analysis.robustness): report, figure, per-sample table and the worst samples
as scenario files that fly them again."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import yaml

from flapping_sil.analysis.robustness import RobustnessResult, load_spec, run_robustness, sample_scenario, wilson_interval
from flapping_sil.engine.distributed import open_mapper


def _figure(result: RobustnessResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = result.results
    t = res.time
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    error = np.degrees(res["theta"] - res["theta_ref"])
    for i, o in enumerate(result.outcomes):
        if o.success:
            ax.plot(t, error[i], color="0.6", lw=0.5, alpha=0.5)
    for i, o in enumerate(result.outcomes):
        if not o.success:
            ax.plot(t, error[i], color="tab:red", lw=0.8)
    limit = result.spec.success.max_tracking_error_deg
    ax.axhline(limit, color="k", ls=":", lw=0.8)
    ax.axhline(-limit, color="k", ls=":", lw=0.8)
    ax.set_ylim(-3 * limit, 3 * limit)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("θ − θ_ref [°]")
    ax.set_title(f"{len(result.outcomes)} samples: successes grey, failures red", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _rate(ok: int, n: int) -> str:
    return f"{ok / n:.1%}" if n else "–"


def _faults_text(outcome) -> str:
    return "; ".join(f"{f.kind} {f.start_s:.2f}-{'end' if math.isinf(f.end_s) else f'{f.end_s:.2f}'} s "
                     + json.dumps(f.settings(), sort_keys=True) for f in outcome.sample.faults) or "none"


def run_robustness_cli(spec_path: Path, out: Path, samples: int | None, scheduler: str | None) -> int:
    spec = load_spec(spec_path)
    if samples is not None:
        if samples < 1:
            raise ValueError(f"--samples must be at least 1, got {samples}")
        from dataclasses import replace

        spec = replace(spec, samples=samples)
    with open_mapper(scheduler, "chunks of samples") as mapper:
        result = run_robustness(spec, mapper)
    out.mkdir(parents=True, exist_ok=True)
    n = len(result.outcomes)
    ok = sum(o.success for o in result.outcomes)
    lo, hi = wilson_interval(ok, n)
    rows = "\n".join(f"| {kind} | {hit} | {_rate(hit_ok, hit)} | {miss} | {_rate(miss_ok, miss)} |"
                     for kind, (hit, hit_ok, miss, miss_ok) in result.by_kind().items())
    worst = result.worst(5)
    worst_rows = []
    for o in worst:
        name = f"sample_{o.sample.index}.yaml"
        (out / name).write_text(f"# {spec.source}: robustness sample {o.sample.index}; fly it again with\n"
                                f"#   flapping-sil simulate {out / name}  (run {o.sample.index})\n"
                                f"#   flapping-sil run {out / name} --run {o.sample.index}\n"
                                + yaml.safe_dump(sample_scenario(spec, o.sample), sort_keys=False), encoding="utf-8")
        params = ", ".join(f"{k} {v:.4g}" for k, v in o.sample.parameters.items()) or "nominal"
        worst_rows.append(f"| {o.sample.index} | {'yes' if o.success else 'no: ' + '; '.join(o.failures)} | "
                          f"{o.max_tracking_error_deg:.2f} | {o.max_pitch_deg:.1f} | {o.final_error_deg:.2f} | "
                          f"{o.altitude_loss_m:.2f} | "
                          f"{_faults_text(o)} | {params} | [{name}]({name}) |")
    base = spec.scenario.plant_params
    params_rows = []
    for k in spec.parameters:
        dev = {flag: [o.sample.parameters[k] / getattr(base, k) - 1.0 for o in result.outcomes if o.success == flag]
               for flag in (True, False)}
        params_rows.append(f"| {k} | {np.mean(dev[True]):+.1%} | {np.mean(dev[False]):+.1%} |" if dev[True] and dev[False]
                           else f"| {k} | – | – |")
    params_table = ("\n\nWhich uncertain parameters the failures share (mean deviation from the scenario's value):\n\n"
                    "| parameter | successes | failures |\n|---|---|---|\n" + "\n".join(params_rows)
                    if spec.parameters else "")
    s = spec.success
    report = (f"# flapping-sil robustness: {spec.source}\n\n"
              f"{n} samples of {spec.scenario.name} (seed {spec.seed}), the shipped gains; uncertainty "
              f"{', '.join(f'{k} ±{v:.0%} (1σ)' for k, v in spec.parameters.items()) or 'none'}; "
              f"{len(spec.faults)} fault templates.\n\n"
              f"Success (|θ − θ_ref| ≤ {s.max_tracking_error_deg:g}° after {s.start_window_s:g} s, |θ| ≤ "
              f"{s.max_pitch_deg:g}°, mean error over the last {s.final_window_s:g} s ≤ {s.final_error_deg:g}°, "
              f"at most {s.max_altitude_loss_m:g} m below the start): "
              f"**{ok} of {n} ({ok / n:.1%}; Wilson 95 % interval {lo:.1%} – {hi:.1%})**.\n\n"
              "| fault kind | samples with it | success | samples without | success |\n|---|---|---|---|---|\n"
              f"{rows}{params_table}\n\n## The worst samples\n\n"
              "| sample | success | max error [°] | max \\|θ\\| [°] | final error [°] | altitude loss [m] | faults | "
              "parameters | scenario |\n|---|---|---|---|---|---|---|---|---|\n" + "\n".join(worst_rows)
              + "\n\n![tracking errors](tracking_errors.png)\n")
    _figure(result, out / "tracking_errors.png")
    with (out / "samples.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["sample", "success", "max_tracking_error_deg", "max_pitch_deg", "final_error_deg",
                    "altitude_loss_m", "failures", "faults", *spec.parameters])
        for o in result.outcomes:
            w.writerow([o.sample.index, int(o.success), f"{o.max_tracking_error_deg:.4f}", f"{o.max_pitch_deg:.3f}",
                        f"{o.final_error_deg:.4f}", f"{o.altitude_loss_m:.4f}", "; ".join(o.failures), _faults_text(o),
                        *(f"{o.sample.parameters[k]:.6g}" for k in spec.parameters)])
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {out / 'samples.csv'}, {out / 'tracking_errors.png'}")
    return 0


__all__ = ["run_robustness_cli"]
