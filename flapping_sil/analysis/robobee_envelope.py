"""The RoboBee's flight envelopes and stability over them (Clawson et al. 2020 §VI-VII,
Fig. 6, 9a, 10a).

On a grid of commanded speed V* × climb angle γ*, the longitudinal (forward) or lateral
(sideways) set point (:mod:`flapping_sil.analysis.robobee_trim`) is found by
continuation: along each speed's level flight first, then up and down in γ* from it. Each
set point records the largest stroke angle it needs (the envelope is its 55° contour,
Fig. 6a/b) and the damping ratios of its dominant longitudinal and lateral modes (Fig. 9a,
10a). Points where the solver finds no orbit are NaN.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from flapping_sil.analysis.robobee_modes import dominant_modes
from flapping_sil.analysis.robobee_trim import (
    SetPoint, TrimError, hover_set_point, lateral_set_point, longitudinal_set_point,
)
from flapping_sil.models import robobee as rb

__all__ = ["DIRECTIONS", "Envelope", "check_grid", "flight_envelope", "write_envelope"]

#: Flight directions and their set-point solvers.
DIRECTIONS = {"longitudinal": longitudinal_set_point, "lateral": lateral_set_point}

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Envelope:
    """Grid results, arrays of shape (len(speeds), len(climbs_deg)); NaN: no set point."""

    direction: str
    speeds: FloatArray
    climbs_deg: FloatArray
    max_stroke_deg: FloatArray
    pitch_deg: FloatArray
    u_amplitude: FloatArray
    u_pitch: FloatArray
    zeta_longitudinal: FloatArray
    omega_longitudinal: FloatArray
    zeta_lateral: FloatArray
    omega_lateral: FloatArray
    stroke_limit_deg: float

    def inside(self) -> NDArray[np.bool_]:
        """Set points that exist and respect the stroke limit."""
        with np.errstate(invalid="ignore"):
            return self.max_stroke_deg <= self.stroke_limit_deg

    def max_speed(self, climb_deg: float) -> float:
        """Largest grid speed inside the envelope at the grid climb angle ``climb_deg``."""
        j = int(np.argmin(np.abs(self.climbs_deg - climb_deg)))
        ok = self.inside()[:, j]
        return float(self.speeds[ok].max()) if ok.any() else float("nan")


def _record(sp: SetPoint, model: rb.RoboBeeModel, with_modes: bool) -> tuple[float, ...]:
    pitch = math.degrees(2.0 * math.atan2(sp.state[rb.S_QY], sp.state[rb.S_QW]))
    if with_modes:
        found = dominant_modes(sp, model)
        lon = found.get("longitudinal")
        lat = found.get("lateral")
        modes = (lon.zeta if lon else math.nan, lon.omega if lon else math.nan,
                 lat.zeta if lat else math.nan, lat.omega if lat else math.nan)
    else:
        modes = (math.nan,) * 4
    return (sp.max_stroke_deg, pitch, sp.cmd[rb.U_A], sp.cmd[rb.U_P]) + modes


def check_grid(speeds: Sequence[float], climbs_deg: Sequence[float]) -> tuple[FloatArray, FloatArray]:
    """The grid as arrays; ValueError saying what is wrong with it."""
    speeds = np.asarray(speeds, dtype=float)
    climbs = np.asarray(climbs_deg, dtype=float)
    if speeds.size == 0 or climbs.size == 0:
        raise ValueError("give at least one speed and one climb angle")
    if not (np.all(np.isfinite(speeds)) and np.all(np.isfinite(climbs))):
        raise ValueError("speeds and climb angles must be finite")
    if np.any(speeds <= 0.0) or np.any(np.diff(speeds) <= 0.0):
        raise ValueError("speeds must be positive and increasing (hover is the continuation's start)")
    if np.any(np.abs(climbs) > 90.0):
        raise ValueError("climb angles must lie in [-90, 90] degrees")
    return speeds, climbs


def flight_envelope(model: rb.RoboBeeModel, speeds: Sequence[float], climbs_deg: Sequence[float],
                    direction: str = "longitudinal", with_modes: bool = True,
                    progress: Callable[[int, int], None] | None = None) -> Envelope:
    """Set points over ``speeds`` (> 0, increasing) × ``climbs_deg``, by continuation."""
    speeds, climbs = check_grid(speeds, climbs_deg)
    if direction not in DIRECTIONS:
        raise ValueError(f"direction {direction!r} is not one of {', '.join(DIRECTIONS)}")
    solve = DIRECTIONS[direction]
    grid = np.full((speeds.size, climbs.size, 8), np.nan)
    level = int(np.argmin(np.abs(climbs)))
    guess: SetPoint | None = hover_set_point(model)
    done = 0
    total = speeds.size * climbs.size
    for i, v in enumerate(speeds):
        start = guess
        try:
            base = solve(model, float(v), float(climbs[level]), guess=start)
        except TrimError:
            base = None
        if base is None:
            done += climbs.size
            if progress:
                progress(done, total)
            continue
        guess = base
        grid[i, level] = _record(base, model, with_modes)
        done += 1
        for step in (1, -1):
            prev = base
            j = level + step
            while 0 <= j < climbs.size:
                try:
                    prev = solve(model, float(v), float(climbs[j]), guess=prev)
                    grid[i, j] = _record(prev, model, with_modes)
                except TrimError:
                    pass     # keep continuing from the last orbit found
                done += 1
                j += step
        if progress:
            progress(done, total)
    return Envelope(direction, speeds, climbs, *(grid[:, :, k] for k in range(8)),
                    stroke_limit_deg=model.params.stroke_limit_deg)


_COLUMNS = ("speed_m_s", "climb_deg", "max_stroke_deg", "inside", "pitch_deg", "u_amplitude", "u_pitch",
            "zeta_longitudinal", "omega_longitudinal", "zeta_lateral", "omega_lateral")


def _rows(env: Envelope):
    inside = env.inside()
    for i, v in enumerate(env.speeds):
        for j, g in enumerate(env.climbs_deg):
            yield (v, g, env.max_stroke_deg[i, j], bool(inside[i, j]), env.pitch_deg[i, j],
                   env.u_amplitude[i, j], env.u_pitch[i, j], env.zeta_longitudinal[i, j],
                   env.omega_longitudinal[i, j], env.zeta_lateral[i, j], env.omega_lateral[i, j])


def envelope_csv(env: Envelope) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(_COLUMNS)
    for row in _rows(env):
        writer.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
    return out.getvalue()


def envelope_markdown(env: Envelope) -> str:
    """Max stroke angle per (V*, γ*): the Fig. 6 table; '—' where no set point exists."""
    head = "| V* [m/s] \\ γ* [°] | " + " | ".join(f"{g:g}" for g in env.climbs_deg) + " |"
    lines = [f"Largest stroke angle [°] of each {env.direction} set point; the joint allows "
             f"{env.stroke_limit_deg:g}° (**bold**: outside the envelope).", "", head,
             "|" + "---|" * (env.climbs_deg.size + 1)]
    for i, v in enumerate(env.speeds):
        cells = []
        for j in range(env.climbs_deg.size):
            s = env.max_stroke_deg[i, j]
            if not math.isfinite(s):
                cells.append("—")
            elif s > env.stroke_limit_deg:
                cells.append(f"**{s:.1f}**")
            else:
                cells.append(f"{s:.1f}")
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_envelope(env: Envelope, path: Path) -> Path:
    """Fig. 6a-style polar plot (radius V*, angle γ*, colour max stroke, black 55° line),
    and the two modes' damping ratios (Fig. 9a, 10a) beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    theta = np.radians(env.climbs_deg)
    tt, rr = np.meshgrid(theta, env.speeds)
    fig = plt.figure(figsize=(15, 5))
    panels = [("max stroke angle [°]", env.max_stroke_deg, "viridis"),
              ("longitudinal ζ (blue < 0: unstable)", env.zeta_longitudinal, "coolwarm"),
              ("lateral ζ (blue < 0: unstable)", env.zeta_lateral, "coolwarm")]
    for k, (title, data, cmap) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1, projection="polar")
        ax.set_thetamin(-90)
        ax.set_thetamax(90)
        masked = np.ma.masked_invalid(data)
        if k == 0:
            mesh = ax.pcolormesh(tt, rr, masked, shading="nearest", cmap=cmap)
        else:
            mesh = ax.pcolormesh(tt, rr, masked, shading="nearest", cmap=cmap, vmin=-1.0, vmax=1.0)
        if env.speeds.size > 1 and env.climbs_deg.size > 1:
            ax.contour(tt, rr, np.ma.masked_invalid(env.max_stroke_deg), levels=[env.stroke_limit_deg],
                       colors="k", linewidths=2)
        ax.set_title(title)
        ax.set_xlabel("V* [m/s] (radius), γ* (angle)")
        fig.colorbar(mesh, ax=ax, shrink=0.7)
    figure = "6a, 9a, 10a" if env.direction == "longitudinal" else "6b"
    fig.suptitle(f"RoboBee {env.direction} set points (Clawson et al. 2020 Fig. {figure})")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_envelope(env: Envelope, out_dir: Path) -> list[Path]:
    """envelope_<direction>.csv, .md and .png in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"envelope_{env.direction}"
    paths = [out_dir / f"{stem}.csv", out_dir / f"{stem}.md"]
    paths[0].write_text(envelope_csv(env), encoding="utf-8")
    paths[1].write_text(envelope_markdown(env), encoding="utf-8")
    paths.append(plot_envelope(env, out_dir / f"{stem}.png"))
    return paths
