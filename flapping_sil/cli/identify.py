"""``flapping-sil identify``: the Nimble's model parameters from flight bags (Kajak et al.
2019 §3.5, numerics in flapping_sil.analysis.identify): b_x, b_z from trimmed flights, then
l_z and I_yy (or others) from pitch manoeuvres; a report with the identifiability figures
and the identified parameter set as a params file the plant flies."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from flapping_sil.analysis import identify as idf
from flapping_sil.analysis.flight_data import load_flight
from flapping_sil.engine.distributed import open_mapper
from flapping_sil.models.nimble import NimbleParams, load_params
from flapping_sil.paths import resolve

#: Search ranges of the free parameters when none is given (SI): about 5x either side of
#: Table 2's values; any other parameter: half to twice its starting value.
DEFAULT_RANGES = {"cop_above_com": (0.002, 0.06), "inertia_yy": (2e-5, 5e-4)}


def parse_free(spec: str, base: NimbleParams) -> idf.FreeParameter:
    """``NAME`` or ``NAME:LO:HI`` (SI units) into a free parameter."""
    name, *bounds = spec.split(":")
    field = idf.ALIASES.get(name, name)
    if bounds:
        if len(bounds) != 2:
            raise idf.IdentifyError(f"--free {spec!r}: give NAME or NAME:LO:HI")
        try:
            lo, hi = float(bounds[0]), float(bounds[1])
        except ValueError:
            raise idf.IdentifyError(f"--free {spec!r}: LO and HI must be numbers") from None
    elif field in DEFAULT_RANGES:
        lo, hi = DEFAULT_RANGES[field]
    else:
        value = getattr(base, field, None)
        if not isinstance(value, float) or value == 0.0:
            raise idf.IdentifyError(f"--free {spec!r}: give its range, NAME:LO:HI")
        lo, hi = sorted((0.5 * value, 2.0 * value))
    free = idf.FreeParameter(name, lo, hi)
    free.validate()
    return free


def _symbol(field: str) -> str:
    return idf.SYMBOLS.get(field, field)


def _drag_section(fit: idf.DragFit, base: NimbleParams) -> str:
    rows = "\n".join(f"| {p.source} | {p.u:.3f} | {p.w:.3f} | {math.degrees(p.theta):.2f} | {p.frequency:.2f} | "
                     f"{p.du_dt:.4f} | {p.dw_dt:.4f} |" for p in fit.points)
    return (f"## Drag coefficients from {len(fit.points)} trimmed flights (§3.5, linear least squares)\n\n"
            "| trim | u [m/s] | w [m/s] | θ [°] | f [Hz] | du/dt [m/s²] | dw/dt [m/s²] |\n|---|---|---|---|---|---|---|\n"
            f"{rows}\n\n"
            "| | start | identified | std. error | rms residual [N] |\n|---|---|---|---|---|\n"
            f"| b_x [N s²/m] | {base.drag_bx:.5g} | {fit.b_x:.5g} | {fit.b_x_std:.2g} | {fit.rms_residual_x:.2g} |\n"
            f"| b_z [N s²/m] | {base.drag_bz:.5g} | {fit.b_z:.5g} | {fit.b_z_std:.2g} | {fit.rms_residual_z:.2g} |\n\n"
            f"Largest |u|/U, |w|/U over the trims: {fit.max_speed_ratio:.2f} (the linear drag model holds to ≈ 2).\n")


def _pitch_section(fit: idf.PitchFit, start: NimbleParams, figure: str | None) -> str:
    rows = "\n".join(f"| {_symbol(n)} | {getattr(start, n):.5g} | {v:.5g} | {s:.2g} |"
                     for n, v, s in zip(fit.names, fit.values, fit.std))
    corr = fit.correlation
    pairs = [f"ρ({_symbol(fit.names[i])}, {_symbol(fit.names[j])}) = {corr[i, j]:.3f}"
             for i in range(len(fit.names)) for j in range(i + 1, len(fit.names))]
    manoeuvres = "\n".join(f"- {m}" for m in fit.manoeuvres)
    text = (f"## Pitch parameters from {len(fit.manoeuvres)} manoeuvre(s) (§3.5, global optimisation)\n\n"
            f"{manoeuvres}\n\nDifferential evolution, {fit.generations} generations, {fit.evaluations} model runs "
            "(each generation one batch), then a least-squares polish. The model is driven by the recorded "
            "dihedral and flapping frequency from the recorded state at each window's start.\n\n"
            "| parameter | start | identified | std. error |\n|---|---|---|---|\n"
            f"{rows}\n\nPitch error (rms): {fit.start_rms_deg:.3f}° with the starting values, "
            f"{fit.rms_deg:.3f}° identified.\n\n"
            f"Identifiability: {'; '.join(pairs) or 'one parameter'} (from the Gauss-Newton Hessian at the optimum; "
            "|ρ| near 1: the data fix only a combination).\n")
    if figure:
        text += f"\n![cost landscape]({figure})\n"
    return text


def _landscape_figure(landscape: tuple[np.ndarray, np.ndarray, np.ndarray], optimum: Sequence[float],
                      names: Sequence[str], path: Path, label: str, rms_of_cost=np.sqrt) -> None:
    """The cost over the first two parameters' box, the optimum marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b, cost = landscape
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    log_rms = np.log10(np.maximum(rms_of_cost(cost), 1e-6))
    cs = ax.contourf(a, b, log_rms.T, levels=16, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=label)
    ax.plot(optimum[0], optimum[1], "r+", ms=12, label="identified")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("cost landscape (other parameters at the optimum)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_params(params, path: Path, note: str) -> None:
    """A plant parameter file (config/nimble/*.yaml, config/fourbar/*.yaml format) of ``params``."""
    data = dataclasses.asdict(params)
    path.write_text(f"# written by flapping-sil identify: {note}\n" + yaml.safe_dump(data, sort_keys=False),
                    encoding="utf-8")


def run_identify(params: Path | None, trims: Sequence[Path], trim_table: Path | None, manoeuvres: Sequence[Path],
                 window: tuple[float, float] | None, free: Sequence[str] | None, out: Path, *, seed: int = 0,
                 generations: int = 30, population: int = 10, trim_window_s: float = 2.0, min_hold_s: float = 4.0,
                 max_accel: float = 0.3, scheduler: str | None = None) -> int:
    if not (trims or trim_table or manoeuvres):
        raise idf.IdentifyError("nothing to identify from: give --trims BAG..., --trim-table FILE or --manoeuvres BAG...")
    params_path = params or resolve("nimble/closed_loop.yaml")
    base = load_params(params_path)
    sections = [f"# flapping-sil identify (starting from {params_path})\n"]
    identified: list[str] = []
    if trims or trim_table:
        points = [p for bag in trims
                  for p in idf.steady_flights_from_flight(load_flight(bag), trim_window_s, min_hold_s, max_accel)]
        if trim_table is not None:
            points += idf.load_trim_table(trim_table)
        drag = idf.fit_drag(points, base)
        sections.append(_drag_section(drag, base))
        base = dataclasses.replace(base, drag_bx=drag.b_x, drag_bz=drag.b_z)
        identified += ["b_x", "b_z"]
    out.mkdir(parents=True, exist_ok=True)
    if manoeuvres:
        free_params = [parse_free(s, base) for s in (free or ["l_z", "I_yy"])]
        recorded = [idf.manoeuvre_from_flight(load_flight(bag), window) for bag in manoeuvres]
        with open_mapper(scheduler, "candidates") as mapper:
            chunks = 2 * mapper.workers if mapper is not None else 1
            problem = idf.PitchProblem(recorded, base, free_params, mapper=mapper, chunks=chunks)
            fit = idf.fit_pitch(problem, seed=seed, generations=generations, population=population)
        figure = None
        if fit.landscape is not None:
            figure = "landscape.png"
            _landscape_figure(fit.landscape, fit.values, [_symbol(n) for n in fit.names[:2]], out / figure,
                              "log10 rms pitch error [°]", lambda cost: np.degrees(np.sqrt(cost)))
        sections.append(_pitch_section(fit, base, figure))
        base = fit.params(base)
        identified += [_symbol(n) for n in fit.names]
    write_params(base, out / "identified_params.yaml", f"{', '.join(identified)} identified, the rest as {params_path}")
    report = "\n".join(sections) + (f"\nThe identified set: {out / 'identified_params.yaml'} (plant params file; "
                                    f"{', '.join(identified)} identified, the rest as the start).\n")
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {out / 'identified_params.yaml'}")
    return 0


def _wingbeat_free(spec: str, predictor) -> idf.FreeParameter:
    """``NAME`` (the robot's default range, else half to twice its value) or ``NAME:LO:HI``."""
    name, *bounds = spec.split(":")
    if name not in predictor.free_fields:
        raise idf.IdentifyError(f"--free {spec!r}: the {predictor.robot}'s parameters are "
                                f"{', '.join(predictor.free_fields)}")
    if bounds:
        if len(bounds) != 2:
            raise idf.IdentifyError(f"--free {spec!r}: give NAME or NAME:LO:HI")
        try:
            return idf.FreeParameter(name, float(bounds[0]), float(bounds[1]))
        except ValueError:
            raise idf.IdentifyError(f"--free {spec!r}: LO and HI must be numbers") from None
    if name in predictor.default_free:
        return idf.FreeParameter(name, *predictor.default_free[name])
    value = getattr(predictor.base, name)
    if value == 0.0:
        raise idf.IdentifyError(f"--free {spec!r}: {name} is 0 here; give its range, NAME:LO:HI")
    return idf.FreeParameter(name, *sorted((0.5 * value, 2.0 * value)))


def run_identify_wingbeats(scenario: Path, bags: Sequence[Path], namespace: str, free: Sequence[str] | None,
                           out: Path, *, seed: int = 0, generations: int = 30, population: int = 10,
                           scheduler: str | None = None) -> int:
    """A wingbeat robot's parameters from recorded wingbeat flights (analysis/wingbeat_identify.py),
    starting from the scenario's parameter set."""
    from flapping_sil.analysis import wingbeat_identify as wi
    from flapping_sil.bags.wingbeat import read_flight
    from flapping_sil.engine.wingbeat_run import load_identifiable_plant, load_wingbeat_run

    predictor = load_identifiable_plant(scenario)
    input_names = load_wingbeat_run(scenario).input_names
    free_params = [_wingbeat_free(s, predictor) for s in (free or list(predictor.default_free))]
    flights = []
    for bag in bags:
        recorded = read_flight(bag, input_names, namespace)
        flights.append(wi.RecordedFlight(str(bag), recorded.sections, recorded.inputs))
    with open_mapper(scheduler, "candidates") as mapper:
        problem = wi.WingbeatProblem(predictor, flights, free_params, mapper=mapper,
                                     scenario=str(Path(scenario).resolve()),
                                     chunks=2 * mapper.workers if mapper is not None else 1)
        fit = wi.fit_wingbeats(problem, seed=seed, generations=generations, population=population)
    out.mkdir(parents=True, exist_ok=True)
    rows = "\n".join(f"| {n} | {a:.5g} | {v:.5g} | {s:.2g} |"
                     for n, a, v, s in zip(fit.names, fit.start_values, fit.values, fit.fit.std))
    corr = fit.fit.correlation
    pairs = [f"ρ({fit.names[i]}, {fit.names[j]}) = {corr[i, j]:.3f}"
             for i in range(len(fit.names)) for j in range(i + 1, len(fit.names))]
    figure = ""
    if fit.fit.landscape is not None:
        _landscape_figure(fit.fit.landscape, fit.values, fit.names, out / "landscape.png",
                          "log10 rms one-step error (scaled)")
        figure = "\n![cost landscape](landscape.png)\n"
    identified = fit.record(predictor.base)
    write_params(identified, out / "identified_params.yaml",
                 f"{', '.join(fit.names)} identified from {len(bags)} bag(s), the rest as {scenario}")
    report = "\n".join([
        f"# flapping-sil identify: the {predictor.robot} (starting from {scenario})", "",
        f"From {fit.wingbeats} recorded wingbeats ({', '.join(fit.sources)}): each predicted from its recorded "
        "section state under its recorded command, the prediction's one-step error (position, attitude, "
        "velocity, rate, each over the spread of its recorded change) minimised: differential evolution, "
        f"{fit.fit.generations} generations, {fit.fit.evaluations} parameter sets (each generation one parallel "
        "batch), then a least-squares polish.", "",
        "| parameter | start | identified | std. error |", "|---|---|---|---|", rows, "",
        f"One-step error (rms, scaled): {fit.fit.start_rms:.4g} with the starting values, {fit.fit.rms:.4g} "
        "identified.", "",
        f"Identifiability: {'; '.join(pairs) or 'one parameter'} (Gauss-Newton at the optimum; |ρ| near 1: the "
        "data fix only a combination)." + figure, "",
        f"The identified set: {out / 'identified_params.yaml'} (the robot's plant parameter file).", ""])
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {out / 'identified_params.yaml'}")
    return 0


__all__ = ["DEFAULT_RANGES", "parse_free", "run_identify", "run_identify_wingbeats", "write_params"]
