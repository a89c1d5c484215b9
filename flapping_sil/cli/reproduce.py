"""``flapping-sil reproduce``: every scenario of Kajak et al. 2019 §4 (and §3.6) with
repeats, the c_corr sweep, reference bags, figures and docs/reproduction.md.

Numbers come from :mod:`flapping_sil.analysis.reproduce`; this module draws the figures,
writes the bags and assembles the report. The discussion text is written here by hand,
but every number in it — and every "higher"/"lower", "settles"/"still moving" — is filled
in from the runs, so the report says what this run of the model did.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flapping_sil.analysis import compare  # noqa: E402
from flapping_sil.analysis.reproduce import (  # noqa: E402
    ReproduceError, ScenarioResult, SweepPoint, VariantResult, run_scenario, sweep_dihedral_correction,
    with_dihedral_correction,
)
from flapping_sil.cli.claims_report import claims_sections  # noqa: E402
from flapping_sil.bags.export import (  # noqa: E402
    ALL_TOPICS, TOPIC_ACTUATOR_STATE, TOPIC_GROUND_TRUTH, TOPIC_SETPOINT, TOPIC_STATUS, export_run,
    run_custom_data,
)
from flapping_sil.engine.scenario import load_scenario  # noqa: E402
from flapping_sil.models.nimble import load_params  # noqa: E402
from flapping_sil.engine.setpoints import MODE_OPEN_LOOP  # noqa: E402
from flapping_sil.paths import config_dir  # noqa: E402

#: Kajak et al. 2019 §4.3-4.6 and §3.6, in the paper's order (file stems in config/scenarios).
SCENARIO_ORDER = ("step_15", "step_30_nominal", "step_45", "step_60", "configurations_30", "gains_kp_30",
                  "gains_kd_30", "fast_forward_70", "open_loop_pitch", "open_loop_climb", "open_loop_flip")
#: What compare needs (flight state, set point, θ_ref, actuators), at 128 Hz: small bags.
REFERENCE_TOPICS = (TOPIC_GROUND_TRUTH, TOPIC_SETPOINT, TOPIC_STATUS, TOPIC_ACTUATOR_STATE)
REFERENCE_EVERY = 4
C_CORR_VALUES = (-0.175, -0.1, 0.0, 0.094, 0.175)
#: c_corr values the open-loop manoeuvres are also flown with (Table 2's, zero, its opposite).
OPEN_LOOP_C_CORR = (0.175, 0.0, -0.175)
SWEEP_SCENARIO = "step_30_nominal"
FIGURE_DPI = 90

#: (scenario, variant) -> key of the paper's row in flapping_sil/analysis/published_table3.yaml.
PUBLISHED = {
    ("step_30_nominal", "nominal"): "nominal", ("step_15", "nominal"): "step_15",
    ("step_45", "nominal"): "step_45", ("step_60", "nominal"): "step_60",
    ("configurations_30", "balanced"): "nominal", ("configurations_30", "front_heavy"): "front_heavy",
    ("configurations_30", "bottom_heavy"): "bottom_heavy", ("gains_kp_30", "kp_nominal"): "nominal",
    ("gains_kp_30", "kp_lower"): "lower_kp", ("gains_kp_30", "kp_higher"): "higher_kp",
    ("gains_kd_30", "kd_nominal"): "nominal", ("gains_kd_30", "kd_lower"): "lower_kd",
    ("gains_kd_30", "kd_even_lower"): "even_lower_kd",
    ("open_loop_pitch", "nominal"): "pitch_manoeuvre", ("open_loop_climb", "nominal"): "vertical_climb",
    ("open_loop_flip", "nominal"): "pitch_flip",
}

#: What the paper reports for each scenario (its §, in our words).
PAPER = {
    "step_15": "§4.3: forward pitch step of 15° from hover, balanced robot, nominal gains, ≥ 5 repeats "
               "aligned where θ_ref reaches 10°; Table 3 row *Step 15°*.",
    "step_30_nominal": "§4.3: the nominal experiment, a 30° forward pitch step from hover; Table 3 row *Nominal*.",
    "step_45": "§4.3: 45° step; Table 3 row *Step 45°*.",
    "step_60": "§4.3: 60° step; Table 3 row *Step 60°*.",
    "configurations_30": "§4.4: the 30° step with the battery moved forward (CoM ≈ 4.8 mm towards the nose) "
                         "and down (≈ 6 mm); Table 3 rows *Front heavy*, *Bottom heavy*.",
    "gains_kp_30": "§4.5: the 30° step with lower and higher K_P, K_D fixed; Table 3 rows *Lower/Higher P "
                   "gain*. The paper does not print the gains; ours are 0.5× and 1.5× K_P.",
    "gains_kd_30": "§4.5: the 30° step with lower and even lower K_D, K_P fixed; Table 3 rows *Lower D gain*, "
                   "*Even lower D gain*. The paper does not print the gains; ours are 0.6× and 0.3× K_D.",
    "fast_forward_70": "§4.6: fast forward flight, 70° set point at full throttle (22 Hz), K_D = 0.0654 s and "
                       "2.5× (0.1635 s). Not in Table 3.",
    "open_loop_pitch": "§3.6: open-loop hover → forward → hover on dihedral commands, OL parameter set; the paper "
                       "compares model state derivatives with filtered measurements for the recorded pilot inputs.",
    "open_loop_climb": "§3.6: open-loop vertical climb on a flapping-frequency step, OL parameter set.",
    "open_loop_flip": "§3.6: 360° pitch flip — climb, maximum dihedral step, free rotation at neutral dihedral "
                      "and minimum frequency, recapture by the attitude loop at ≈ 270° of integrated pitch rate.",
}

CLOSED_LOOP_COLUMNS = (("theta_peak_deg", "peak θ [°]", 1), ("t_peak_s", "t(peak) [s]", 2),
                       ("overshoot_pct", "overshoot [%]", 0), ("theta_end_deg", "θ end of hold [°]", 1),
                       ("settling_time_s", "within ±2° of end value from [s]", 2), ("end_rate_deg_s", "|q| last 0.25 s [°/s]", 1),
                       ("u_end", "u end [m/s]", 2), ("z_change_m", "Δz hold [m]", 2),
                       ("saturated_pct", "cmd saturated [%]", 1))
OPEN_LOOP_COLUMNS = (("theta_max_deg", "max θ [°]", 0), ("theta_min_deg", "min θ [°]", 0),
                     ("theta_final_deg", "final θ [°]", 0), ("u_max", "max u [m/s]", 2),
                     ("z_final_m", "final Δz [m]", 2), ("x_final_m", "final Δx [m]", 2))
FLIP_COLUMNS = (("t_recapture_s", "recapture at [s]", 2), ("gyro_pitch_recapture_deg", "∫q at recapture [°]", 1),
                ("theta_recapture_deg", "θ at recapture [°]", 1), ("theta_final_deg", "final θ [°]", 1),
                ("theta_max_deg", "max θ [°]", 1), ("z_final_m", "final Δz [m]", 2))


def scenario_paths(names: Sequence[str] | None) -> list[Path]:
    """Scenario files by name (stem in config/scenarios) or path; default the paper's, in its
    order (hover_hold is the claims' own: no step to align or score a controller on)."""
    folder = config_dir() / "scenarios"
    if not names:
        return [folder / f"{n}.yaml" for n in SCENARIO_ORDER]
    paths = []
    for name in names:
        path = Path(name)
        if not path.suffix:
            path = folder / f"{name}.yaml"
        if not path.is_file():
            known = ", ".join(p.stem for p in sorted(folder.glob("*.yaml")))
            raise ReproduceError(f"no scenario {name!r} ({path} does not exist); known: {known}")
        paths.append(path)
    return paths


def reproduce(out_bags: Path, report: Path, repeats: int | None = None, scenarios: Sequence[str] | None = None,
              out: Path | None = Path("out/reproduce"), figures: Path | None = None,
              c_corr: Sequence[float] = C_CORR_VALUES, log=sys.stdout) -> dict[str, Any]:
    """Run everything, write bags, figures and the report; returns the summary (also JSON in ``out``)."""
    wall0 = time.perf_counter()
    figures = Path(figures) if figures is not None else report.parent / "figures" / "reproduction"
    figures.mkdir(parents=True, exist_ok=True)
    out_bags.mkdir(parents=True, exist_ok=True)
    scenario_list = [load_scenario(p) for p in scenario_paths(scenarios)]
    done: list[ScenarioResult] = []
    bag_rows: list[dict[str, Any]] = []
    for sc in scenario_list:
        t0 = time.perf_counter()
        result = run_scenario(sc, repeats)
        _plot_scenario(result, figures / f"{sc.name}.png")
        bag_rows += _write_bags(result, out_bags, out)
        done.append(result)
        print(f"{sc.name}: {len(result.runs)} runs, {time.perf_counter() - t0:.1f} s", file=log)
    sweep: list[SweepPoint] = []
    sweep_sc = next((s for s in scenario_list if s.name == SWEEP_SCENARIO), None)
    if sweep_sc is not None and c_corr:
        sweep = sweep_dihedral_correction(sweep_sc, list(c_corr), repeats)
        _plot_sweep(sweep, figures / "c_corr_sweep.png")
    open_loop_c = {r.scenario.name: [(c, run_scenario(with_dihedral_correction(r.scenario, c), repeats).variants[0])
                                     for c in OPEN_LOOP_C_CORR]
                   for r in done if c_corr and not all(v.closed_loop for v in r.variants)}
    check = _compare_reference(done, out_bags, out)
    claims_lines: list[str] = []
    if scenarios is None:    # the claims need every scenario
        claims_lines, claims_summary = claims_sections(figures, os.path.relpath(figures, report.parent), repeats)
    wall = time.perf_counter() - wall0
    total_bytes = sum(f.stat().st_size for f in out_bags.rglob("*") if f.is_file())
    summary = _summary(done, sweep, bag_rows, check, wall, total_bytes)
    if claims_lines:
        summary["claims"] = claims_summary
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(_report(done, sweep, open_loop_c, bag_rows, check, wall, total_bytes, report, figures,
                              out_bags, claims_lines))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_json_default) + "\n")
    print(f"reproduce: {sum(len(r.runs) for r in done)} runs + {len(sweep)} c_corr values in {wall:.1f} s; "
          f"report {report}, reference bags {out_bags}/ ({total_bytes / 1e6:.2f} MB), figures {figures}/", file=log)
    return summary


