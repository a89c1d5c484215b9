"""``flapping-sil tune``: the Nimble's pitch PD gains (or, ``--schedule``, scheduled_pd's K_D
schedule) searched against written requirements (flapping_sil.analysis.tuning), the old and
the new side by side, the winner written as a params file the controller node flies."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from flapping_sil.analysis.tuning import Evaluation, Requirements, flight_measures, load_requirements, step_trial, tune
from flapping_sil.engine.distributed import open_mapper
from flapping_sil.paths import resolve


def _kd_text(kd: float | tuple[float, ...]) -> str:
    return f"{kd:.4f}" if isinstance(kd, float) else "[" + ", ".join(f"{k:.3f}" for k in kd) + "]"


def _row(name: str, e: Evaluation) -> str:
    met = "yes" if e.meets else "no: " + "; ".join(e.violations)
    return (f"| {name} | {e.kp:.4f} | {_kd_text(e.kd)} | {e.cutoff_hz:.2f} | {e.min_damping:.3f} | "
            f"{e.response_time_s:.3f} | {e.overshoot_deg:.2f} | {e.oscillation_deg:.2f} | {met} |")


def _graph_check(req: Requirements, params_file: Path, controller: str | None, out: Path) -> str:
    """Run 0 of both scenarios through the node graph with the winner's params file,
    recorded; the requirements' measures from the recordings."""
    from flapping_sil.analysis.flight_data import load_flight
    from flapping_sil.cli.graph import run_graph

    rows = []
    for name in (req.step.scenario, req.fast_flight.scenario):
        path = Path(name) if name.endswith((".yaml", ".yml")) else resolve(f"scenarios/{name}.yaml")
        bag = out / f"graph_{Path(name).stem}"
        log = io.StringIO()
        code = run_graph(path, 0, controller=controller, params_file=params_file, bag=bag, log=log)
        if code != 0:
            raise RuntimeError(f"the node graph did not fly {name} (exit {code}): {log.getvalue()[-2000:]}")
        flight = load_flight(bag)
        theta, sp = flight["theta"], flight["theta_sp"]
        # the set point in force at each ground-truth sample (both per tick in a lockstep recording)
        index = np.clip(np.searchsorted(sp.t, theta.t + 1e-12, side="right") - 1, 0, sp.t.size - 1)
        m = flight_measures(step_trial({"time": theta.t, "theta": theta.x, "pitch_sp": sp.x[index]}, str(bag)))
        osc = "–" if math.isnan(m["oscillation_deg"]) else f"{m['oscillation_deg']:.2f}"
        rows.append(f"| {name} run 0 | {m['response_time_s']:.3f} | {m['overshoot_deg']:.2f} | {osc} | {bag} |")
    return ("\nThe winner through the node graph (separate processes, DDS, recorded; run 0 of each):\n\n"
            "| flight | step t90 [s] | overshoot [°] | 70° oscillation [°] | bag |\n|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n")


