"""Measured vs simulated flights as in Kajak et al. 2019 §3.6, §4.3 and Table 3.

Pipeline (docs/comparison.md):

1. each bag → :class:`~flapping_sil.analysis.flight_data.FlightData`;
2. **alignment**: t = 0 where θ_ref first reaches 10° (§4.3; closed loop), or at the
   first flight-state sample (open loop: a replay starts where the log starts), or as
   recorded;
3. **resampling** onto one time base t_k = k/rate (linear interpolation): by default at
   the coarsest flight-state rate among the trials, over the window all trials cover;
4. open loop: **derivatives** du/dt, dw/dt, dq/dt by central differences and a zero-phase
   4th-order Butterworth low-pass at 5 Hz (§3.6), computed over each trial's whole record
   before cutting the window (no filter edge inside it). The simulated side gets the same
   processing, so the filter's own attenuation is not counted as model error. The first
   and last 2/cutoff (0.4 s) of each trial's derivative are edge transients of the
   one-sided differences and the filter padding and are left out;
5. **repeats**: per group (measured, simulated) the per-sample mean and std;
6. **scores** between the two means: Pearson correlation and range-normalised RMSE
   (flapping_sil.analysis.metrics) of u, w, q, θ (closed loop) or du/dt, dw/dt, dq/dt,
   γ, f (open loop); a score that cannot be defined (signal absent or constant) is "–"
   with a note, as in the paper's open-loop table;
7. Markdown / CSV tables with the columns of Table 3, optionally with the published row.

Pure numpy/scipy (no rclpy, no matplotlib: figures are in compare_figures.py).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import yaml
from numpy.typing import NDArray

from flapping_sil.analysis import metrics
from flapping_sil.analysis.flight_data import FlightData, FlightDataError, load_flight
from flapping_sil.bags.reader import BagError

__all__ = ["ALIGN_MODES", "CLOSED_LOOP_SIGNALS", "Comparison", "CompareError", "GroupStats",
           "INPUT_ERRORS", "OPEN_LOOP_SIGNALS", "PublishedRow", "compare_bags", "compare_flights",
           "csv_table", "markdown_report", "markdown_table", "published_names", "published_row",
           "trial_offset", "write_tables"]

FloatArray = NDArray[np.float64]

#: Table 3 (closed loop) and §3.6 open-loop signals, in the paper's column order.
CLOSED_LOOP_SIGNALS = ("u", "w", "q", "theta")
OPEN_LOOP_SIGNALS = ("du_dt", "dw_dt", "dq_dt", "gamma", "f")
#: Derivative signals and the flight-state signal each is taken of.
DERIVATIVES = {"du_dt": "u", "dw_dt": "w", "dq_dt": "q"}
#: Column labels as printed in the paper.
LABELS = {"u": "u", "w": "w", "q": "q", "theta": "θ", "theta_ref": "θ_ref", "du_dt": "du/dt",
          "dw_dt": "dw/dt", "dq_dt": "dq/dt", "gamma": "γ", "f": "f"}
#: t = 0 at the θ_ref crossing (§4.3), at the first state sample, or as recorded.
ALIGN_MODES = ("theta_ref", "start", "none")

PUBLISHED_FILE = "published_table3.yaml"
#: Derivative samples dropped at each end of a trial, in periods of the filter cutoff.
EDGE_PERIODS = 2.0


class CompareError(ValueError):
    """Flights that cannot be compared as asked; the message says what to change."""


#: Everything bad input can raise, for callers that turn it into an exit code.
INPUT_ERRORS = (BagError, FlightDataError, CompareError)


@dataclass(frozen=True)
class GroupStats:
    """One group of repeats on the common time base."""

    bags: tuple[Path, ...]
    offsets: tuple[float, ...]                 # recorded time of each trial's t = 0 [s]
    trials: Mapping[str, FloatArray]           # name -> (n_trials, n_samples)
    mean: Mapping[str, FloatArray]
    std: Mapping[str, FloatArray]              # sample std (0 for a single trial)


@dataclass(frozen=True)
class PublishedRow:
    """A row of the paper's tables (published_table3.yaml)."""

    key: str
    label: str
    corr: Mapping[str, float | None]
    nrmse: Mapping[str, float | None]
    source: str


