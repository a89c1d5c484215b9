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


def run_robustness_cli(spec_path: Path, out: Path, samples: int | None, scheduler: str | None,
                       gains_file: Path | None = None) -> int:
    from dataclasses import replace

    from flapping_sil.config import ConfigError, load_yaml
    from flapping_sil.engine.wingbeat_run import ROBOTS

    if samples is not None and samples < 1:
        raise ValueError(f"--samples must be at least 1, got {samples}")
    robot = load_yaml(spec_path).get("robot", "nimble")
    if robot in ROBOTS:
        return _run_wingbeat_robustness(spec_path, out, samples, scheduler, gains_file)
    if robot != "nimble":
        raise ConfigError(str(spec_path), "robot", f"no such robot {robot!r} (nimble, {', '.join(sorted(ROBOTS))})")
    if gains_file is not None:
        raise ConfigError(str(spec_path), "robot", "--gains is a wingbeat robot's gains file; the Nimble's gains "
                                                   "come from the scenario")
    spec = load_spec(spec_path)
    if samples is not None:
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


def _run_wingbeat_robustness(spec_path: Path, out: Path, samples: int | None, scheduler: str | None,
                             gains_file: Path | None) -> int:
    """A wingbeat robot's regulator under model uncertainty from perturbed starts
    (analysis/wingbeat_robustness.py): report, per-sample table, the worst samples as
    parameter and scenario files that fly them again."""
    from dataclasses import asdict, replace

    from flapping_sil.analysis import wingbeat_robustness as wr
    from flapping_sil.analysis.wingbeat_tuning import describe_uncertainty
    from flapping_sil.engine.wingbeat_run import load_tunable_plant

    spec = wr.load_spec(spec_path)
    if samples is not None:
        spec = replace(spec, samples=samples)
    plant = load_tunable_plant(spec.scenario)
    if plant.robot != spec.robot:
        raise ValueError(f"{spec_path} names robot {spec.robot}, its scenario {spec.scenario} is the {plant.robot}'s")
    gains = plant.load_gains(gains_file) if gains_file is not None else None
    with open_mapper(scheduler, "chunks of samples") as mapper:
        result = wr.run_robustness(spec, plant, gains, mapper=mapper,
                                   remote=(str(Path(spec_path).resolve()),
                                           str(Path(gains_file).resolve()) if gains_file else None))
    out.mkdir(parents=True, exist_ok=True)
    n, ok = len(result.outcomes), result.successes
    lo, hi = result.interval
    judged = f"the gains file {gains_file}" if gains_file else f"the scenario's design ({plant.scenario})"
    kinds = {}
    for o in result.outcomes:
        hit, good = kinds.get(o.perturbation[0], (0, 0))
        kinds[o.perturbation[0]] = (hit + 1, good + o.success)
    kind_rows = [f"| {k} | {hit} | {_rate(good, hit)} |" for k, (hit, good) in kinds.items()]
    shift_rows = [f"| {k} | {a:+.1%} | {b:+.1%} |" if getattr(plant.base_params, k) else f"| {k} | {a:+.3g} | {b:+.3g} |"
                  for k, (a, b) in result.shift(plant.base_params).items()]
    worst_rows = []
    for o in result.worst(5):
        params_name, scenario_name = f"sample_{o.index}_params.yaml", f"sample_{o.index}.yaml"
        record = replace(plant.base_params, **o.parameters)
        (out / params_name).write_text(f"# {spec.source}: robustness sample {o.index}'s parameters\n"
                                       + yaml.safe_dump(asdict(record), sort_keys=False), encoding="utf-8")
        scenario = yaml.safe_load(Path(spec.scenario).read_text(encoding="utf-8"))
        scenario["name"] = f"{scenario.get('name', plant.scenario)}_sample_{o.index}"
        scenario.setdefault("plant", {})["params"] = str((out / params_name).resolve())
        scenario["perturbation"] = {"kind": o.perturbation[0], "size": o.perturbation[1]}
        scenario["wingbeats"] = spec.success.wingbeats
        if gains_file is None:
            header = f"# {spec.source}: robustness sample {o.index}; fly it again with\n"
        else:
            header = (f"# {spec.source}: robustness sample {o.index} (gains {gains_file}: "
                      f"--param controller:gains_file:=...); fly it again with\n")
        (out / scenario_name).write_text(header + f"#   flapping-sil run {out / scenario_name}\n"
                                         + yaml.safe_dump(scenario, sort_keys=False), encoding="utf-8")
        drawn = ", ".join(f"{k} {v:.4g}" for k, v in o.parameters.items()) or "nominal"
        worst_rows.append(f"| {o.index} | {o.perturbation[0]} {o.perturbation[1]:+.3g} | {'; '.join(o.violations)} | "
                          f"{drawn} | [{scenario_name}]({scenario_name}) |")
    s = spec.success
    uncertainty = describe_uncertainty(spec.parameters)
    starts = ", ".join(f"{p.kind} [{p.lo:g}, {p.hi:g}]" for p in spec.perturbations) or "none"
    report = "\n".join([
        f"# flapping-sil robustness: {spec.source}", "",
        f"{n} samples (seed {spec.seed}) of the {plant.robot}'s regulator, {judged}; model uncertainty (1σ) "
        f"{uncertainty}; each sample from one perturbed start ({starts}).", "",
        f"Success ({s.wingbeats} wingbeats, no fall, the command settled by wingbeat {s.settle_wingbeats}, within "
        f"{s.final_attitude_deg:g}° and {1e3 * s.final_position_m:g} mm of the set point's orbit at the end, at most "
        f"{s.max_saturated_wingbeats} wingbeats with a command at its bound): **{ok} of {n} ({ok / n:.1%}; Wilson 95 % "
        f"interval {lo:.1%} – {hi:.1%})**.", "",
        "| start | samples | success |", "|---|---|---|", *kind_rows, "",
        "Which uncertain parameters the failures share (mean deviation from the scenario's value):", "",
        "| parameter | successes | failures |", "|---|---|---|", *shift_rows, "",
        "## The worst samples", "", "| sample | start | why | parameters | scenario |", "|---|---|---|---|---|",
        *worst_rows, ""])
    with (out / "samples.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["sample", "success", "start", "size", "fell", "settled_wingbeat", "final_attitude_deg",
                    "final_position_m", "saturated_wingbeats", "violations", *(u.field for u in spec.parameters)])
        for o in result.outcomes:
            m = o.measures
            w.writerow([o.index, int(o.success), o.perturbation[0], f"{o.perturbation[1]:.6g}", int(m.fell),
                        "" if m.settled_wingbeat is None else m.settled_wingbeat, f"{m.final_attitude_deg:.5g}",
                        f"{m.final_position_m:.5g}", m.saturated_wingbeats, "; ".join(o.violations),
                        *(f"{o.parameters[u.field]:.6g}" for u in spec.parameters)])
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {out / 'samples.csv'}")
    return 0


__all__ = ["run_robustness_cli"]
