"""Figures of the four-bar robot's hover and recovery, drawn like Vejdani et al. Figs. 7-9
(matplotlib; the numbers come from the analysis modules)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flapping_sil.analysis.fourbar_trim import HoverOrbit
from flapping_sil.engine.fourbar_loop import RegulatedFlight
from flapping_sil.models import fourbar as fb

__all__ = ["plot_limit_cycle", "plot_recovery"]

INPUT_LABELS = ("$t_{R1}$", "$t_{R2}$", "$t_{R3}$", "$t_{R4}$", "$t_{L1}$", "$t_{L3}$")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_limit_cycle(model: fb.FourBarModel, orbit: HoverOrbit, path: Path) -> None:
    """One wingbeat of the hovering limit cycle: wing sweep and rate (Fig. 7), the body's
    pitch and vertical force through it."""
    plt = _pyplot()
    t, states, y = fb.wingbeat_history(fb.FourBarPlant(model), orbit.state, orbit.control, orbit.steps_per_piece)
    pitch = 2.0 * np.arctan2(states[:, fb.S_QY], states[:, fb.S_QW])
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    tn = t / orbit.period
    axes[0, 0].plot(tn, np.degrees(y[:, fb.Y_SWEEP_R]))
    axes[0, 0].set_ylabel("sweep σ [°] (forward +)")
    axes[1, 0].plot(tn, y[:, fb.Y_SWEEP_RATE_R])
    axes[1, 0].set_ylabel("sweep rate σ̇ [rad/s]")
    axes[0, 1].plot(tn, np.degrees(pitch))
    axes[0, 1].set_ylabel("body pitch θ [°] (nose down +)")
    axes[1, 1].plot(tn, y[:, fb.Y_FORCE + 2] / model.weight, label="lift (body z)")
    axes[1, 1].plot(tn, y[:, fb.Y_FORCE] / model.weight, label="body x")
    axes[1, 1].axhline(1.0, color="0.6", lw=0.8)
    axes[1, 1].set_ylabel("aerodynamic force / BW")
    axes[1, 1].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("t / T")
    fig.suptitle(f"Hovering limit cycle: φ₀ = {model.params.flap_half_range_deg:g}°, "
                 f"f = {orbit.frequency:.2f} Hz (from trim), symmetric segments")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_recovery(orbit: HoverOrbit, flight: RegulatedFlight, forces: tuple[np.ndarray, np.ndarray, np.ndarray],
                  title: str, path: Path, shown_wingbeats: int = 20) -> None:
    """Fig. 8 (the durations per wingbeat and the period, over T_ref) and Fig. 9 (the
    aerodynamic forces / BW and moments / (BW·s)) of the first ``shown_wingbeats`` of a
    recovery, with the body's pitch at each section."""
    plt = _pyplot()
    t_ref = orbit.period
    n = min(shown_wingbeats, len(flight.inputs))
    k = np.arange(n + 1)
    fig, axes = plt.subplots(3, 1, figsize=(10, 10), sharex=False)
    for i, label in enumerate(INPUT_LABELS):
        axes[0].step(k, np.append(flight.inputs[:n, i], flight.inputs[n - 1, i]) / t_ref, where="post", label=label)
    period_axis = axes[0].twinx()
    period_axis.step(k, np.append(flight.periods[:n], flight.periods[n - 1]) / t_ref, "k--", where="post")
    period_axis.set_ylabel("T / T_ref (dashed)")
    axes[0].set_xlabel("wingbeat")
    axes[0].set_ylabel("duration / T_ref")
    axes[0].legend(ncol=6, fontsize=8, loc="upper center")
    time, f, m = forces
    keep = time < flight.section_times[n]
    time, f, m = time[keep], f[keep], m[keep]
    wb = time / t_ref
    for i, axis in enumerate("xyz"):
        axes[1].plot(wb, f[:, i], lw=0.7, label=f"F_{axis} / BW")
        axes[2].plot(wb, m[:, i], lw=0.7, label=f"M_{axis} / (BW·s)")
    axes[1].set_ylabel("force / BW")
    axes[2].set_ylabel("moment / (BW·s)")
    axes[2].set_xlabel("t / T_ref")
    for ax in axes[1:]:
        ax.legend(ncol=3, fontsize=8)
    coords = flight.sections[:n + 1]
    pitch = np.degrees(2.0 * np.arctan2(coords[:, fb.S_QY], coords[:, fb.S_QW])
                       - 2.0 * math.atan2(orbit.state[fb.S_QY], orbit.state[fb.S_QW]))
    inset = axes[0].inset_axes((0.62, 0.1, 0.3, 0.35))
    inset.plot(np.arange(len(pitch)), pitch, "k.-", ms=3)
    inset.set_title("pitch at each section − θ* [°]", fontsize=8)
    inset.tick_params(labelsize=7)
    fig.suptitle(title)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
