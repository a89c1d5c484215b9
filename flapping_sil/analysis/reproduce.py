"""Reproduction of Kajak et al. 2019 §4 (and the open-loop manoeuvres of §3.6): numerics.

Every scenario is flown with its repeats (seeded initial-condition, timing and sensor
variation, :func:`flapping_sil.engine.scenario.build_runs`). Per variant:

- trials are aligned — closed loop where θ_ref first reaches 10° (§4.3), open loop at
  the first change of a set point (the pilot's command, whose timing varies per repeat) —
  and resampled onto one time base (:mod:`flapping_sil.analysis.response`);
- per-repeat response figures (peak pitch, settling, forward speed reached, overshoot,
  ...) become mean ± std over the repeats;
- repeat-to-repeat agreement is scored with the paper's own metrics: Pearson correlation
  and range-normalised RMSE of each repeat against the mean of the others (§3.6).

:func:`sweep_dihedral_correction` flies one closed-loop scenario for several c_corr of
Eq. 17 and explains each outcome with the steady state the PD loop can hold
(:func:`pd_equilibrium`) and the linearised closed loop there and in level flight.

Plain numpy/scipy (no rclpy, no plotting): figures and the report are in
:mod:`flapping_sil.cli.reproduce`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy import optimize
from scipy.signal import find_peaks

from flapping_sil.analysis import metrics, response
from flapping_sil.analysis.linearise import SaturatedTrimError, closed_loop_matrix, damping_ratio
from flapping_sil.analysis.stability import stability_map
from flapping_sil.analysis.trim import TrimError, TrimPoint, steady_flight_trim
from flapping_sil.engine.batch import RunSpec, simulate
from flapping_sil.engine.results import Results
from flapping_sil.engine.scenario import Scenario, Variant, build_runs
from flapping_sil.engine.setpoints import MODE_OPEN_LOOP
from flapping_sil.models.nimble import NimbleParams

__all__ = ["ALIGNED_SIGNALS", "DragTrim", "Equilibrium", "drag_model_trims", "ReproduceError", "ScenarioResult", "Stat", "SweepPoint",
           "VariantResult", "open_loop_response", "with_dihedral_correction", "pd_equilibrium", "run_scenario", "step_response",
           "sweep_dihedral_correction"]

#: Signals kept on the aligned time base (for figures and repeatability).
ALIGNED_SIGNALS = ("theta", "theta_ref", "q", "u", "w", "z", "dihedral", "y_dihedral_effective", "freq_left")
#: Signals whose repeat-to-repeat agreement is scored (Table 3's).
SCORED_SIGNALS = ("u", "w", "q", "theta")
#: Aligned window starts this long before t = 0 [s].
BEFORE_S = 0.5
#: θ within this band of its end-of-hold value counts as settled.
SETTLE_BAND_RAD = math.radians(2.0)
#: Mean |q| over the last ``END_WINDOW_S`` of a hold below this: "still" at the end.
END_WINDOW_S = 0.25
#: A θ swing must have this prominence to count as an oscillation peak.
PEAK_PROMINENCE_RAD = math.radians(1.0)
MIN_REPEATS = 2


class ReproduceError(ValueError):
    """A scenario or sweep that cannot be reproduced as asked; the message says why."""


@dataclass(frozen=True)
class Stat:
    """Mean ± sample std of one figure over the repeats (NaN values left out)."""

    mean: float
    std: float
    values: tuple[float, ...]

    @classmethod
    def of(cls, values: Sequence[float]) -> "Stat":
        arr = np.asarray(values, dtype=float)
        ok = arr[np.isfinite(arr)]
        mean = float(ok.mean()) if ok.size else math.nan
        std = float(ok.std(ddof=1)) if ok.size > 1 else (0.0 if ok.size else math.nan)
        return cls(mean, std, tuple(float(v) for v in arr))


@dataclass(frozen=True)
class VariantResult:
    """One variant of a scenario over its repeats."""

    scenario: str
    variant: str
    closed_loop: bool
    alignment: str                        # what t = 0 is
    run_indices: tuple[int, ...]          # rows of ScenarioResult.results
    graph_runs: tuple[int, ...]           # the same runs' index for `flapping-sil run --run`
    metrics: Mapping[str, Stat]
    repeatability: Mapping[str, Mapping[str, float]]   # signal -> corr, nrmse
    aligned: response.AlignedTrials


@dataclass(frozen=True)
class ScenarioResult:
    scenario: Scenario
    runs: tuple[RunSpec, ...]
    results: Results
    variants: tuple[VariantResult, ...]
    wall_s: float


def run_scenario(scenario: Scenario, repeats: int | None = None) -> ScenarioResult:
    """Fly every variant × repeat of ``scenario`` and summarise each variant."""
    count = scenario.repeats.count if repeats is None else repeats
    if count < MIN_REPEATS:
        raise ReproduceError(f"{scenario.name}: {count} repeat(s); mean ± std and repeat-to-repeat scores "
                             f"need at least {MIN_REPEATS} (the paper flew ≥ 5)")
    runs = build_runs(scenario, repeats=count)
    wall = time.perf_counter()
    results = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
    wall = time.perf_counter() - wall
    variants = []
    for vi, variant in enumerate(scenario.variants):
        rows = tuple(i for i, m in enumerate(results.metadata) if m["variant"] == variant.name)
        graph_runs = tuple(vi * scenario.repeats.count + results.metadata[i]["repeat"] for i in rows)
        variants.append(summarise(scenario.name, variant.name, results, rows, graph_runs))
    return ScenarioResult(scenario, tuple(runs), results, tuple(variants), wall)


def summarise(scenario: str, variant: str, results: Results, rows: Sequence[int],
              graph_runs: Sequence[int] = ()) -> VariantResult:
    """Align the runs ``rows`` of ``results``, score their agreement, collect their figures."""
    trials = [results.run(i) for i in rows]
    for i, trial in zip(rows, trials):
        bad = [n for n in ("theta", "u", "w", "q") if not np.all(np.isfinite(trial[n]))]
        if bad:
            raise ReproduceError(f"{scenario}/{variant} run {i}: {', '.join(bad)} became non-finite (the "
                                 "simulation diverged); check the variant's parameters")
    # a closed-loop step response needs a pitch step (the climb holds θ_sp = 0 throughout)
    closed_loop = all(np.all(t["mode"] != MODE_OPEN_LOOP) and np.any(np.diff(t["pitch_sp"]) != 0) for t in trials)
    dt = float(results.time[1] - results.time[0])
    if closed_loop:
        offsets = [metrics.align_at_threshold(t["time"], t["theta_ref"]) for t in trials]
        alignment = "where θ_ref first reaches 10° (Kajak et al. 2019 §4.3)"
        per_repeat = [step_response(t, t0) for t, t0 in zip(trials, offsets)]
    else:
        held = [not _commands_change(t) for t in trials]
        offsets = [float(t["time"][0]) if h else first_command_change(t) for t, h in zip(trials, held)]
        alignment = ("at the start (the set point is held throughout)" if all(held)
                     else "at the first change of a pilot command")
        per_repeat = [open_loop_response(t, t0) for t, t0 in zip(trials, offsets)]
    # the window every trial covers, so the mean ± std is over all repeats everywhere
    before = min(BEFORE_S, *(t0 - float(t["time"][0]) for t, t0 in zip(trials, offsets)))
    after = min(float(t["time"][-1]) - t0 for t, t0 in zip(trials, offsets))
    aligned = align_at(trials, offsets, ALIGNED_SIGNALS, dt, before, after)
    figures = {k: Stat.of([r[k] for r in per_repeat]) for k in per_repeat[0]}
    return VariantResult(scenario, variant, closed_loop, alignment, tuple(rows), tuple(graph_runs),
                         figures, agreement(aligned, SCORED_SIGNALS), aligned)


def align_at(trials: Sequence[Mapping[str, np.ndarray]], offsets: Sequence[float], names: Sequence[str],
             dt: float, before: float, after: float) -> response.AlignedTrials:
    """Resample every trial onto [−before, after] around its own t = 0 (``offsets``)."""
    t_common = np.arange(-before, after + 0.5 * dt, dt)
    t_common = t_common[(t_common >= -before - 1e-12) & (t_common <= after + 1e-12)]
    out = {n: np.vstack([metrics.resample(t["time"] - t0, t[n], t_common) for t, t0 in zip(trials, offsets)])
           for n in names}
    return response.AlignedTrials(t_common, out)


def agreement(aligned: response.AlignedTrials, names: Sequence[str]) -> dict[str, dict[str, float]]:
    """Corr / NRMSE of each repeat against the mean of the others, averaged (NaN where a
    signal has no variation to score)."""
    scores: dict[str, dict[str, float]] = {}
    for name in names:
        single = response.AlignedTrials(aligned.time, {name: aligned.signals[name]})
        try:
            scores[name] = response.repeatability(single, [name])[name]
        except ValueError:
            scores[name] = {"corr": math.nan, "nrmse": math.nan}
    return scores


def _step_window(pitch_sp: np.ndarray) -> tuple[int, int]:
    changes = np.flatnonzero(np.diff(pitch_sp) != 0)
    if changes.size == 0:
        raise ReproduceError("the pitch set point never changes: no step to measure")
    k0 = int(changes[0]) + 1
    k1 = int(changes[1]) + 1 if changes.size > 1 else len(pitch_sp)
    return k0, k1


def step_response(trial: Mapping[str, np.ndarray], t0: float) -> dict[str, float]:
    """Figures of a closed-loop trial's first pitch step, held until the set point next
    changes; times from ``t0`` (the alignment point), angles in degrees."""
    t, theta, u, q = trial["time"], trial["theta"], trial["u"], trial["q"]
    k0, k1 = _step_window(trial["pitch_sp"])
    start, target = float(trial["pitch_sp"][k0 - 1]), float(trial["pitch_sp"][k0])
    step = target - start
    hold = slice(k0, k1)
    peak_i = k0 + int(np.argmax((theta[hold] - start) * np.sign(step)))
    end = k1 - 1
    settled_from = _settled_from(theta[hold], theta[end], SETTLE_BAND_RAD)
    dt = float(t[1] - t[0])
    n_end = max(1, int(round(END_WINDOW_S / dt)))
    basic = response.step_metrics(t[k0 - 1:k1], theta[k0 - 1:k1], trial["theta_ref"][k0 - 1:k1],
                                  trial["pitch_sp"][k0 - 1:k1], u[k0 - 1:k1])
    peaks, _ = find_peaks(np.sign(step) * theta[hold], prominence=PEAK_PROMINENCE_RAD)
    troughs, _ = find_peaks(-np.sign(step) * theta[hold], prominence=PEAK_PROMINENCE_RAD)
    return {
        "theta_peak_deg": math.degrees(theta[peak_i]),
        "t_peak_s": float(t[peak_i] - t0),
        "overshoot_pct": basic.overshoot_pct,
        "rise_time_s": basic.rise_time_s,
        "theta_end_deg": math.degrees(theta[end]),
        "error_end_deg": math.degrees(target - theta[end]),
        "settling_time_s": float(t[k0 + settled_from] - t0) if settled_from is not None else math.nan,
        "end_rate_deg_s": math.degrees(float(np.mean(np.abs(q[end - n_end + 1:end + 1])))),
        "swings": float(len(peaks) + len(troughs)),
        "u_end": float(u[end]),
        "u_max": float(np.max(u[hold])),
        "z_change_m": float(trial["z"][end] - trial["z"][k0]),
        "tracking_rmse_deg": basic.tracking_rmse_deg,
        "saturated_pct": 100.0 * float(np.mean(trial["cmd_saturated"][hold] != 0)),
        "hold_s": float(t[end] - t[k0]),
    }


def _settled_from(x: np.ndarray, final: float, band: float) -> int | None:
    """First index after which ``x`` stays within ``band`` of ``final`` (None: never)."""
    outside = np.flatnonzero(np.abs(x - final) > band)
    if outside.size == 0:
        return 0
    i = int(outside[-1]) + 1
    return i if i < x.size else None


def _commands_change(trial: Mapping[str, np.ndarray]) -> bool:
    return any(np.any(trial[n] != trial[n][0]) for n in ("pitch_sp", "dihedral_sp", "freq_sp", "mode"))


def first_command_change(trial: Mapping[str, np.ndarray]) -> float:
    """Time of the first tick at which any pilot set point differs from the first one."""
    changed = np.zeros(len(trial["time"]), dtype=bool)
    for name in ("pitch_sp", "dihedral_sp", "freq_sp", "mode"):
        changed |= trial[name] != trial[name][0]
    if not np.any(changed):
        raise ReproduceError("no pilot command ever changes: nothing to align an open-loop trial on")
    return float(trial["time"][int(np.argmax(changed))])


def open_loop_response(trial: Mapping[str, np.ndarray], t0: float) -> dict[str, float]:
    """Figures of an open-loop manoeuvre (angles in degrees, times from ``t0``); with a
    return to closed loop after an open-loop phase (the flip's recapture), also the
    pitch turned when the autopilot took over and where it ended."""
    t, theta, u = trial["time"], trial["theta"], trial["u"]
    dt = float(t[1] - t[0])
    out = {
        "theta_max_deg": math.degrees(float(np.max(theta))),
        "t_theta_max_s": float(t[int(np.argmax(theta))] - t0),
        "theta_min_deg": math.degrees(float(np.min(theta))),
        "theta_final_deg": math.degrees(float(theta[-1])),
        "u_max": float(np.max(u)),
        "u_min": float(np.min(u)),
        "z_max_m": float(np.max(trial["z"]) - trial["z"][0]),
        "z_final_m": float(trial["z"][-1] - trial["z"][0]),
        "x_final_m": float(trial["x"][-1] - trial["x"][0]),
    }
    mode = trial["mode"]
    back = np.flatnonzero((mode[1:] != MODE_OPEN_LOOP) & (mode[:-1] == MODE_OPEN_LOOP)) + 1
    if back.size:
        k = int(back[-1])
        gyro_pitch = float(theta[0] + np.sum(trial["gyro_y"][:k + 1]) * dt)  # what the pilot's switch integrates
        out.update({"t_recapture_s": float(t[k] - t0), "theta_recapture_deg": math.degrees(float(theta[k])),
                    "gyro_pitch_recapture_deg": math.degrees(gyro_pitch),
                    "theta_error_final_deg": math.degrees(float(trial["pitch_sp"][-1] - theta[-1]))})
    return out


# ---------------------------------------------------------------- the c_corr sweep
@dataclass(frozen=True)
class Equilibrium:
    """The steady flight a PD pitch loop without integrator can hold at a set point
    (frequency fixed): the servo dihedral the trim needs equals K_P (θ_sp − θ)."""

    pitch_sp: float           # rad
    trim: TrimPoint           # the steady flight (speed, climb rate, pitch, servo and effective dihedral)
    max_real: float           # largest real part of the linearised closed loop there [1/s]
    least_damping: float      # damping ratio of its least damped mode
    least_omega: float        # |λ| of that mode [rad/s]


def pd_equilibrium(params: NimbleParams, pitch_sp: float, kp: float, kd: float, frequency: float,
                   max_speed: float = 8.0, n: int = 161) -> Equilibrium | None:
    """Steady flight at flapping ``frequency`` held by the PD at ``pitch_sp`` (θ_ref = θ_sp,
    q = 0, so γ_servo = K_P (θ_sp − θ), within the servo limit), with its linearised
    stability; None if no steady flight on 0..``max_speed`` m/s satisfies it."""
    limit = math.radians(params.dihedral_limit_deg)

    def trim_at(speed: float, guess: TrimPoint | None) -> TrimPoint:
        try:
            return steady_flight_trim(params, speed, frequency, guess)
        except TrimError:
            if guess is None:
                raise
            return steady_flight_trim(params, speed, frequency)

    def held(trim: TrimPoint) -> float:     # zero where the PD holds this trim
        return trim.dihedral - float(np.clip(kp * (pitch_sp - trim.pitch), -limit, limit))

    def gap(speed: float, guess: TrimPoint | None = None) -> float:
        return held(trim_at(speed, guess))

    # along the speeds, each trim starts from the last one found (continuation)
    speeds = np.linspace(0.0, max_speed, n)
    values, trims = [], []
    last: TrimPoint | None = None
    for v in speeds:
        try:
            trim = trim_at(float(v), last)
            last = trim
            values.append(held(trim))
        except TrimError:
            values.append(math.nan)
        trims.append(last)
    root = None
    for i in range(len(speeds) - 1):
        a, b = values[i], values[i + 1]
        if math.isfinite(a) and math.isfinite(b) and a * b <= 0.0:
            root = (optimize.brentq(gap, float(speeds[i]), float(speeds[i + 1]), args=(trims[i],), xtol=1e-10)
                    if a != b else speeds[i])
            guess = trims[i]
            break
    if root is None:
        return None
    trim = trim_at(float(root), guess)
    try:
        eig = np.linalg.eigvals(closed_loop_matrix(params, trim, kp, kd))
    except SaturatedTrimError:
        return Equilibrium(pitch_sp, trim, math.nan, math.nan, math.nan)
    zeta = damping_ratio(eig)
    i = int(np.nanargmin(np.where(np.abs(eig.imag) > 1e-9, zeta, np.inf))) if np.any(np.abs(eig.imag) > 1e-9) \
        else int(np.argmax(eig.real))
    return Equilibrium(pitch_sp, trim, float(np.max(eig.real)), float(zeta[i]), float(abs(eig[i])))


@dataclass(frozen=True)
class SweepPoint:
    c_corr: float                  # s/m
    variant: VariantResult         # the flown repeats
    equilibrium: Equilibrium | None
    level_max_real: float          # max over speeds of max Re λ, level-flight map at the flown gains [1/s]
    level_speeds: tuple[float, float]   # speed range (m/s) of that map with a usable trim


def with_dihedral_correction(scenario: Scenario, c_corr: float) -> Scenario:
    """``scenario`` reduced to its first variant, with c_corr (``dihedral_correction``, Eq. 17)
    set to ``c_corr`` [s/m]; the variant index stays 0, so the seeds do not change."""
    if not (math.isfinite(c_corr) and -1.0 <= c_corr <= 1.0):
        raise ReproduceError(f"c_corr {c_corr!r} s/m is outside the parameter's range [-1, 1]")
    base = scenario.variants[0]
    variant = Variant(f"c_corr={c_corr:+g}", {**base.plant_overrides, "dihedral_correction": float(c_corr)},
                      base.autopilot_overrides, base.configuration)
    return dataclasses.replace(scenario, variants=(variant,))


def sweep_dihedral_correction(scenario: Scenario, values: Sequence[float], repeats: int | None = None,
                              speeds: Sequence[float] = tuple(np.linspace(0.0, 4.0, 17))) -> list[SweepPoint]:
    """Fly ``scenario``'s first variant with c_corr (``dihedral_correction``) set to each
    value — the same seeds for every value, so only c_corr differs — and explain each."""
    if not values:
        raise ReproduceError("no c_corr values to sweep")
    points = []
    for c in values:
        result = run_scenario(with_dihedral_correction(scenario, c), repeats)
        vr = result.variants[0]
        if not vr.closed_loop:
            raise ReproduceError(f"{scenario.name} is not a closed-loop scenario: the c_corr sweep needs a pitch step")
        run = result.runs[0]
        params = run.plant.record
        pd = run.autopilot.pd
        k0, _ = _step_window(np.asarray(run.setpoints["pitch_sp"]))
        eq = pd_equilibrium(params, float(run.setpoints["pitch_sp"][k0]), pd.kp, pd.kd,
                            float(run.setpoints["freq_sp"][k0]))
        smap = stability_map(params, np.asarray(speeds, dtype=float), [pd.kd], kp=pd.kp)
        ok = ~smap.trim_failed
        level = float(np.nanmax(smap.max_real)) if ok.any() else math.nan
        span = (float(smap.speeds[ok].min()), float(smap.speeds[ok].max())) if ok.any() else (math.nan, math.nan)
        points.append(SweepPoint(float(c), vr, eq, level, span))
    return points


@dataclass(frozen=True)
class DragTrim:
    """Steady flight a PD loop holds at one pitch set point, with one drag model."""

    pitch_sp: float            # rad
    drag_model: str
    equilibrium: Equilibrium | None
    u_ratio: float             # |u| / U, U = Φ f R (§3.1)
    w_ratio: float


def drag_model_trims(params: NimbleParams, pitch_sps: Sequence[float], kp: float, kd: float,
                     frequency: float, models: Sequence[str] = ("linear", "quasi_steady"),
                     max_speed: float = 15.0) -> list[DragTrim]:
    """:func:`pd_equilibrium` at each set point (rad) for each drag model, with where the
    steady flight sits against the wing speed."""
    out = []
    u_wing = params.wing_speed(frequency)
    for model in models:
        p = dataclasses.replace(params, drag_model=model)
        for sp in pitch_sps:
            eq = pd_equilibrium(p, float(sp), kp, kd, frequency, max_speed=max_speed, n=301)
            ratios = (abs(eq.trim.u) / u_wing, abs(eq.trim.w) / u_wing) if eq else (math.nan, math.nan)
            out.append(DragTrim(float(sp), model, eq, *ratios))
    return out