def run_tune(requirements: Path, out: Path, seed: int, generations: int, population: int,
             scheduler: str | None = None, schedule: bool = False, knots: int = 3,
             verify_in_graph: bool = False) -> int:
    from flapping_sil.config import ConfigError, load_yaml
    from flapping_sil.engine.wingbeat_run import ROBOTS

    robot = load_yaml(requirements).get("robot", "nimble")
    if robot in ROBOTS:
        if schedule:
            raise ConfigError(str(requirements), "robot",
                              f"--schedule tunes the Nimble's scheduled_pd, not the {robot}")
        return _run_wingbeat_tune(requirements, out, seed, generations, population, scheduler, verify_in_graph)
    if robot != "nimble":
        raise ConfigError(str(requirements), "robot", f"no such robot {robot!r} (nimble, {', '.join(sorted(ROBOTS))})")
    req = load_requirements(requirements)
    with open_mapper(scheduler, "candidates' flights") as mapper:
        result = tune(req, seed=seed, generations=generations, population=population, mapper=mapper,
                      schedule=schedule, knots=knots)
    nominal, best = result.nominal, result.best
    header = ("| gains | K_P | K_D [s] | filter cut-off [Hz] | least ζ | step t90 [s] | overshoot [°] | "
              "70° oscillation [°] | meets |\n|---|---|---|---|---|---|---|---|---|")
    rows = [_row("scheduled_pd's start-up design" if schedule else "scenario's", nominal),
            *(_row(name, e) for name, e in result.baselines), _row("tuned", best)]
    table = "\n".join([header, *rows])
    if schedule:
        speeds = ", ".join(f"{v:g}" for v in result.schedule_speeds)
        what = (f"K_D scheduled over the speeds [{speeds}] m/s (scheduled_pd's schedule.speeds), linear between "
                f"{knots} knots, K_P fixed")
        finding = (f"the tuned schedule {_kd_text(best.kd)} s meets every requirement" if best.meets
                   else "no schedule met every requirement; the best is shown")
        params_file = out / "scheduled_pd_params.yaml"
        params = ("# written by flapping-sil tune --schedule: the tuned K_D schedule for the scheduled_pd controller\n"
                  f"# (one K_D per schedule.speeds entry: {speeds} m/s)\n"
                  f"autopilot:\n  ros__parameters:\n    schedule.kd: {[float(k) for k in best.kd]!r}\n")
        command = (f"flapping-sil run config/scenarios/{req.fast_flight.scenario}.yaml --controller "
                   f"flapping_sil.nodes.scheduled_pd_node --params-file {params_file}")
    else:
        what = "K_P, K_D and the command filter's cut-off" if req.gains.searches_cutoff else "K_P and K_D"
        finding = (f"K_D {best.kd:.4f} s is {best.kd / nominal.kd:.2f}x the scenario's {nominal.kd:.4f} s"
                   if best.meets else "no candidate met every requirement; the best is shown")
        params_file = out / "autopilot_params.yaml"
        params = ("# written by flapping-sil tune: the tuned pitch PD gains for the autopilot node\n"
                  f"autopilot:\n  ros__parameters:\n    pd.kp: {best.kp!r}\n    pd.kd: {best.kd!r}\n"
                  + (f"    command_filter.cutoff_hz: {best.cutoff_hz!r}\n" if req.gains.searches_cutoff else ""))
        command = f"flapping-sil run config/scenarios/{req.fast_flight.scenario}.yaml --params-file {params_file}"
    report = (f"# flapping-sil tune: {requirements}\n\n{what}: {result.evaluations} candidates in "
              f"{result.generations} generations (differential evolution, seed {seed}); every candidate flew every "
              f"repeat of {req.step.scenario} and {req.fast_flight.scenario} in the batch engine (the worst repeat "
              f"counts).\n\n{table}\n\n{finding}. In the node graph, with the tuned gains from tick 0:\n\n"
              f"    {command}\n")
    out.mkdir(parents=True, exist_ok=True)
    params_file.write_text(params, encoding="utf-8")
    if verify_in_graph:
        report += _graph_check(req, params_file, "flapping_sil.nodes.scheduled_pd_node" if schedule else None, out)
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {params_file}")
    return 0 if best.meets else 1


def _scales_text(z: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:+.2f}" for v in z) + "]"