@dataclass(frozen=True)
class Comparison:
    """Scores and aligned statistics of one measured-vs-simulated comparison."""

    name: str
    open_loop: bool
    align: str
    threshold_rad: float
    rate_hz: float
    window: tuple[float, float]
    t: FloatArray
    signals: tuple[str, ...]                   # scored, in column order
    measured: GroupStats
    simulated: GroupStats
    scores: Mapping[str, metrics.SignalScore | None]
    theta_ref_sources: tuple[str, ...]
    notes: tuple[str, ...]
    published: PublishedRow | None = None


# ------------------------------------------------------------------ published rows
def _published_data() -> dict:
    text = resources.files("flapping_sil.analysis").joinpath(PUBLISHED_FILE).read_text()
    return yaml.safe_load(text)


def published_names(open_loop: bool = False) -> list[str]:
    """Experiment keys of the paper's Table 3 (or its open-loop table)."""
    return list(_published_data()["open_loop" if open_loop else "closed_loop"])


def published_row(key: str, open_loop: bool = False) -> PublishedRow:
    """The paper's published scores of experiment ``key`` (e.g. ``nominal``)."""
    data = _published_data()
    table = data["open_loop" if open_loop else "closed_loop"]
    if key not in table:
        other = data["closed_loop" if open_loop else "open_loop"]
        hint = (f"; {key!r} is in the {'closed' if open_loop else 'open'}-loop table "
                f"({'drop' if open_loop else 'add'} --open-loop)" if key in other else "")
        raise CompareError(f"no published {'open' if open_loop else 'closed'}-loop experiment {key!r}; "
                           f"choose one of {', '.join(table)}{hint}")
    row = table[key]
    signals = OPEN_LOOP_SIGNALS if open_loop else CLOSED_LOOP_SIGNALS
    return PublishedRow(key, row["label"], {s: row["corr"].get(s) for s in signals},
                        {s: row["nrmse"].get(s) for s in signals}, data["source"])


# ------------------------------------------------------------------ alignment
def trial_offset(flight: FlightData, align: str,
                 threshold_rad: float = metrics.DEFAULT_ALIGN_THRESHOLD_RAD) -> float:
    """Recorded time that becomes t = 0 for ``flight`` (see :data:`ALIGN_MODES`)."""
    if align == "none":
        return 0.0
    if align == "start":
        return float(flight["u"].t[0])
    if align != "theta_ref":
        raise CompareError(f"align must be one of {', '.join(ALIGN_MODES)}, got {align!r}")
    if "theta_ref" not in flight:
        raise CompareError(
            f"{flight.bag}: cannot align on θ_ref: the bag has neither /autopilot/status nor a "
            "closed-loop /pilot/setpoint; record them, or align open-loop flights with "
            "--align start"
        )
    ref = flight["theta_ref"]
    try:
        return metrics.align_at_threshold(ref.t, ref.x, threshold_rad)
    except ValueError as exc:
        raise CompareError(f"{flight.bag}: cannot align on θ_ref ({ref.source}): {exc}") from None


def _grid_index(t: float, dt: float, up: bool) -> int:
    """Index k of the grid point k·dt at/after (up) or at/before t, robust to round-off."""
    x = t / dt
    return int(math.ceil(x - 1e-9)) if up else int(math.floor(x + 1e-9))