# ------------------------------------------------------------------------ bags
def _write_bags(result: ScenarioResult, out_bags: Path, out: Path | None) -> list[dict[str, Any]]:
    """Repeat 0 of every variant as a small reference bag; every run as a full bag in ``out``."""
    rows = []
    for vr in result.variants:
        for n, i in enumerate(vr.run_indices):
            run = result.runs[i]
            custom = run_custom_data(run, {"graph_run": vr.graph_runs[n],
                                           "scenario_file": _portable(result.scenario.source)})
            if out is not None:
                path = out / "runs" / result.scenario.name / f"{vr.variant}_r{run.metadata['repeat']}"
                _replace_bag(path)
                export_run(result.results, i, path, attitude_source=run.autopilot.attitude_source,
                           topics=ALL_TOPICS, compression="zstd", custom_data=custom)
            if n == 0:
                path = out_bags / result.scenario.name / vr.variant
                _replace_bag(path)
                custom = {**custom, "reference_rate_hz": json.dumps(result.scenario.engine.control_rate_hz
                                                                    / REFERENCE_EVERY)}
                export_run(result.results, i, path, attitude_source=run.autopilot.attitude_source,
                           topics=REFERENCE_TOPICS, compression="zstd", custom_data=custom, every=REFERENCE_EVERY)
                rows.append({"scenario": result.scenario.name, "variant": vr.variant, "path": path,
                             "graph_run": vr.graph_runs[n], "repeat": run.metadata["repeat"],
                             "bytes": sum(f.stat().st_size for f in path.iterdir()),
                             "duration_s": result.scenario.duration_s})
    return rows


def _portable(source: str | Path) -> str:
    """A shipped scenario as ``config/scenarios/<name>.yaml`` (the bags are committed: no
    machine's absolute path in them); any other file as given."""
    path = Path(source).resolve()
    root = config_dir().resolve().parent
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(source)