def _run_wingbeat_tune(requirements: Path, out: Path, seed: int, generations: int, population: int,
                       scheduler: str | None, verify_in_graph: bool) -> int:
    """A wingbeat robot's regulator weights (analysis/wingbeat_tuning.py): the scenario's design,
    Eq. (5) alone and the tuned one side by side, the winner written as the controller's gains file."""
    from flapping_sil.analysis import wingbeat_tuning as wt
    from flapping_sil.engine.wingbeat_run import load_tunable_plant

    req = wt.load_requirements(requirements)
    plant = load_tunable_plant(req.scenario)
    if plant.robot != req.robot:
        raise ValueError(f"{requirements} names robot {req.robot}, its scenario {req.scenario} is the {plant.robot}'s")
    with open_mapper(scheduler, "candidates' designs and flights") as mapper:
        result = wt.tune_wingbeat(plant, req, seed=seed, generations=generations, population=population,
                                  mapper=mapper, remote=(str(Path(requirements).resolve()),))
    designs = (("scenario's", result.shipped), ("spectral radius alone (Vejdani Eq. 5's objective)", result.linear),
               ("tuned", result.best))
    rows = [f"| {name} | {_scales_text(e.log_scales)} | {e.spectral_radius:.4f} | "
            + ("yes" if e.meets else "no: " + "; ".join(e.violations)) + " |" for name, e in designs]
    cases = []
    for i, c in enumerate(req.cases):
        cells = []
        for _, e in designs:
            m = e.cases[i] if e.cases else None
            if m is None:
                cells.append("no design")
            elif m.fell:
                cells.append("falls")
            else:
                settled = "not settled" if m.settled_wingbeat is None else str(m.settled_wingbeat)
                cells.append(f"{settled} / {m.final_attitude_deg:.3f}° / {1e3 * m.final_position_m:.1f} mm / "
                             f"{m.saturated_wingbeats}")
        cases.append(f"| {c.kind} {c.size:g} | " + " | ".join(cells) + " |")
    r = req.recovery
    best = result.best
    out.mkdir(parents=True, exist_ok=True)
    gains_file = out / f"{req.robot}_gains.npz"
    gains, _ = plant.design(best.log_scales)
    gains.save(gains_file)
    command = (f"flapping-sil run {req.scenario} --param controller:gains_file:={gains_file.resolve()}")
    head = (f"The {req.robot}'s once-per-wingbeat LQR on {plant.scenario}: the weights of its state groups "
            f"({', '.join(wt.GROUPS)}) as log10 scales of Bryson's, searched within ±{req.search.decades:g} decades: "
            f"{result.evaluations} candidates in {result.generations} generations (differential evolution, seed "
            f"{seed}); each designed on the linearised wingbeat map and flown from every case in the batch loop "
            f"({r.wingbeats} wingbeats)"
            + (f", and again under each of {req.robust.samples} models drawn from the uncertainty "
               f"({wt.describe_uncertainty(req.uncertainty)}; seed {req.robust.seed})" if req.robust.samples else "")
            + ".")
    legend = (f"From each case: settled after (wingbeats; required by {r.settle_wingbeats}) / final attitude error "
              f"(≤ {r.final_attitude_deg:g}°) / final position error (≤ {1e3 * r.final_position_m:g} mm) / "
              "wingbeats "
              f"with a command at its bound (≤ {r.max_saturated_wingbeats}):")
    finding = ("The tuned design meets every requirement" if best.meets
               else "No candidate met every requirement; the best is shown")
    report = "\n".join([
        f"# flapping-sil tune: {requirements}", "", head, "",
        "| design | log10 scales | max \\|λ\\| | meets |", "|---|---|---|---|", *rows, "",
        legend, "", "| case | " + " | ".join(name for name, _ in designs) + " |", "|---|---|---|---|", *cases, "",
        f"{finding}. In the node graph, with the tuned gains:", "", f"    {command}", ""])
    if verify_in_graph:
        report += _wingbeat_graph_check(req, plant, gains, gains_file, out)
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {gains_file}")
    return 0 if best.meets else 1


def _wingbeat_graph_check(req, plant, gains, gains_file: Path, out: Path) -> str:
    """The scenario through the wingbeat node graph with the tuned gains file, recorded,
    against the batch loop flying the same gains from the same start."""
    from flapping_sil.bags.wingbeat import compare_flights, read_flight
    from flapping_sil.cli.graph import run_wingbeat_graph
    from flapping_sil.engine.wingbeat_run import WingbeatFlight, load_wingbeat_run

    run = load_wingbeat_run(req.scenario)
    bag = out / f"graph_{plant.scenario}"
    log = io.StringIO()
    code = run_wingbeat_graph(req.scenario, node_params={"controller": [f"gains_file:={gains_file.resolve()}"]},
                              bag=bag, log=log)
    if code != 0:
        raise RuntimeError(f"the node graph did not fly {req.scenario} (exit {code}): {log.getvalue()[-2000:]}")
    recorded = read_flight(bag, run.input_names)
    sections, commands = plant.fly(gains, plant.start[None, :], plant.wingbeats)
    diff = compare_flights(recorded, WingbeatFlight(sections[0], commands[0]), 0, run.body_index)
    return (f"\nThe tuned gains through the node graph ({plant.scenario}: separate processes, DDS, recorded in {bag}): "
            f"{diff.wingbeats} wingbeats, largest body-state difference from the batch loop "
            f"{diff.max_state_difference:.3g}, largest command difference {diff.max_input_difference:.3g}"
            + (" (identical, bit for bit)" if diff.identical else "") + ".\n")


__all__ = ["run_tune"]