def _trial_signal(flight: FlightData, name: str, offset: float, dt: float,
                  cutoff_hz: float, order: int) -> tuple[int, FloatArray]:
    """(first grid index, values on the grid over the trial's own span) of one signal."""
    base = DERIVATIVES.get(name, name)
    s = flight[base]
    t = s.t - offset
    k0, k1 = _grid_index(t[0], dt, up=True), _grid_index(t[-1], dt, up=False)
    if k1 - k0 < 2:
        raise CompareError(f"{flight.bag}: {s.source} spans only {t[-1] - t[0]:.3g} s, fewer than "
                           f"3 samples at {1 / dt:g} Hz; use a longer record or a higher --rate")
    grid = dt * np.arange(k0, k1 + 1)
    values = metrics.resample(t, s.x, grid)
    if name in DERIVATIVES:
        try:
            values = metrics.measured_derivative(grid, values, cutoff_hz=cutoff_hz, order=order)
        except ValueError as exc:
            raise CompareError(f"{flight.bag}: d{base}/dt: {exc}") from None
        # One-sided differences and the filter's edge padding make transients at both ends
        # (≈ 2/cutoff long); they are not flight data, so they leave the trial's span.
        m = int(math.ceil(EDGE_PERIODS / (cutoff_hz * dt) - 1e-9))
        if values.size <= 2 * m + 2:
            raise CompareError(f"{flight.bag}: {s.source} is too short for d{base}/dt: it needs more "
                               f"than {2 * EDGE_PERIODS / cutoff_hz:.3g} s beyond the filter's edge "
                               "transients; use a longer record")
        return k0 + m, values[m:values.size - m]
    return k0, values


