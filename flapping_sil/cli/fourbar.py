"""``flapping-sil fourbar-hover``: the four-bar robot's limit cycle, regulator and recovery
sweep (Vejdani et al. §4-6)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from flapping_sil.analysis.fourbar_control import design_regulator
from flapping_sil.analysis.fourbar_recovery import PERTURBATIONS, recovery_forces, sweep
from flapping_sil.analysis.fourbar_trim import hover_orbit
from flapping_sil.engine.fourbar_loop import fly_regulated
from flapping_sil.models import fourbar as fb

#: Sizes flown per perturbation kind by default (degrees, deg/s or m/s, as PERTURBATIONS).
DEFAULT_SIZES = {"attitude": (5.0, 10.0, 20.0, 30.0), "rate": (50.0, 100.0, 200.0),
                 "velocity": (0.1, 0.25, 0.5)}


def parse_case(text: str) -> tuple[str, float]:
    """``KIND=SIZE`` (e.g. nose_down=10)."""
    kind, sep, size = text.partition("=")
    if not sep or kind not in PERTURBATIONS:
        raise ValueError(f"perturbation {text!r}: expected KIND=SIZE with KIND one of {', '.join(PERTURBATIONS)}")
    try:
        value = float(size)
    except ValueError:
        raise ValueError(f"perturbation {text!r}: {size!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"perturbation {text!r}: the size must be finite")
    return kind, value


def hover(out: Path, params: Path | None, cases: Sequence[str], wingbeats: int, figure_case: str) -> int:
    model = fb.default_model() if params is None else fb.load_model(params)
    chosen = [parse_case(c) for c in cases] if cases else [
        (kind, size) for kind, (what, _) in PERTURBATIONS.items() for size in DEFAULT_SIZES[what]]
    shown = parse_case(figure_case)
    if wingbeats < 1:
        raise ValueError(f"--wingbeats must be at least 1, got {wingbeats}")
    out.mkdir(parents=True, exist_ok=True)
    orbit = hover_orbit(model)
    design = design_regulator(model, orbit)
    gains = design.gains
    gains.save(out / "fourbar_gains.npz")
    print(f"hover limit cycle: T = {orbit.period * 1e3:.3f} ms ({orbit.frequency:.3f} Hz), "
          f"u* = {np.array2string(orbit.control * 1e3, precision=3)} ms, residual {orbit.residual:.1e}")
    print("open-loop |λ|: " + ", ".join(f"{v:.3f}" for v in np.sort(np.abs(design.open_loop_eigenvalues))[::-1]))
    print(f"Eq. 5 design: max |λ| {design.spectral_radius:.4f} (Bryson start {design.bryson_radius:.4f}; "
          f"log10 weight scales {np.array2string(design.log_scales, precision=2)})")
    results = sweep(model, orbit, gains, chosen, wingbeats)
    table = out / "recovery.csv"
    with table.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["perturbation", "size", "settled_wingbeat", "max_period_change_pct", "max_input_change_of_T",
                    "final_position_error_mm", "final_attitude_error_deg", "saturated"])
        for c in results:
            r = c.result
            w.writerow([c.kind, c.size, "" if r.settled_wingbeat is None else r.settled_wingbeat,
                        f"{100 * r.max_period_change:.3f}", f"{r.max_input_change:.4f}",
                        f"{1e3 * r.final_position_error:.3f}", f"{math.degrees(r.final_attitude_error):.4f}",
                        int(r.saturated)])
    print(table.read_text(encoding="utf-8"), end="")
    from flapping_sil.analysis.fourbar_figures import plot_limit_cycle, plot_recovery

    plot_limit_cycle(model, orbit, out / "limit_cycle.png")
    from flapping_sil.analysis.fourbar_recovery import perturbed_start

    flight = fly_regulated(model, gains, perturbed_start(orbit, *shown), wingbeats, orbit.steps_per_piece)
    plot_recovery(orbit, flight, recovery_forces(model, flight, orbit.steps_per_piece),
                  f"Recovery from {shown[0].replace('_', ' ')} {shown[1]:g} (Vejdani et al. Figs. 8-9)",
                  out / f"recovery_{shown[0]}.png")
    print(f"wrote {out / 'fourbar_gains.npz'}, {table}, {out / 'limit_cycle.png'}, {out / f'recovery_{shown[0]}.png'}")
    return 0
