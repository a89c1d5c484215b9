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


def _landscape_figure(fit: idf.PitchFit, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b, cost = fit.landscape
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    log_rms = np.log10(np.maximum(np.degrees(np.sqrt(cost)), 1e-6))
    cs = ax.contourf(a, b, log_rms.T, levels=16, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="log10 rms pitch error [°]")
    ax.plot(fit.values[0], fit.values[1], "r+", ms=12, label="identified")
    ax.set_xlabel(_symbol(fit.names[0]))
    ax.set_ylabel(_symbol(fit.names[1]))
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("cost landscape (other parameters at the optimum)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_params(params: NimbleParams, path: Path, note: str) -> None:
    """A plant parameter file (config/nimble/*.yaml format) of ``params``."""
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
            _landscape_figure(fit, out / figure)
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


__all__ = ["DEFAULT_RANGES", "parse_free", "run_identify", "write_params"]