def _replace_bag(path: Path) -> None:
    """Remove an earlier output bag at ``path`` (only a bag folder: never anything else)."""
    if not path.exists():
        return
    if not (path / "metadata.yaml").is_file():
        raise ReproduceError(f"{path} exists and is not a bag folder; move it away or choose another output folder")
    shutil.rmtree(path)


def _compare_reference(done: Sequence[ScenarioResult], out_bags: Path, out: Path | None) -> dict[str, Any] | None:
    """The user's command on our own data: the nominal reference bag against the other
    repeats' full-rate bags (flapping_sil.analysis.compare), as a check of the chain."""
    nominal = next((r for r in done if r.scenario.name == SWEEP_SCENARIO), None)
    if nominal is None or out is None:
        return None
    vr = nominal.variants[0]
    ref = out_bags / nominal.scenario.name / vr.variant
    others = [out / "runs" / nominal.scenario.name / f"{vr.variant}_r{nominal.runs[i].metadata['repeat']}"
              for i in vr.run_indices[1:]]
    result = compare.compare_bags([ref], others, name="repeats 1.. vs reference bag", published="nominal")
    return {"reference": ref, "simulated": others, "rate_hz": result.rate_hz, "window": result.window,
            "scores": {k: (None if v is None else {"corr": v.corr, "nrmse": v.nrmse}) for k, v in result.scores.items()}}


# --------------------------------------------------------------------- figures
_PANELS_CL = (("theta", "θ [°]", True), ("q", "q [°/s]", True), ("u", "u [m/s]", False), ("w", "w [m/s]", False),
              ("y_dihedral_effective", "γ (effective) [°]", True))
_PANELS_OL = (("theta", "θ [°]", True), ("q", "q [°/s]", True), ("u", "u [m/s]", False), ("w", "w [m/s]", False),
              ("z", "z [m]", False), ("dihedral", "γ servo [°]", True))


def _plot_scenario(result: ScenarioResult, path: Path) -> Path:
    closed = all(v.closed_loop for v in result.variants)
    panels = _PANELS_CL if closed else _PANELS_OL
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(6.4, 1.3 * len(panels) + 0.8),
                             constrained_layout=True)
    for k, vr in enumerate(result.variants):
        colour = f"C{k}"
        t = vr.aligned.time
        for ax, (name, label, angle) in zip(axes, panels):
            scale = 180.0 / math.pi if angle else 1.0
            mean, std = vr.aligned.mean_std(name)
            ax.plot(t, scale * mean, color=colour, lw=1.0, label=vr.variant if name == "theta" else None)
            ax.fill_between(t, scale * (mean - std), scale * (mean + std), color=colour, alpha=0.25, lw=0)
            if name == "theta" and closed:
                ref, _ = vr.aligned.mean_std("theta_ref")
                ax.plot(t, scale * ref, color=colour, lw=0.8, ls="--")
            ax.set_ylabel(label, fontsize=8)
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel(f"time from {'θ_ref = 10°' if closed else 'the first pilot command'} [s]", fontsize=8)
    n = len(result.variants[0].run_indices)
    fig.suptitle(f"{result.scenario.name}: mean ± std of {n} repeats" + (" (dashed: θ_ref)" if closed else ""),
                 fontsize=9)
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


def _plot_sweep(points: Sequence[SweepPoint], path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.4, 5.2), constrained_layout=True)
    for k, p in enumerate(points):
        a = p.variant.aligned
        for ax, (name, scale) in zip(axes, (("theta", 180 / math.pi), ("u", 1.0), ("y_dihedral_effective", 180 / math.pi))):
            mean, std = a.mean_std(name)
            ax.plot(a.time, scale * mean, color=f"C{k}", lw=1.0, label=f"c_corr = {p.c_corr:+g}" if name == "theta" else None)
            ax.fill_between(a.time, scale * (mean - std), scale * (mean + std), color=f"C{k}", alpha=0.25, lw=0)
    ref, _ = points[0].variant.aligned.mean_std("theta_ref")
    axes[0].plot(points[0].variant.aligned.time, np.degrees(ref), color="k", lw=0.8, ls="--", label="θ_ref")
    for ax, label in zip(axes, ("θ [°]", "u [m/s]", "γ effective [°]")):
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, ncols=3)
    axes[-1].set_xlabel("time from θ_ref = 10° [s]", fontsize=8)
    fig.suptitle(f"{points[0].variant.scenario}: c_corr sweep (Eq. 17), same seeds for every value", fontsize=9)
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- report
def _f(value: float, digits: int) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pm(stat, digits: int) -> str:
    if not math.isfinite(stat.mean):
        return "–"
    return f"{stat.mean:.{digits}f} ± {stat.std:.{digits}f}"


