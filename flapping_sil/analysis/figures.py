"""Figures for the analysis results (the only analysis module that imports matplotlib).

- :func:`plot_stability_map`: max real part of the closed-loop eigenvalues over forward
  speed × K_D (cf. the gain discussion of Kajak et al. 2019 §4.1-4.2), with the stability
  boundary and the nominal and 2.5× nominal K_D marked.
- :func:`plot_time_series`: generic multi-panel time plot of named signals (a
  ``Results.run(i)`` mapping or any mapping of 1-D arrays), angles shown in degrees.

The Agg backend is selected on import: figures are written to files, never shown.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

from flapping_sil.analysis.stability import NOMINAL_KD, StabilityMap  # noqa: E402

__all__ = ["display_unit", "plot_aligned_trials", "plot_stability_map", "plot_time_series"]

_ANGLE_WORDS = ("theta", "pitch", "dihedral", "gamma")
_RATE_WORDS = ("q",)


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]


def display_unit(name: str) -> tuple[float, str]:
    """(scale, unit) for showing signal ``name`` (stored in SI units, radians).

    Names containing theta/pitch/dihedral/gamma are angles shown in degrees (a ``rate``
    token makes them deg/s); a ``q`` token (q, q_ref, q_meas) is a pitch rate in deg/s.
    Other units are guessed from common names (u, w, x, z, freq, thrust, moment), else ``""``.
    """
    toks = _tokens(name)
    low = name.lower()
    deg = 180.0 / np.pi
    if "moment" in toks:
        return 1.0, "N m"
    if "thrust" in toks:
        return 1.0, "N"
    if any(w in low for w in _ANGLE_WORDS):
        return deg, ("deg/s" if "rate" in toks else "deg")
    if any(t in _RATE_WORDS for t in toks):
        return deg, "deg/s"
    if "freq" in low or "frequency" in toks:
        return 1.0, "Hz"
    if any(t in ("u", "w", "vel", "velocity", "speed") for t in toks):
        return 1.0, "m/s"
    if any(t in ("x", "z", "pos") for t in toks):
        return 1.0, "m"
    return 1.0, ""


def _first_crossing(x: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """Smallest x where y (NaN: unknown) first reaches ``level``, interpolated; None if never."""
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    above = np.flatnonzero(y >= level)
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(x[0])
    return float(np.interp(level, [y[i - 1], y[i]], [x[i - 1], x[i]]))


def plot_stability_map(
    smap: StabilityMap,
    path: str | Path,
    kp_index: int = 0,
    nominal_kd: float = NOMINAL_KD,
    title: str | None = None,
) -> Path:
    """Write a PNG of ``smap.max_real`` over speed (x) × K_D (y).

    Colour: max real part [1/s] (diverging, white at 0); black contour at 0 = stability
    boundary; dashed lines at the nominal K_D and 2.5× it; speeds without trim greyed
    out; vertical lines where u/U and w/U of the trim reach 1 and 2 (the linear drag's
    validity, §3.1). For a map with a K_P axis, ``kp_index`` picks the K_P slice.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    z = smap.max_real[:, :, kp_index] if smap.has_kp_axis else smap.max_real
    zz = np.ma.masked_invalid(z.T)  # rows: K_D, columns: speed
    fig, ax = plt.subplots(figsize=(7.0, 4.8), layout="constrained")
    if zz.count():
        vmin, vmax = float(zz.min()), float(zz.max())
        lim = max(abs(vmin), abs(vmax), 1e-9)
        norm = TwoSlopeNorm(vcenter=0.0, vmin=min(vmin, -1e-3 * lim), vmax=max(vmax, 1e-3 * lim))
        mesh = ax.pcolormesh(smap.speeds, smap.kd_values, zz, cmap="RdBu_r", norm=norm,
                             shading="nearest")
        fig.colorbar(mesh, ax=ax, label="max Re(λ) [1/s]")
        if smap.speeds.size > 1 and smap.kd_values.size > 1 and vmin < 0.0 < vmax:
            cs = ax.contour(smap.speeds, smap.kd_values, zz, levels=[0.0], colors="k",
                            linewidths=1.5)
            ax.clabel(cs, fmt={0.0: "Re λ = 0"}, fontsize=8)
    half = 0.5 * _spacing(smap.speeds)
    for i in np.flatnonzero(smap.trim_failed):
        ax.axvspan(smap.speeds[i] - half, smap.speeds[i] + half, color="0.8", lw=0)
    if smap.trim_failed.any():
        ax.plot([], [], color="0.8", lw=6, label="no level trim")
    for ratio, name, colour in ((smap.wing_speed_ratio_u, "u", "tab:green"), (smap.wing_speed_ratio_w, "w", "tab:purple")):
        for level, style in ((1.0, "-"), (2.0, "--")):
            v = _first_crossing(smap.speeds, ratio, level)
            if v is not None:
                ax.axvline(v, color=colour, ls=style, lw=1.2, label=f"{name}/U = {level:g} (U = Φ f R)")
    for kd, style, label in ((nominal_kd, "--", f"nominal K_D = {nominal_kd:g} s"),
                             (2.5 * nominal_kd, ":", f"2.5 × nominal = {2.5 * nominal_kd:.4g} s")):
        ax.axhline(kd, color="k", ls=style, lw=1.0, label=label)
    ax.set_xlabel("forward speed V [m/s]")
    ax.set_ylabel("K_D [s]")
    kp = smap.kp_values[kp_index]
    ax.set_title(title or (f"closed-loop max Re(λ), K_P = {kp:g}, c_corr = "
                           f"{smap.dihedral_correction:g} s/m, filter {'on' if smap.filter else 'off'}"),
                 fontsize=9)
    ax.set_xlim(smap.speeds.min() - half, smap.speeds.max() + half)
    fig.legend(loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _spacing(values: np.ndarray) -> float:
    return float(np.min(np.diff(values))) if values.size > 1 else 1.0


def plot_time_series(
    results_like: Mapping[str, ArrayLike],
    signals: Sequence[str | Sequence[str]],
    path: str | Path,
    time_key: str | None = None,
    title: str | None = None,
) -> Path:
    """Write a multi-panel PNG of ``signals`` against time [s].

    Args:
        results_like: mapping of 1-D arrays (e.g. ``Results.run(i)``), including the time.
        signals: one entry per panel: a name, or a sequence of names sharing a panel
            (e.g. ``["theta_ref", "theta"]``). Angles (theta/pitch/dihedral, q) are
            converted to degrees / deg/s (:func:`display_unit`).
        path: output PNG.
        time_key: the time entry; default the first of "time", "t" present.
    """
    if isinstance(signals, str):
        raise ValueError(f"signals must be a sequence of names, got the string {signals!r}; "
                         f"write [{signals!r}]")
    if time_key is None:
        time_key = next((k for k in ("time", "t") if k in results_like), None)
        if time_key is None:
            raise KeyError(f"no time signal ('time' or 't') in {sorted(results_like)}; pass time_key")
    t = np.asarray(results_like[time_key], dtype=float)
    panels = [[s] if isinstance(s, str) else list(s) for s in signals]
    if not panels:
        raise ValueError("no signals to plot")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = _panels(len(panels))
    for ax, names in zip(axes[:, 0], panels):
        units = set()
        for name in names:
            if name not in results_like:
                plt.close(fig)
                raise KeyError(f"signal {name!r} not found; available: {sorted(results_like)}")
            y = np.asarray(results_like[name], dtype=float)
            if y.shape != t.shape:
                plt.close(fig)
                raise ValueError(f"signal {name!r} has shape {y.shape}, time has {t.shape}")
            scale, unit = display_unit(name)
            units.add(unit)
            ax.plot(t, scale * y, lw=1.0, label=name)
        _label_panel(ax, names, units)
    return _finish(fig, axes, path, "time [s]", title)


def _panels(n: int):
    return plt.subplots(n, 1, sharex=True, squeeze=False, figsize=(7.0, 1.8 + 1.6 * n),
                        constrained_layout=True)


def _label_panel(ax, names: Sequence[str], units: set[str]) -> None:
    unit_txt = "/".join(sorted(u for u in units if u))
    ax.set_ylabel(", ".join(names) + (f" [{unit_txt}]" if unit_txt else ""), fontsize=8)
    ax.grid(True, lw=0.3)
    if len(names) > 1:
        ax.legend(fontsize=7, loc="best")


def _finish(fig, axes, path: Path, xlabel: str, title: str | None) -> Path:
    axes[-1, 0].set_xlabel(xlabel)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_aligned_trials(aligned, path: str | Path, title: str | None = None,
                        panels: Sequence[Sequence[str]] = (("theta_ref", "theta"), ("q",), ("u",), ("w",),
                                                           ("dihedral", "y_dihedral_effective"))) -> Path:
    """Mean ± std belts of aligned repeats (as the paper's Figs. 19-22, Kajak et al. 2019 §4).

    ``aligned`` is a :class:`flapping_sil.analysis.response.AlignedTrials`; t = 0 is where
    θ_ref first reaches 10°.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = _panels(len(panels))
    for ax, names in zip(axes[:, 0], panels):
        units = set()
        for name in names:
            mean, std = aligned.mean_std(name)
            scale, unit = display_unit(name)
            units.add(unit)
            (line,) = ax.plot(aligned.time, scale * mean, lw=1.0, label=name)
            ax.fill_between(aligned.time, scale * (mean - std), scale * (mean + std),
                            color=line.get_color(), alpha=0.25, lw=0)
        _label_panel(ax, names, units)
    return _finish(fig, axes, path, "time from θ_ref = 10° [s]", title)
