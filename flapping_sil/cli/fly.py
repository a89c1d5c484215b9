"""Fly a scenario in the batch engine and report it (figure, metrics, raw results)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from flapping_sil.analysis import figures, response
from flapping_sil.analysis.stability import stability_map
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.distributed import Mapper, simulate_chunked
from flapping_sil.engine.results import Results
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.models import nimble
from flapping_sil.paths import config_dir

REPORTED = ("theta", "theta_ref", "q", "u", "w", "dihedral", "y_dihedral_effective", "freq_left")


def fly_scenario(path: Path, out: Path | None, repeats: int | None = None, seed: int | None = None,
                 bags: Path | None = None, mapper: Mapper | None = None) -> dict:
    """Fly every run of a scenario; ``bags``: also write each run as a bag on the SIL's
    topics (``<bags>/<variant>_r<repeat>/``), to score with ``flapping-sil compare``;
    ``mapper``: fly chunks of the runs through it (a Dask cluster; the same results)."""
    scenario = load_scenario(path)
    out = Path("out") / scenario.name if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    runs = build_runs(scenario, repeats=repeats, seed=seed)
    targets = [] if bags is None else [bags / f"{r.metadata['variant']}_r{r.metadata['repeat']}" for r in runs]
    taken = [t for t in targets if t.exists()]
    if taken:       # before flying: never overwrite a bag, never fly for nothing
        from flapping_sil.bags.export import ExportError
        raise ExportError(f"{taken[0]} already exists ({len(taken)} of the {len(targets)} bags do); "
                          "choose a new --bags folder")
    wall = time.perf_counter()
    results = (simulate(runs, scenario.n_ticks, scenario.settings()) if mapper is None
               else simulate_chunked(runs, scenario.n_ticks, scenario.settings(), mapper))
    wall = time.perf_counter() - wall
    results.save(out / "results.npz")
    if bags is not None:
        _export_bags(runs, results, scenario, targets)

    summary: dict = {"scenario": scenario.name, "description": scenario.description,
                     "runs": results.n_runs, "simulated_seconds": results.n_runs * scenario.duration_s,
                     "wall_seconds": round(wall, 3), "variants": {}}
    dt = 1.0 / scenario.engine.control_rate_hz
    for variant in scenario.variants:
        idx = [i for i, m in enumerate(results.metadata) if m["variant"] == variant.name]
        trials = [results.run(i) for i in idx]
        entry: dict = {"runs": len(idx)}
        closed_loop = np.all([np.all(t["mode"] == 0.0) for t in trials])
        if closed_loop and np.any(np.abs(trials[0]["pitch_sp"]) > math.radians(10)):
            steps = [response.step_metrics(t["time"], t["theta"], t["theta_ref"], t["pitch_sp"], t["u"])
                     for t in trials]
            entry["step"] = {k: _mean_std([asdict(s)[k] for s in steps]) for k in asdict(steps[0])}
            aligned = response.align_trials(trials, REPORTED, dt, before=0.5, after=scenario.duration_s - 1.5)
            entry["repeatability"] = response.repeatability(aligned, ("u", "w", "q", "theta"))
            figures.plot_aligned_trials(aligned, out / f"{scenario.name}_{variant.name}.png",
                                        title=f"{scenario.name} / {variant.name} ({len(idx)} repeats)")
        else:
            figures.plot_time_series(trials[0], REPORTED, out / f"{scenario.name}_{variant.name}.png")
        summary["variants"][variant.name] = entry
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "metrics.md").write_text(_markdown(summary))
    print(f"{scenario.name}: {results.n_runs} runs × {scenario.duration_s} s in {wall:.2f} s wall; "
          f"outputs in {out}/")
    return summary


def _export_bags(runs: list, results: Results, scenario, targets: list[Path]) -> None:
    from flapping_sil.bags.export import ALL_TOPICS, TOPIC_COMMAND, TOPIC_MOCAP, export_run, run_custom_data

    # with the one-tick computation delay the results hold the applied command, not the published one
    topics = tuple(t for t in ALL_TOPICS if t != TOPIC_COMMAND or scenario.engine.command_delay_ticks == 0)
    topics += (TOPIC_MOCAP,)               # the mocap node's samples, as the graph records them
    for i, (run, path) in enumerate(zip(runs, targets)):
        export_run(results, i, path, attitude_source=run.autopilot.attitude_source, topics=topics, mocap=run.mocap,
                   faults=run.faults,
                   custom_data=run_custom_data(run, {"scenario_file": str(scenario.source)}))
    print(f"{len(runs)} bags: {', '.join(str(t) for t in targets)}")


def demo(out: Path) -> dict:
    """The README's main job: the nominal 30° step (Kajak et al. 2019 §4.3) in the batch
    engine, the closed-loop stability map of the same robot and gains, and run 0 again
    through the ROS 2 node graph, recorded to out/bag and compared with the batch."""
    path = config_dir() / "scenarios" / "step_30_nominal.yaml"
    summary = fly_scenario(path, out)
    stability(out, None, 4.0, 0.2, 0.511)
    summary["node_graph_max_theta_difference_rad"] = fly_graph(path, out, Results.load(out / "results.npz"))
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def fly_graph(path: Path, out: Path, batch: Results) -> float:
    """Run 0 through the node graph with the logger; plot θ from the bag against the batch."""
    import shutil

    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    from flapping_sil.bags.reader import read_topic
    from flapping_sil.cli.graph import run_graph
    from flapping_sil.frames import quaternion_to_pitch

    bag = out / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    code = run_graph(path, 0, bag=bag)
    if code != 0:
        raise SystemExit(f"the node graph failed (exit {code}); see the log above")
    samples = []
    for _, data in read_topic(bag, "/ground_truth"):
        msg = deserialize_message(data, Odometry)
        q = msg.pose.pose.orientation
        samples.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, quaternion_to_pitch(q.w, q.x, q.y, q.z)))
    samples.sort()                              # the bag is in receive order; unwrap in time order
    unwrapped, theta = 0.0, []
    for _, pitch in samples:
        unwrapped += math.remainder(pitch - unwrapped, 2 * math.pi)
        theta.append(unwrapped)
    t, theta_graph = np.array([s for s, _ in samples]), np.array(theta)
    theta_batch = batch["theta"][0][: len(t)]
    figures.plot_time_series({"time": t, "theta_graph": theta_graph, "theta_batch": theta_batch},
                             [("theta_batch", "theta_graph")], out / "node_graph_vs_batch.png",
                             title="run 0: node graph (from the bag) vs batch engine")
    diff = float(np.max(np.abs(theta_graph - theta_batch)))
    print(f"node graph vs batch engine: max |Δθ| = {diff:.2e} rad over {len(t)} ticks; bag in {bag}/")
    return diff


def stability(out: Path, params_file: Path | None, max_speed: float, max_kd: float, kp: float) -> Path:
    """Stability map over forward speed × K_D for a parameter set (linearised, continuous)."""
    params = nimble.load_params(params_file or config_dir() / "nimble" / "closed_loop.yaml")
    smap = stability_map(params, np.linspace(0.0, max_speed, 33), np.linspace(0.0, max_kd, 41), kp=kp)
    path = figures.plot_stability_map(smap, Path(out) / "stability_map.png",
                                      title=f"closed loop, K_P = {kp}, c_corr = {params.dihedral_correction} s/m")
    print(f"stability map: {path}")
    return path


def _mean_std(values) -> dict[str, float]:
    arr = np.asarray(values, dtype=float)
    return {"mean": float(np.nanmean(arr)), "std": float(np.nanstd(arr, ddof=1)) if arr.size > 1 else 0.0}


def _markdown(summary: dict) -> str:
    lines = [f"# {summary['scenario']}", "", summary["description"], "",
             f"{summary['runs']} runs, {summary['simulated_seconds']:.1f} simulated s in "
             f"{summary['wall_seconds']} s wall (including numba compilation on first use).", ""]
    for name, entry in summary["variants"].items():
        lines += [f"## {name} ({entry['runs']} repeats)", ""]
        if "step" in entry:
            lines += ["| step metric | mean | std |", "|---|---|---|"]
            lines += [f"| {k} | {v['mean']:.4g} | {v['std']:.3g} |" for k, v in entry["step"].items()]
            lines += ["", "Repeat-to-repeat agreement (each trial vs the mean of the others):", "",
                      "| signal | corr | NRMSE |", "|---|---|---|"]
            lines += [f"| {k} | {v['corr']:.3f} | {v['nrmse']:.3f} |" for k, v in entry["repeatability"].items()]
        lines.append("")
    return "\n".join(lines)