# ------------------------------------------------------------------ comparison
def compare_flights(
    measured: Sequence[FlightData],
    simulated: Sequence[FlightData],
    *,
    open_loop: bool = False,
    align: str | None = None,
    rate_hz: float | None = None,
    window: tuple[float, float] | None = None,
    threshold_rad: float = metrics.DEFAULT_ALIGN_THRESHOLD_RAD,
    cutoff_hz: float = metrics.DEFAULT_CUTOFF_HZ,
    order: int = metrics.DEFAULT_ORDER,
    name: str = "this comparison",
    published: str | None = None,
) -> Comparison:
    """Align, resample, average and score two groups of flights (module doc, steps 2–6).

    Args:
        measured, simulated: one or more flights each (repeats of one experiment).
        open_loop: score the open-loop set (§3.6) instead of Table 3's.
        align: one of :data:`ALIGN_MODES`; default ``theta_ref`` (closed loop) or
            ``start`` (open loop).
        rate_hz: common sampling rate; default the coarsest flight-state rate of all trials.
        window: (t0, t1) in aligned time; default the span every trial covers.
        published: key of the paper's row to report alongside (:func:`published_names`).

    Raises:
        CompareError: empty groups, bad options, a trial that cannot be aligned or does
            not cover the window.
    """
    if not measured or not simulated:
        raise CompareError("need at least one measured and one simulated flight")
    align = align or ("start" if open_loop else "theta_ref")
    pub = published_row(published, open_loop) if published else None
    signals = OPEN_LOOP_SIGNALS if open_loop else CLOSED_LOOP_SIGNALS
    flights = list(measured) + list(simulated)
    if rate_hz is None:
        rate_hz = min(f["u"].rate_hz for f in flights)
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise CompareError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    if open_loop and not cutoff_hz < 0.5 * rate_hz:
        raise CompareError(f"rate {rate_hz:g} Hz is too low for the {cutoff_hz:g} Hz derivative "
                           f"filter; use --rate above {2 * cutoff_hz:g} Hz")
    dt = 1.0 / rate_hz
    offsets = [trial_offset(f, align, threshold_rad) for f in flights]

    notes: list[str] = []
    names: list[str] = []
    for s in list(signals) + ([] if open_loop else ["theta_ref"]):
        lacking = [f.bag for f in flights if DERIVATIVES.get(s, s) not in f]
        if lacking:
            notes.append(f"{LABELS[s]}: not in {', '.join(map(str, lacking))}")
        else:
            names.append(s)

    per_trial = [{s: _trial_signal(f, s, off, dt, cutoff_hz, order) for s in names}
                 for f, off in zip(flights, offsets)]
    spans = [(f, s, k0, k0 + v.size - 1) for f, sigs in zip(flights, per_trial)
             for s, (k0, v) in sigs.items()]
    lo, hi = max(sp[2] for sp in spans), min(sp[3] for sp in spans)
    if window is None:
        if hi - lo < 2:
            raise CompareError(
                "the aligned trials do not overlap in time (common span "
                f"{lo * dt:.3g} s to {hi * dt:.3g} s); check that they are repeats of the same "
                "experiment and the alignment")
        k_lo, k_hi = lo, hi
    else:
        t0, t1 = (float(v) for v in window)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise CompareError(f"window must be two finite times T0 < T1, got {window!r}")
        k_lo, k_hi = _grid_index(t0, dt, up=True), _grid_index(t1, dt, up=False)
        if k_hi - k_lo < 2:
            raise CompareError(f"window {t0:g}..{t1:g} s holds fewer than 3 samples at {rate_hz:g} Hz")
        for f, s, a, b in spans:
            if a > k_lo or b < k_hi:
                raise CompareError(
                    f"{f.bag}: {LABELS[s]} covers {a * dt:.3f}..{b * dt:.3f} s (aligned), not "
                    f"the window {t0:g}..{t1:g} s; every trial must cover it: choose a window "
                    f"within {lo * dt:.3f}..{hi * dt:.3f} s (omit --window for that)")
    t = dt * np.arange(k_lo, k_hi + 1)

    def group(fl: Sequence[FlightData], sigs: list[dict], offs: list[float]) -> GroupStats:
        trials = {s: np.vstack([d[s][1][k_lo - d[s][0]:k_hi - d[s][0] + 1] for d in sigs])
                  for s in names}
        mean, std = {}, {}
        for s, arr in trials.items():
            mean[s], std[s] = metrics.mean_and_std(arr)
        return GroupStats(tuple(f.bag for f in fl), tuple(offs), trials, mean, std)

    n = len(measured)
    g_meas = group(measured, per_trial[:n], offsets[:n])
    g_sim = group(simulated, per_trial[n:], offsets[n:])
    scores: dict[str, metrics.SignalScore | None] = {}
    for s in signals:
        if s not in names:
            scores[s] = None
            continue
        try:
            scores[s] = metrics.compare_signals(g_meas.mean, g_sim.mean, [s])[s]
        except ValueError as exc:
            scores[s] = None
            notes.append(f"{LABELS[s]}: no score ({exc})")
    for f in flights:
        notes.extend(f"{f.bag}: {note}" for note in f.notes)
    ref_sources = tuple(sorted({f.theta_ref_source for f in flights if f.theta_ref_source}))
    return Comparison(name, open_loop, align, threshold_rad, float(rate_hz), (float(t[0]), float(t[-1])),
                      t, tuple(signals), g_meas, g_sim, scores, ref_sources, tuple(notes), pub)


def compare_bags(measured: Sequence[str | Path], simulated: Sequence[str | Path], check_crc: bool = True,
                 **options) -> Comparison:
    """:func:`compare_flights` of bags (folders or .mcap files); same options. ``check_crc``:
    refuse a damaged bag (on by default)."""
    return compare_flights([load_flight(b, check_crc) for b in measured],
                           [load_flight(b, check_crc) for b in simulated], **options)


# ------------------------------------------------------------------ tables
def _columns(c: Comparison) -> list[tuple[str, str, str]]:
    """(header, csv name, signal) per column: correlations, then NRMSEs."""
    return ([(f"corr {LABELS[s]}", f"corr_{s}", s) for s in c.signals]
            + [(f"NRMSE {LABELS[s]}", f"nrmse_{s}", s) for s in c.signals])