def _table(variants: Sequence[VariantResult], columns) -> list[str]:
    cols = [c for c in columns if all(c[0] in v.metrics for v in variants)]
    lines = ["| variant | " + " | ".join(c[1] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for v in variants:
        lines.append(f"| {v.variant} | " + " | ".join(_pm(v.metrics[c[0]], c[2]) for c in cols) + " |")
    return lines


def _agreement_table(result: ScenarioResult) -> list[str]:
    lines = ["| variant | corr u | corr w | corr q | corr θ | NRMSE u | NRMSE w | NRMSE q | NRMSE θ | paper (Table 3 / §3.6 row, sim vs flight) |",
             "|---" * 10 + "|"]
    for v in result.variants:
        r = v.repeatability
        key = PUBLISHED.get((result.scenario.name, v.variant))
        paper = "–"
        if key:
            open_loop = not v.closed_loop
            row = compare.published_row(key, open_loop)
            names = ("du_dt", "dw_dt", "dq_dt", "gamma", "f") if open_loop else ("u", "w", "q", "theta")
            labels = compare.LABELS
            paper = (f"{row.label}: corr " + ", ".join(f"{labels[s]} {_f(row.corr[s], 2) if row.corr[s] is not None else '–'}"
                                                       for s in names)
                     + "; NRMSE " + ", ".join(f"{labels[s]} {_f(row.nrmse[s], 3) if row.nrmse[s] is not None else '–'}"
                                              for s in names))
        cells = [_f(r[s]["corr"], 3) for s in ("u", "w", "q", "theta")] + [_f(r[s]["nrmse"], 3) for s in ("u", "w", "q", "theta")]
        lines.append(f"| {v.variant} | " + " | ".join(cells) + f" | {paper} |")
    return lines


def _m(v: VariantResult, key: str) -> float:
    return v.metrics[key].mean


def _above_below(value: float, target: float, band: float = 2.0) -> str:
    if value > target + band:
        return f"{value - target:.1f}° above"
    if value < target - band:
        return f"{target - value:.1f}° below"
    return "within 2° of"


def _still(v: VariantResult) -> str:
    rate = _m(v, "end_rate_deg_s")
    return (f"steady (mean |q| {rate:.1f}°/s over the last 0.25 s)" if rate < 2.0
            else f"still moving (mean |q| {rate:.1f}°/s over the last 0.25 s)")


def _target_deg(result: ScenarioResult, v: VariantResult) -> float:
    sp = np.asarray(result.runs[v.run_indices[0]].setpoints["pitch_sp"])
    return math.degrees(float(sp[np.flatnonzero(np.diff(sp) != 0)[0] + 1]))


def _order_word(a: float, b: float, more: str, less: str, tol: float = 0.5) -> str:
    return more if a > b + tol else (less if a < b - tol else "about the same")


def _discussion(result: ScenarioResult) -> list[str]:
    name = result.scenario.name
    vs = {v.variant: v for v in result.variants}
    if all(v.closed_loop for v in result.variants):
        lines = []
        for v in result.variants:
            target = _target_deg(result, v)
            rising = _m(v, "theta_peak_deg") - _m(v, "theta_end_deg") < 0.5 and _m(v, "end_rate_deg_s") >= 2.0
            peak = (f"θ is still rising when the hold ends, at {_m(v, 'theta_peak_deg'):.1f}° "
                    f"({_m(v, 'overshoot_pct'):.0f} % beyond the {target:.0f}° step)" if rising else
                    f"θ peaks at {_m(v, 'theta_peak_deg'):.1f}° ({_m(v, 'overshoot_pct'):.0f} % overshoot of the "
                    f"{target:.0f}° step) {_m(v, 't_peak_s'):.2f} s after θ_ref passes 10°")
            lines.append(
                f"- **{v.variant}**: {peak}, and ends the "
                f"{_m(v, 'hold_s'):.1f} s hold {_above_below(_m(v, 'theta_end_deg'), target)} the set point, "
                f"{_still(v)}, at u = {_m(v, 'u_end'):.2f} m/s; the dihedral command is saturated "
                f"{_m(v, 'saturated_pct'):.1f} % of the hold.")
        if name == "gains_kp_30" and {"kp_lower", "kp_higher"} <= set(vs):
            lo, hi = vs["kp_lower"], vs["kp_higher"]
            lines.append(f"- Lower K_P gives a {_order_word(_m(lo, 'theta_peak_deg'), _m(hi, 'theta_peak_deg'), 'higher', 'lower')} "
                         f"peak than higher K_P ({_m(lo, 'theta_peak_deg'):.1f}° vs {_m(hi, 'theta_peak_deg'):.1f}°) and ends "
                         f"the hold at {_m(lo, 'theta_end_deg'):.1f}° vs {_m(hi, 'theta_end_deg'):.1f}°. Without an "
                         "integrator the servo dihedral a steady flight needs comes from the pitch error, "
                         "γ_servo = K_P (θ_sp − θ), so the same dihedral costs a pitch error ∝ 1/K_P (see the c_corr "
                         "sweep for what sets its sign).")
        if name == "gains_kd_30" and {"kd_nominal", "kd_even_lower"} <= set(vs):
            a, b = vs["kd_nominal"], vs["kd_even_lower"]
            lines.append(f"- Lowering K_D adds θ swings during the hold ({_m(a, 'swings'):.0f} → "
                         f"{_m(vs.get('kd_lower', a), 'swings'):.0f} → {_m(b, 'swings'):.0f} reversals of ≥ 1°) and "
                         f"raises the peak ({_m(a, 'theta_peak_deg'):.1f}° → {_m(b, 'theta_peak_deg'):.1f}°).")
        if name == "configurations_30" and {"balanced", "front_heavy", "bottom_heavy"} <= set(vs):
            b, f, d = vs["balanced"], vs["front_heavy"], vs["bottom_heavy"]
            lines.append(f"- Front heavy pitches {_order_word(_m(f, 'theta_end_deg'), _m(b, 'theta_end_deg'), 'further', 'less far')} "
                         f"forward than balanced ({_m(f, 'theta_end_deg'):.1f}° vs {_m(b, 'theta_end_deg'):.1f}° at the end of "
                         f"the hold), bottom heavy {_order_word(_m(d, 'theta_end_deg'), _m(b, 'theta_end_deg'), 'further', 'less far')} "
                         f"({_m(d, 'theta_end_deg'):.1f}°)."
                         + (" Bottom heavy lengthens l_z (CoP above CoM) and with it the pendulum moment −b_x f l_z u "
                            "that opposes forward speed, consistent with the smaller pitch."
                            if _m(d, 'theta_end_deg') < _m(b, 'theta_end_deg') - 0.5 else "")
                         + " The front-heavy robot hovers with the wings forward of neutral (docs/model.md §2) and "
                         "starts the step from there; which term makes it pitch further is not analysed here.")
        if name == "fast_forward_70" and {"kd_nominal", "kd_2p5x"} <= set(vs):
            a, b = vs["kd_nominal"], vs["kd_2p5x"]
            u_wing = result.runs[b.run_indices[0]].plant.record.wing_speed(22.0)
            ratio = max(_m(a, 'u_end'), _m(b, 'u_end')) / u_wing
            w_ratio = max(float(np.max(np.abs(result.results["w"][i]))) for i in a.run_indices + b.run_indices) / u_wing
            lines.append(f"- With 2.5× K_D the peak is {_order_word(_m(b, 'theta_peak_deg'), _m(a, 'theta_peak_deg'), 'higher', 'lower')} "
                         f"({_m(b, 'theta_peak_deg'):.1f}° vs {_m(a, 'theta_peak_deg'):.1f}°), the speed at the end of the "
                         f"hold {_order_word(_m(b, 'u_end'), _m(a, 'u_end'), 'higher', 'lower', 0.05)} ({_m(b, 'u_end'):.2f} vs "
                         f"{_m(a, 'u_end'):.2f} m/s), the command saturated {_m(b, 'saturated_pct'):.0f} % vs "
                         f"{_m(a, 'saturated_pct'):.0f} % of the hold and θ reverses {_m(b, 'swings'):.0f} vs "
                         f"{_m(a, 'swings'):.0f} times. At the end of the hold θ is {_m(a, 'theta_end_deg'):.1f}° with the "
                         f"nominal K_D, {_still(a)}, and {_m(b, 'theta_end_deg'):.1f}° with 2.5× K_D, {_still(b)}. "
                         f"u/U reaches {ratio:.1f} and w/U {w_ratio:.1f} (U = Φ f R = {u_wing:.2f} m/s at 22 Hz, §3.1); "
                         "the linear drag model was checked up to u/U ≈ 2"
                         + (", so these speeds are beyond it (see *Drag beyond the linear model*)." if max(ratio, w_ratio) > 2 else "."))
        return lines
    v = result.variants[0]
    if name == "open_loop_flip":
        return [f"- The free rotation ends on the pilot's switch at ∫q = {_m(v, 'gyro_pitch_recapture_deg'):.0f}° "
                f"(θ = {_m(v, 'theta_recapture_deg'):.0f}°), {_m(v, 't_recapture_s'):.2f} s after the first command; "
                f"the attitude loop then brings θ to {_m(v, 'theta_final_deg'):.0f}° at the end "
                f"(set point 360°, largest θ {_m(v, 'theta_max_deg'):.0f}°; an error of "
                f"{_m(v, 'theta_error_final_deg'):+.0f}°; the open-loop set keeps Table 2's c_corr = "
                f"{result.runs[v.run_indices[0]].plant.record.dihedral_correction:g} s/m, see the c_corr sweep), and the robot ends {abs(_m(v, 'z_final_m')):.1f} m "
                f"{'below' if _m(v, 'z_final_m') < 0 else 'above'} its start."]
    spread = max(v.metrics["theta_final_deg"].std, v.metrics["theta_max_deg"].std)
    tumbles = _m(v, "theta_max_deg") > 90 or _m(v, "theta_min_deg") < -90
    held = bool(np.any(result.results["mode"][v.run_indices[0]] == MODE_OPEN_LOOP))
    how = "With the commands held open loop" if held else "With the attitude loop holding θ_sp = 0"
    return [f"- {how} the robot {'tumbles' if tumbles else 'stays within ±90° of level'}: "
            f"θ reaches {_m(v, 'theta_max_deg'):.0f}° / {_m(v, 'theta_min_deg'):.0f}° (max / min), u up to "
            f"{_m(v, 'u_max'):.1f} m/s, final Δz {_m(v, 'z_final_m'):.1f} m; the repeats spread by "
            f"{spread:.0f}° (std of the final or largest θ)"
            + (", so tiny initial differences grow — the uncontrolled Nimble is unstable, consistent with the "
               "paper validating open loop only on short recorded manoeuvres with the pilot's recorded inputs, "
               "not on held commands." if spread > 5 else ".")]


def _sweep_section(points: Sequence[SweepPoint], figures_rel: str) -> list[str]:
    lines = ["## The c_corr sweep (Eq. 17) on the nominal 30° step", "",
             f"{points[0].variant.scenario}, {len(points[0].variant.run_indices)} repeats per value, the same seeds "
             "for every value (only c_corr differs). *Equilibrium* is the steady flight at the hover frequency "
             "that a PD loop without integrator can hold at θ_sp = 30° (servo dihedral = K_P (θ_sp − θ), q = 0), "
             "from the trim solver; its stability is the linearised closed loop there (with the command filter). "
             "*Level map* is the largest real part of the closed-loop eigenvalues over the level-flight trims at "
             "0-4 m/s (`flapping-sil stability-map`) at the same gains.", "",
             "| c_corr [s/m] | peak θ [°] | θ end of hold [°] | u end [m/s] | θ reversals | |q| end [°/s] | equilibrium θ [°] | V [m/s] | climb [m/s] | γ servo / effective [°] | max Re λ there [1/s] | least damped ζ, ω [rad/s] | level map max Re λ [1/s] |",
             "|---" * 13 + "|"]
    for p in points:
        m = p.variant.metrics
        e = p.equilibrium
        eq = ["–"] * 6 if e is None else [
            f"{math.degrees(e.trim.pitch):.1f}", f"{e.trim.speed:.2f}", f"{e.trim.climb_rate:+.2f}",
            f"{math.degrees(e.trim.dihedral):+.1f} / {math.degrees(e.trim.dihedral_effective):+.1f}",
            _f(e.max_real, 2), f"{_f(e.least_damping, 2)}, {_f(e.least_omega, 1)}"]
        lines.append(f"| {p.c_corr:+g} | {_pm(m['theta_peak_deg'], 1)} | {_pm(m['theta_end_deg'], 1)} | "
                     f"{_pm(m['u_end'], 2)} | {m['swings'].mean:.0f} | {m['end_rate_deg_s'].mean:.1f} | " + " | ".join(eq)
                     + f" | {_f(p.level_max_real, 2)} (trims at {p.level_speeds[0]:g}-{p.level_speeds[1]:g} m/s) |")
    lines += ["", f"![c_corr sweep]({figures_rel}/c_corr_sweep.png)", ""]
    by_c = {p.c_corr: p for p in points}
    ends = [(p.c_corr, p.variant.metrics["theta_end_deg"].mean) for p in points]
    monotone = all(b[1] >= a[1] - 0.5 for a, b in zip(ends, ends[1:]))
    lines.append(f"- The pitch held at the end of the step {'grows monotonically' if monotone else 'does not change monotonically'} "
                 f"with c_corr, from {ends[0][1]:.1f}° (c_corr = {ends[0][0]:+g}) to {ends[-1][1]:.1f}° "
                 f"(c_corr = {ends[-1][0]:+g}).")
    hits = [p for p in points if p.equilibrium is not None]
    if hits:
        lines.append("- Why the end pitch moves with c_corr: a PD loop has no integrator, so the servo dihedral "
                     "a steady forward flight needs must come from a pitch error, γ_servo = K_P (θ_sp − θ). With "
                     "c_corr = 0 the pendulum moment of forward speed needs the wings back (γ_servo > 0), so θ "
                     "stays below θ_sp; with c_corr > 0 the speed itself moves the wings back "
                     "(γ_eff = γ_servo + c_corr u), so less servo dihedral is needed, or even a forward one "
                     "(γ_servo < 0, i.e. θ > θ_sp); with c_corr < 0 the speed moves them forward and more is needed.")
        near = [p for p in hits if abs(math.degrees(p.equilibrium.trim.pitch) - p.variant.metrics["theta_end_deg"].mean) <= 2.0]
        far = [p for p in hits if p not in near]
        if near:
            lines.append("- At the end of the 2 s hold the simulated pitch is within 2° of that equilibrium for c_corr = "
                         + ", ".join(f"{p.c_corr:+g}" for p in near) + ".")
        for p in far:
            lines.append(f"- c_corr = {p.c_corr:+g}: not there yet at the end of the hold — θ = "
                         f"{p.variant.metrics['theta_end_deg'].mean:.1f}° at u = {p.variant.metrics['u_end'].mean:.2f} m/s "
                         f"against the equilibrium's {math.degrees(p.equilibrium.trim.pitch):.1f}° at "
                         f"{p.equilibrium.trim.speed:.2f} m/s; a longer hold would keep accelerating the robot "
                         "towards it, beyond the speeds of the paper's flights.")
    stable = [p for p in hits if math.isfinite(p.equilibrium.max_real) and p.equilibrium.max_real < 0]
    level_ok = all(math.isfinite(p.level_max_real) and p.level_max_real < 0 for p in points)
    lines.append(f"- Linearised, the closed loop is {'stable' if len(stable) == len(hits) else 'not stable'} at "
                 f"{'every' if len(stable) == len(hits) else 'some'} equilibrium found, and the level-flight map "
                 f"{'is stable at every speed with a trim for every c_corr' if level_ok else 'has unstable speeds for some c_corr'}: "
                 "so none of these outcomes is an instability of the small-perturbation loop; c_corr moves where "
                 "the loop settles, and how far from θ_sp that is.")
    osc = [p for p in points if p.variant.metrics["swings"].mean >= 4]
    if osc:
        lines.append("- Oscillation: " + ", ".join(
            f"c_corr = {p.c_corr:+g} reverses θ {p.variant.metrics['swings'].mean:.0f} times during the hold"
            + (f" (least damped mode at its equilibrium ζ = {p.equilibrium.least_damping:.2f})" if p.equilibrium else "")
            for p in osc) + "; the others reverse ≤ 3 times.")
    shipped = load_params(config_dir() / "nimble" / "closed_loop.yaml").dihedral_correction
    if {0.175, 0.0, shipped} <= set(by_c):
        a, b, c = (by_c[k].variant.metrics for k in (0.175, 0.0, shipped))
        lines.append(f"- What this means for the reproduction: with Table 2's c_corr = +0.175 s/m read with our signs the "
                     f"nominal step reaches {a['theta_peak_deg'].mean:.1f}° and ends at {a['theta_end_deg'].mean:.1f}°, "
                     f"{a['u_end'].mean:.2f} m/s; with c_corr = 0 it ends near {b['theta_end_deg'].mean:.1f}° at "
                     f"{b['u_end'].mean:.2f} m/s; with the shipped c_corr = {shipped:+g} s/m, identified against the "
                     f"paper's claims (*Calibrating c_corr*), it ends at {c['theta_end_deg'].mean:.1f}° for the 30° set "
                     "point. The published flight data would test that identification directly (`flapping-sil compare`, "
                     "docs/comparison.md).")
    return lines


def _report(done: Sequence[ScenarioResult], sweep: Sequence[SweepPoint],
            open_loop_c: Mapping[str, Sequence[tuple[float, VariantResult]]], bag_rows, check, wall: float,
            total_bytes: int, report: Path, figures: Path, out_bags: Path, claims_lines: Sequence[str] = ()) -> str:
    rel = os.path.relpath(figures, report.parent)
    bags_rel = os.path.relpath(out_bags, report.parent)
    n_runs = sum(len(r.runs) for r in done)
    counts = sorted({len(v.run_indices) for r in done for v in r.variants})
    rep0 = done[0].scenario.repeats
    L = ["# Reproducing Kajak et al. 2019 with flapping_sil", "",
         "<!-- Generated by `flapping-sil reproduce`; edit flapping_sil/cli/reproduce.py, not this file. -->", "",
         f"Generated by `flapping-sil reproduce` ({n_runs} batch runs — {', '.join(map(str, counts))} repeats per "
         f"variant{' — plus the c_corr sweep' if sweep else ''}, in {wall:.0f} s on this machine including numba "
         "compilation and bag writing). Paper: Kajak, Karásek, Chu, de Croon, *A minimal longitudinal dynamic model of a tailless "
         "flapping wing robot for control design*, Bioinspir. Biomim. 14 (2019) 046008.", "",
         "## What can and cannot be compared", "",
         "- The paper's Table 3 scores its *simulation against its flights* (Pearson correlation and "
         "range-normalised RMSE of u, w, q, θ). The flight recordings (DataverseNL 10411/YPGWY3) are not reachable "
         "from this machine, so **no number here is a model-vs-flight score**, and nothing here says whether "
         "this model reproduces the flights. With the data, `flapping-sil compare` (docs/comparison.md) computes "
         "Table 3's metrics.",
         "- What is reported instead: for every scenario of §4.3-4.6 and §3.6, what this model does (mean ± std "
         "over seeded repeats, trials aligned as in the paper), and how much the repeats agree, in the paper's "
         "metrics (each repeat against the mean of the others). The paper's row is shown next to it for scale "
         "only: the two measure different things (ours: simulated repeat spread; theirs: model error).",
         f"- Repeat variation (per scenario file, `repeats:`; e.g. {done[0].scenario.name}: initial pitch σ = "
         f"{rep0.initial_pitch_std_deg}°, pitch rate σ = {rep0.initial_rate_std_deg_s}°/s, u and w σ = "
         f"{rep0.initial_speed_std} m/s, pilot timing σ = {rep0.setpoint_delay_std_s} s, plus the IMU and "
         "motion-capture noise of each run's seed). It is far smaller than a real flight's (no gusts, no battery "
         "sag, no pilot). " + _spread_sentence(done),
         "- Our choices where the paper gives no number: hold durations (1 s hover — 3 s before the "
         "configurations' step —, 2 s at the set point — 12 s at 70° —, then back to 0°), the lower/higher gains (0.5×/1.5× K_P, 0.6×/0.3× K_D), the open-loop command "
         "amplitudes and timing. The autopilot flies on the motion-capture attitude and the gyro rate, at 512 Hz, "
         "with the integer command filter (config/autopilot/paparazzi_nimble.yaml).",
         f"- All closed-loop results use the shipped parameter set: Table 2's CL column with c_corr = "
         f"{done[0].runs[0].plant.record.dihedral_correction:g} s/m, identified against the paper's claims "
         "(u forward, γ > 0 wings back; Table 2 prints 0.175)" + (", see *Calibrating c_corr*; the c_corr sweep "
                                                               "below shows why it matters more than anything "
                                                               "else here." if sweep else "."), "",
         *claims_lines,
         "## Summary", "",
         "| scenario | variant | peak θ [°] | θ end of hold [°] | u end [m/s] | overshoot [%] |", "|---|---|---|---|---|---|"]
    for r in done:
        for v in r.variants:
            if v.closed_loop:
                L.append(f"| {r.scenario.name} | {v.variant} | {_pm(v.metrics['theta_peak_deg'], 1)} | "
                         f"{_pm(v.metrics['theta_end_deg'], 1)} | {_pm(v.metrics['u_end'], 2)} | "
                         f"{_pm(v.metrics['overshoot_pct'], 0)} |")
    L.append("")
    for r in done:
        closed = all(v.closed_loop for v in r.variants)
        L += [f"## {r.scenario.name}", "", f"*{r.scenario.description}* — `{_rel_source(r.scenario.source)}`", "",
              f"**Paper.** {PAPER.get(r.scenario.name, 'not one of the paper scenarios.')}", "",
              f"**This model**, {len(r.variants[0].run_indices)} repeats per variant, t = 0 "
              f"{r.variants[0].alignment}:", ""]
        cols = CLOSED_LOOP_COLUMNS if closed else (FLIP_COLUMNS if r.scenario.name == "open_loop_flip" else OPEN_LOOP_COLUMNS)
        L += _table(r.variants, cols) + [""]
        L += ["Repeat-to-repeat agreement (each repeat against the mean of the others; the paper's row is "
              "simulation vs flight, shown for scale):", ""] + _agreement_table(r) + [""]
        L += [f"![{r.scenario.name}]({rel}/{r.scenario.name}.png)", ""] + _discussion(r) + [""]
    if sweep:
        L += _sweep_section(sweep, rel) + [""]
    L += ["## The printed equations' signs", "",
          "As printed, Eq. (12)-(14) are not consistent with one right-handed frame: Eq. (14) contains "
          "+b_x f l_z² θ̇, i.e. *negative* pitch damping, impossible for drag acting at a point offset from the CoM. "
          "This project does not transcribe them: the model is derived once as r_CoP × F in the REP-103 FLU body "
          "frame (docs/model.md §2-7), and its tests check what the paper says in words — drag damps pitch rate, "
          "forward speed with the CoP above the CoM pitches the robot back (pendulum effect), wings back pitch it "
          "forward and make it fly forward, hover trim at T = m g. Eq. (12)-(13) match the consistent equations in "
          "an aerospace (z down, nose-up positive) frame; Eq. (14) mixes that frame with the forward-positive "
          "moment of the paper's plots. The sign of c_corr in Eq. 17 is the one place where the paper's "
          "convention cannot be recovered from the text, and the sweep above shows it decides the closed-loop "
          "behaviour.", "",
          "## Open-loop manoeuvres", ""]
    ol = [r for r in done if not all(v.closed_loop for v in r.variants)]
    if ol:
        L += ["The paper validates open loop (§3.6) by feeding the *recorded* pilot inputs of short manoeuvres to "
              "the model and comparing state derivatives (du/dt, dw/dt, dq/dt) and actuator states with filtered "
              "measurements. Without the recordings, our scenarios hold invented commands "
              "(config/scenarios/open_loop_*.yaml), so what they show is the model's open-loop character, not a "
              "validation:", ""]
        for r in ol:
            L += [f"- {r.scenario.name}: " + " ".join(line[2:] for line in _discussion(r))]
        L.append("")
        if open_loop_c:
            L += ["The same manoeuvres with other readings of c_corr (same seeds; OL parameter set otherwise):", "",
                  "| scenario | c_corr [s/m] | max θ [°] | min θ [°] | final θ [°] | max u [m/s] | final Δz [m] |",
                  "|---|---|---|---|---|---|---|"]
            for name, rows in open_loop_c.items():
                for c, v in rows:
                    m = v.metrics
                    L.append(f"| {name} | {c:+g} | {_pm(m['theta_max_deg'], 0)} | {_pm(m['theta_min_deg'], 0)} | "
                             f"{_pm(m['theta_final_deg'], 0)} | {_pm(m['u_max'], 2)} | {_pm(m['z_final_m'], 2)} |")
            L += ["", _open_loop_c_sentence(open_loop_c), ""]
    L += ["## Reference bags", "",
          f"`{bags_rel}/<scenario>/<variant>/`: repeat 0 of every variant (the run `flapping-sil run <scenario> "
          f"--run <graph run>` flies through the node graph), exported from the batch engine with the SIL's "
          f"topics and types ({', '.join(REFERENCE_TOPICS)}), every {REFERENCE_EVERY}th control tick "
          f"(128 Hz), zstd-compressed. Scenario, variant, repeat, seed and all parameters are in each "
          f"metadata.yaml `custom_data`. Total size: **{total_bytes / 1e6:.2f} MB** (measured). Every run's "
          "full-rate bag (all seven SIL topics at 512 Hz) is written to `out/reproduce/runs/` and not committed.", "",
          "| bag | graph run | duration [s] | size [kB] |", "|---|---|---|---|"]
    for row in bag_rows:
        L.append(f"| `{os.path.relpath(row['path'], report.parent)}` | {row['graph_run']} | {row['duration_s']:g} | "
                 f"{row['bytes'] / 1e3:.0f} |")
    L.append("")
    if check is not None:
        s = check["scores"]
        L += [f"Check of the chain bag export → `flapping-sil compare`: the nominal reference bag against the "
              f"other {len(check['simulated'])} repeats' full-rate bags, at {check['rate_hz']:g} Hz over "
              f"{check['window'][0]:.2f}…{check['window'][1]:.2f} s: corr u/w/q/θ = "
              + "/".join(_f(s[k]['corr'], 3) if s.get(k) else "–" for k in ("u", "w", "q", "theta"))
              + ", NRMSE = " + "/".join(_f(s[k]['nrmse'], 3) if s.get(k) else "–" for k in ("u", "w", "q", "theta"))
              + ".", ""]
    L += ["## Comparing your controller against the reference", "",
          "One command flies your controller (same topic contract, docs/controller-interface.md) through the "
          "node graph on every closed-loop reference run and scores each recording against its reference bag "
          "(Table 3's metrics; `out/mine/score.md`, and per run `metrics.md`, `metrics.csv`, `compare.png`):",
          "", "```",
          ".venv/bin/flapping-sil score --controller my_package.my_controller_node --out out/mine "
          "[--scenarios step_30_nominal ...]", "```", "",
          "Without `--controller` it flies the stock autopilot, which scores corr 1.00 and NRMSE < 0.001 "
          "(the graph equals the batch engine that wrote the references). By hand, for one run:", "", "```",
          ".venv/bin/flapping-sil run config/scenarios/step_30_nominal.yaml --run 0 \\",
          "    --controller my_package.my_controller_node --bag out/mine/step_30",
          f".venv/bin/flapping-sil compare --measured {out_bags}/step_30_nominal/nominal \\",
          "    --simulated out/mine/step_30 --out out/mine/compare --name \"my controller\"", "```", "",
          "`--measured` is the group the NRMSE is normalised by (here the reference plays that role); give several "
          "`--simulated` bags for repeats. Open-loop scenarios: add `--open-loop`. Regenerate everything here with "
          "`.venv/bin/flapping-sil reproduce` (`--scenarios step_30_nominal --repeats 5` for one).", ""]
    return "\n".join(L)


def _open_loop_c_sentence(open_loop_c: Mapping[str, Sequence[tuple[float, VariantResult]]]) -> str:
    """Which reading keeps each manoeuvre within a quarter turn of level (|θ| < 90° throughout)."""
    parts = []
    for name, rows in open_loop_c.items():
        calm = [c for c, v in rows if v.metrics["theta_max_deg"].mean < 90 and v.metrics["theta_min_deg"].mean > -90]
        if name == "open_loop_flip":
            final = {c: v.metrics["theta_final_deg"].mean for c, v in rows}
            best = min(final, key=lambda c: abs(final[c] - 360.0))
            parts.append(f"{name} ends closest to upright (360°) with c_corr = {best:+g} ({final[best]:.0f}°)")
        else:
            parts.append(f"{name} stays within ±90° of level only for c_corr = " + ", ".join(f"{c:+g}" for c in calm)
                         if calm else f"{name} leaves ±90° of level for every c_corr tried")
    return ("Held commands are not the paper's test, but the pattern matters for the sign question: "
            + "; ".join(parts) + ".")


def _spread_sentence(done: Sequence[ScenarioResult]) -> str:
    def worst(closed: bool) -> tuple[float, float] | None:
        rep = [v.repeatability[s] for r in done for v in r.variants if v.closed_loop == closed for s in v.repeatability]
        corr = [x["corr"] for x in rep if math.isfinite(x["corr"])]
        err = [x["nrmse"] for x in rep if math.isfinite(x["nrmse"])]
        return (min(corr), max(err)) if corr and err else None
    parts = []
    cl, ol = worst(True), worst(False)
    if cl:
        parts.append(f"In closed loop the aligned repeats agree to corr ≥ {cl[0]:.4f} and NRMSE ≤ {cl[1]:.3f} "
                     "(every variant, u, w, q, θ): the loop removes what the variation starts.")
    if ol:
        parts.append(f"In open loop they agree only to corr ≥ {ol[0]:.2f}, NRMSE ≤ {ol[1]:.2f}: the uncontrolled "
                     "robot amplifies small differences.")
    return " ".join(parts)


def _rel_source(source: str) -> str:
    path = Path(source).resolve()
    try:
        return str(path.relative_to(config_dir().parent))
    except ValueError:
        return str(path)


def _summary(done, sweep, bag_rows, check, wall, total_bytes) -> dict[str, Any]:
    def stats(v: VariantResult) -> dict[str, Any]:
        return {"closed_loop": v.closed_loop, "graph_runs": list(v.graph_runs),
                "metrics": {k: {"mean": s.mean, "std": s.std, "values": list(s.values)} for k, s in v.metrics.items()},
                "repeatability": v.repeatability}
    return {"wall_s": wall, "reference_bags_bytes": total_bytes,
            "scenarios": {r.scenario.name: {v.variant: stats(v) for v in r.variants} for r in done},
            "c_corr_sweep": [{"c_corr": p.c_corr, **stats(p.variant),
                              "equilibrium": None if p.equilibrium is None else {
                                  "pitch_deg": math.degrees(p.equilibrium.trim.pitch), "speed": p.equilibrium.trim.speed,
                                  "climb_rate": p.equilibrium.trim.climb_rate, "max_real": p.equilibrium.max_real},
                              "level_max_real": p.level_max_real} for p in sweep],
            "reference_bags": bag_rows, "compare_check": check}


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