def _rows(c: Comparison) -> list[tuple[str, str, list[float | None]]]:
    """(experiment, source, values in column order) for this comparison and the published row."""
    ours = ([None if c.scores[s] is None else c.scores[s].corr for s in c.signals]
            + [None if c.scores[s] is None else c.scores[s].nrmse for s in c.signals])
    label = f"{c.name} ({len(c.measured.bags)} measured, {len(c.simulated.bags)} simulated)"
    rows = [(label, "flapping_sil", ours)]
    if c.published is not None:
        p = c.published
        rows.append((f"{p.label} (published)", p.source,
                     [p.corr[s] for s in c.signals] + [p.nrmse[s] for s in c.signals]))
    return rows


def format_score(value: float | None, corr: bool) -> str:
    """As Table 3 prints them: correlations to 2 decimals, NRMSE to 3; "–" for no score."""
    if value is None:
        return "–"
    return f"{value:.2f}" if corr else f"{value:.3f}"


def markdown_table(c: Comparison) -> str:
    """The scores as a Markdown table, columns as in Table 3 (corr 2, NRMSE 3 decimals)."""
    cols = _columns(c)
    lines = ["| experiment | " + " | ".join(h for h, _, _ in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for label, _, values in _rows(c):
        cells = [format_score(v, corr=h.startswith("corr")) for (h, _, _), v in zip(cols, values)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_table(c: Comparison) -> str:
    """The scores as CSV (full precision, empty cell where there is no score)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["experiment", "source", *(name for _, name, _ in _columns(c)), "n_samples"])
    for k, (label, source, values) in enumerate(_rows(c)):
        n = (max((sc.n_samples for sc in c.scores.values() if sc is not None), default="")
             if k == 0 else "")
        writer.writerow([label, source, *("" if v is None else repr(float(v)) for v in values), n])
    return buf.getvalue()


def markdown_report(c: Comparison) -> str:
    """metrics.md: the table plus how it was computed (bags, alignment, time base, notes)."""
    kind = "open-loop (Kajak et al. 2019 §3.6)" if c.open_loop else "closed-loop (Kajak et al. 2019 Table 3)"
    align = {"theta_ref": f"t = 0 where θ_ref first reaches {math.degrees(c.threshold_rad):g}°",
             "start": "t = 0 at each trial's first flight-state sample",
             "none": "times as recorded"}[c.align]
    out = [f"# {c.name}: {kind} comparison", "", markdown_table(c),
           "Correlation coefficient / RMSE normalised by the range of the mean measured signal, "
           "between the mean measured and the mean simulated trial.", "",
           f"- alignment: {align}",
           f"- time base: {c.window[0]:.3f} s to {c.window[1]:.3f} s at {c.rate_hz:g} Hz "
           f"({c.t.size} samples)"]
    if c.align == "theta_ref" and c.theta_ref_sources:
        out.append(f"- θ_ref from: {'; '.join(c.theta_ref_sources)}")
    if c.open_loop:
        out.append("- derivatives: central differences, zero-phase 4th-order Butterworth low-pass "
                   "at 5 Hz, on both groups")
    for title, g in (("measured", c.measured), ("simulated", c.simulated)):
        out.append(f"- {title} ({len(g.bags)}):")
        out.extend(f"  - {b} (t = 0 at {off:.4f} s)" for b, off in zip(g.bags, g.offsets))
    if c.published is not None:
        out.append(f"- published row: {c.published.source}")
    if c.notes:
        out.append("- notes:")
        out.extend(f"  - {n}" for n in c.notes)
    return "\n".join(out) + "\n"


def write_tables(c: Comparison, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``metrics.md`` and ``metrics.csv`` into ``out_dir`` (created if needed)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, cs = out / "metrics.md", out / "metrics.csv"
    md.write_text(markdown_report(c))
    cs.write_text(csv_table(c))
    return md, cs
