"""The paper's claims about its own model and flights, as executable checks.

Kajak et al. 2019 say in words what their model does in each experiment (§3.6, §4.4,
§4.6). Each :class:`Claim` here keeps the sentence it comes from, the scenario it needs
(``config/scenarios/<name>.yaml``), the figure computed from the batch engine and the
tolerance, with why that tolerance where the paper gives no number. :func:`check` flies
what the claims need and returns one :class:`Verdict` per claim.

A claim is a measurement of a parameter set against published observations: the test
suite checks this machinery and the physics, ``flapping-sil claims`` is the measurement,
and the calibration of c_corr (:func:`sweep`) uses it to find where every claim holds.

Time windows: a closed-loop step is the first change of the pitch set point; its *hold*
lasts until the next change. Figures are means over the scenario's repeats.

Plain numpy/scipy (no rclpy, no plotting).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.signal import find_peaks

from flapping_sil.analysis.linearise import closed_loop_matrix
from flapping_sil.analysis.trim import hover_trim
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.scenario import Scenario, build_runs, load_scenario, merge
from flapping_sil.models.nimble import NimbleParams, hover_frequency
from flapping_sil.paths import resolve

__all__ = ["CLAIMS", "Calibration", "Claim", "ClaimError", "Flights", "SweepPoint", "Verdict", "calibrate", "check", "sweep"]

#: The scenarios of §3.6, flown with the open-loop parameter set; every other scenario a
#: claim names flies the closed-loop set, which ``--params`` replaces.
OPEN_LOOP_SCENARIOS = ("open_loop_pitch", "open_loop_climb", "open_loop_flip")
#: Prominence of a θ extremum that counts as a swing of the response.
SWING_PROMINENCE_DEG = 1.0


class ClaimError(ValueError):
    """A claim cannot be evaluated (a scenario lacks what it needs); the message says why."""


@dataclass(frozen=True)
class Trial:
    """One flown repeat: its signals (SI, radians) and the tick indices of its first step."""

    signals: Mapping[str, np.ndarray]
    k0: int             # first tick of the first step (-1 without one)
    k1: int             # first tick after its hold

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def dt(self) -> float:
        t = self.signals["time"]
        return float(t[1] - t[0])

    def window(self, start_s: float, end_s: float | None = None) -> slice:
        """Ticks from ``start_s`` after the step until ``end_s`` after it (or the hold's end);
        negative times reach back before the step."""
        end = self.k1 if end_s is None else min(self.k1, self.k0 + int(round(end_s / self.dt)))
        return slice(max(0, self.k0 + int(round(start_s / self.dt))), end)

    def hold_fraction(self, first: float, last: float = 1.0) -> slice:
        """The part [first, last) of the hold, as fractions of its length."""
        n = self.k1 - self.k0
        return slice(self.k0 + int(first * n), self.k0 + int(last * n))


class Flights:
    """Flies scenarios on demand, once each, with the parameter set under test.

    ``closed_loop_params`` replaces the closed-loop set of every §4 scenario (each
    variant's own overrides and the battery configurations still apply on top);
    ``overrides`` are plant keys set in every §4 scenario (e.g. ``dihedral_correction``),
    ``autopilot_overrides`` autopilot keys merged under each variant's own (e.g.
    ``attitude_source``).
    """

    def __init__(self, closed_loop_params: NimbleParams | None = None,
                 overrides: Mapping[str, Any] | None = None, repeats: int | None = None,
                 scenario_dir: str | Path | None = None,
                 autopilot_overrides: Mapping[str, Any] | None = None) -> None:
        self.closed_loop_params = closed_loop_params
        self.overrides = dict(overrides or {})
        self.autopilot_overrides = dict(autopilot_overrides or {})
        self.repeats = repeats
        self.scenario_dir = scenario_dir
        self._flown: dict[str, dict[str, list[Trial]]] = {}
        self._scenarios: dict[str, Scenario] = {}

    def scenario(self, name: str) -> Scenario:
        """The scenario ``name`` as this parameter set flies it."""
        if name not in self._scenarios:
            path = (Path(self.scenario_dir) / f"{name}.yaml" if self.scenario_dir
                    else resolve(f"scenarios/{name}.yaml"))
            sc = load_scenario(path)
            if name not in OPEN_LOOP_SCENARIOS:
                if self.closed_loop_params is not None:
                    sc = dataclasses.replace(sc, plant_params=self.closed_loop_params)
                if self.overrides:
                    sc = dataclasses.replace(sc, plant_params=dataclasses.replace(sc.plant_params, **self.overrides))
                if self.autopilot_overrides:
                    sc = dataclasses.replace(sc, autopilot_data=merge(sc.autopilot_data, self.autopilot_overrides))
            self._scenarios[name] = sc
        return self._scenarios[name]

    @property
    def params(self) -> NimbleParams:
        """The closed-loop parameter set under test (balanced robot)."""
        return self.scenario("step_30_nominal").plant_params

    def trials(self, name: str, variant: str | None = None) -> list[Trial]:
        """Every repeat of ``variant`` (default: the first) of scenario ``name``."""
        if name not in self._flown:
            sc = self.scenario(name)
            runs = build_runs(sc, repeats=self.repeats)
            res = simulate(runs, sc.n_ticks, sc.settings(), progress=False)
            flown: dict[str, list[Trial]] = {v.name: [] for v in sc.variants}
            for i, meta in enumerate(res.metadata):
                sig = res.run(i)
                changes = np.flatnonzero(np.diff(sig["pitch_sp"]) != 0)
                k0 = int(changes[0]) + 1 if changes.size else -1
                k1 = int(changes[1]) + 1 if changes.size > 1 else len(sig["time"])
                flown[meta["variant"]].append(Trial(sig, k0, k1))
            self._flown[name] = flown
        flown = self._flown[name]
        key = next(iter(flown)) if variant is None else variant
        if key not in flown:
            raise ClaimError(f"scenario {name} has no variant {key!r} (it has {', '.join(flown)})")
        return flown[key]


@dataclass(frozen=True)
class Verdict:
    claim: "Claim"
    value: float          # the figure compared with the tolerance
    passed: bool
    shown: str            # the figure (and what else decided) as the table shows it


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    paper: str            # the paper's sentence
    scenarios: tuple[str, ...]
    metric: str           # what is computed
    tolerance: str        # what passes, and why
    measure: Callable[[Flights], tuple[float, bool, str]]

    def evaluate(self, flights: Flights) -> Verdict:
        value, passed, shown = self.measure(flights)
        return Verdict(self, float(value), bool(passed and math.isfinite(value)), shown)


# ---------------------------------------------------------------- per-trial figures
def _deg(x: float) -> float:
    return math.degrees(float(x))


def mean_over(trials: Sequence[Trial], figure: Callable[[Trial], float]) -> float:
    """Mean of a per-trial figure over the repeats."""
    return float(np.mean([figure(t) for t in trials]))


def hold_pitch_deg(t: Trial) -> float:
    """Mean θ over the second half of the step's hold (the response has settled there or
    drifts only with the speed still building)."""
    return _deg(np.mean(t["theta"][t.hold_fraction(0.5)]))


def pre_step_pitch_deg(t: Trial) -> float:
    """Mean θ over the last 0.5 s before the step (the zero set point held)."""
    return _deg(np.mean(t["theta"][t.window(-0.5, 0.0)]))


def pre_step_speed(t: Trial) -> float:
    return float(np.mean(t["u"][t.window(-0.5, 0.0)]))


def step_size_deg(t: Trial) -> float:
    return _deg(t["pitch_sp"][t.k0] - t["pitch_sp"][t.k0 - 1])


def response_time_s(t: Trial, fraction: float = 0.9) -> float:
    """Time from the step until θ first reaches ``fraction`` of the step (NaN: never)."""
    start = t["pitch_sp"][t.k0 - 1]
    target = start + fraction * (t["pitch_sp"][t.k0] - start)
    hold = t["theta"][t.k0:t.k1]
    reached = np.flatnonzero((hold - target) * np.sign(t["pitch_sp"][t.k0] - start) >= 0.0)
    return float(reached[0] * t.dt) if reached.size else math.nan


def swings(t: Trial) -> int:
    """Prominent extrema (≥ 1°) of θ during the hold: 1 for a response that peaks once."""
    hold = np.degrees(t["theta"][t.k0:t.k1])
    peaks, _ = find_peaks(hold, prominence=SWING_PROMINENCE_DEG)
    troughs, _ = find_peaks(-hold, prominence=SWING_PROMINENCE_DEG)
    return int(len(peaks) + len(troughs))


def overshoot_deg(t: Trial) -> float:
    """Largest θ beyond the set point during the hold."""
    return _deg(np.max(t["theta"][t.k0:t.k1]) - t["pitch_sp"][t.k0])


def oscillation(t: Trial, start_s: float, end_s: float) -> tuple[float, float]:
    """(half peak-to-peak amplitude [deg], frequency [Hz] from upward mean crossings) of θ
    from ``start_s`` to ``end_s`` after the step; frequency NaN without two crossings."""
    theta = np.degrees(t["theta"][t.window(start_s, end_s)])
    amp = 0.5 * float(np.ptp(theta))
    detrended = theta - theta.mean()
    ups = np.flatnonzero((detrended[:-1] < 0.0) & (detrended[1:] >= 0.0))
    freq = (len(ups) - 1) / ((ups[-1] - ups[0]) * t.dt) if len(ups) >= 2 else math.nan
    return amp, float(freq)


def _check_window(trials: Sequence[Trial], name: str, needed_s: float) -> None:
    hold = min(t.k1 - t.k0 for t in trials) * trials[0].dt
    if trials[0].k0 < 0 or hold < needed_s - 1e-9:
        raise ClaimError(f"{name}: the claim measures {needed_s:g} s of the step's hold, the scenario "
                         f"holds it {hold:.2f} s")


# ---------------------------------------------------------------- the claims
def _hover_frequency(f: Flights) -> tuple[float, bool, str]:
    hz = hover_frequency(f.params)
    return hz, abs(hz - 17.0) <= 0.5, f"{hz:.2f} Hz"


def _hover_holds(variant: str, kd_factor_text: str) -> Callable[[Flights], tuple[float, bool, str]]:
    def measure(f: Flights) -> tuple[float, bool, str]:
        trials = f.trials("hover_hold", variant)
        worst = max(_deg(np.max(np.abs(t["theta"][-int(1.0 / t.dt):]))) for t in trials)
        sc = f.scenario("hover_hold")
        runs = build_runs(sc, repeats=1)
        run = next(r for r in runs if r.metadata["variant"] == variant)
        pd = run.autopilot.pd
        eig = np.linalg.eigvals(closed_loop_matrix(run.plant.record, hover_trim(run.plant.record), pd.kp, pd.kd))
        max_real = float(np.max(eig.real))
        return worst, worst <= 1.0 and max_real < 0.0, \
            f"max |θ| {worst:.2f}° over the last 1 s; linearised max Re λ {max_real:.2f} /s ({kd_factor_text})"
    return measure


# Table 3, NRMSE θ of the balanced steps (simulation against flight).
STEP_NRMSE_THETA = {15: 0.076, 30: 0.050, 45: 0.032, 60: 0.040}
STEP_SCENARIOS = {15: "step_15", 30: "step_30_nominal", 45: "step_45", 60: "step_60"}


def step_tolerance_deg(step_deg: int) -> float:
    """2 × NRMSE θ (Table 3) × the step: a pitch offset e held over the second half of a
    trial gives NRMSE ≥ e / (√2 · range) against a flight that reaches its set point;
    2 instead of √2 leaves room for the flights' own small offset, which is not published."""
    return 2.0 * STEP_NRMSE_THETA[step_deg] * step_deg


def _step_tracks(step: int) -> Callable[[Flights], tuple[float, bool, str]]:
    def measure(f: Flights) -> tuple[float, bool, str]:
        trials = f.trials(STEP_SCENARIOS[step])
        _check_window(trials, STEP_SCENARIOS[step], 1.0)
        err = mean_over(trials, hold_pitch_deg) - step
        tol = step_tolerance_deg(step)
        return err, abs(err) <= tol, f"θ − θ_sp = {err:+.1f}° (|·| ≤ {tol:.1f}°)"
    return measure


#: "validated ... for air speeds from near-hover flight up to 3.5 m/s" (abstract, §5: "∼3.5").
FASTEST_VALIDATION_SPEED = 3.5
SPEED_MARGIN = 1.1


def _speed_trend(f: Flights) -> tuple[float, bool, str]:
    ends, tops = [], []
    for step in sorted(STEP_SCENARIOS):
        trials = f.trials(STEP_SCENARIOS[step])
        ends.append(mean_over(trials, lambda t: float(t["u"][t.k1 - 1])))
        tops.append(mean_over(trials, lambda t: float(np.max(t["u"][t.k0:t.k1]))))
    rising = all(b > a for a, b in zip(ends, ends[1:]))
    top = max(tops)
    bound = SPEED_MARGIN * FASTEST_VALIDATION_SPEED
    return top, rising and top <= bound, \
        (f"u at the end of the hold {', '.join(f'{e:.2f}' for e in ends)} m/s (15→60°: "
         f"{'rising' if rising else 'not rising'}); fastest u {top:.2f} m/s (≤ {bound:.2f})")


def _front_heavy_at_zero(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("configurations_30", "front_heavy")
    _check_window(trials, "configurations_30", 0.0)
    theta = mean_over(trials, pre_step_pitch_deg)
    u = mean_over(trials, pre_step_speed)
    return theta, 1.0 <= theta <= 15.0 and u >= 0.1, f"θ {theta:+.1f}°, u {u:+.2f} m/s at θ_sp = 0"


def _front_heavy_after_step(f: Flights) -> tuple[float, bool, str]:
    bias = mean_over(f.trials("configurations_30", "front_heavy"), hold_pitch_deg) - \
        mean_over(f.trials("configurations_30", "balanced"), hold_pitch_deg)
    return bias, bias >= 1.0, f"θ(front heavy) − θ(balanced) = {bias:+.1f}° in the hold"


def _bottom_heavy(f: Flights) -> tuple[float, bool, str]:
    bottom = mean_over(f.trials("configurations_30", "bottom_heavy"), hold_pitch_deg)
    balanced = mean_over(f.trials("configurations_30", "balanced"), hold_pitch_deg)
    return bottom, bottom <= 29.0 and bottom < balanced, \
        f"θ {bottom:.1f}° in the hold (balanced {balanced:.1f}°)"


def _lower_kp(f: Flights) -> tuple[float, bool, str]:
    nominal, lower = f.trials("gains_kp_30", "kp_nominal"), f.trials("gains_kp_30", "kp_lower")
    t_nom, t_low = mean_over(nominal, response_time_s), mean_over(lower, response_time_s)
    s_nom, s_low = mean_over(nominal, swings), mean_over(lower, swings)
    return t_low - t_nom, t_low > t_nom and s_low <= 1.0 and s_low < s_nom, \
        (f"t_90 {t_low:.3f} s vs {t_nom:.3f} s nominal; swings {s_low:.1f} vs {s_nom:.1f}")


def _higher_kp(f: Flights) -> tuple[float, bool, str]:
    s_nom = mean_over(f.trials("gains_kp_30", "kp_nominal"), swings)
    s_hi = mean_over(f.trials("gains_kp_30", "kp_higher"), swings)
    return s_hi - s_nom, s_hi > s_nom, f"swings {s_hi:.1f} vs {s_nom:.1f} nominal"


def _lower_kd(f: Flights) -> tuple[float, bool, str]:
    over = [mean_over(f.trials("gains_kd_30", v), overshoot_deg) for v in ("kd_nominal", "kd_lower", "kd_even_lower")]
    return over[1] - over[0], over[0] < over[1] < over[2], \
        f"overshoot {over[0]:.1f}° / {over[1]:.1f}° / {over[2]:.1f}° (K_D nominal / lower / even lower)"


# §4.6: the oscillation is measured after the transient, in two 4 s windows.
EARLY_WINDOW_S = (4.0, 8.0)
LATE_WINDOW_S = (8.0, 12.0)


def _fast_forward_oscillates(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("fast_forward_70", "kd_nominal")
    _check_window(trials, "fast_forward_70", LATE_WINDOW_S[1])
    early = [oscillation(t, *EARLY_WINDOW_S) for t in trials]
    late = [oscillation(t, *LATE_WINDOW_S) for t in trials]
    amp_early = float(np.mean([a for a, _ in early]))
    amp = float(np.mean([a for a, _ in late]))
    freqs = [fr for _, fr in early + late if math.isfinite(fr)]
    freq = float(np.mean(freqs)) if freqs else math.nan
    sustained = amp >= 0.7 * amp_early
    ok = sustained and 15.0 <= amp <= 60.0 and 0.5 <= freq <= 2.0
    return amp, ok, (f"amplitude {amp:.0f}° ({'sustained' if sustained else 'decaying'}: {amp_early:.0f}° "
                     f"4 s earlier), {freq:.2f} Hz")


def _fast_forward_stable(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("fast_forward_70", "kd_2p5x")
    _check_window(trials, "fast_forward_70", LATE_WINDOW_S[1])
    amp = float(np.mean([oscillation(t, *LATE_WINDOW_S)[0] for t in trials]))
    theta = mean_over(trials, lambda t: _deg(np.mean(t["theta"][t.window(*LATE_WINDOW_S)])))
    speed = mean_over(trials, lambda t: float(np.mean(np.hypot(t["u"], t["w"])[t.window(*LATE_WINDOW_S)])))
    return theta, amp <= 2.0 and abs(theta - 52.0) <= 5.0, \
        f"θ_ss {theta:.1f}°, amplitude {amp:.1f}°, speed {speed:.1f} m/s"


def _ol_pitch(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("open_loop_pitch")
    first = [_first_open_loop_steps(t) for t in trials]
    qdot_fwd = float(np.mean([a for a, _, _ in first]))
    qdot_back = float(np.mean([b for _, b, _ in first]))
    u_gain = float(np.mean([c for _, _, c in first]))
    return u_gain, qdot_fwd > 0.0 and qdot_back < 0.0 and u_gain > 0.0, \
        (f"dq/dt {qdot_fwd:+.0f} then {qdot_back:+.0f} deg/s² after the ±dihedral steps; "
         f"u gained {u_gain:+.2f} m/s during the forward step")


def _first_open_loop_steps(t: Trial) -> tuple[float, float, float]:
    """Mean dq/dt over 0.1 s after the first and second dihedral command changes [deg/s²],
    and the forward speed gained over the first one."""
    changes = np.flatnonzero(np.diff(t["dihedral_sp"]) != 0) + 1
    if changes.size < 2:
        raise ClaimError("open_loop_pitch needs two dihedral steps")
    n = int(round(0.1 / t.dt))
    q = t["q"]
    rate = [_deg((q[k + n] - q[k]) / (n * t.dt)) for k in changes[:2]]
    return rate[0], rate[1], float(t["u"][changes[1]] - t["u"][changes[0]])


def _ol_climb(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("open_loop_climb")
    rises, tilts = [], []
    for t in trials:
        changes = np.flatnonzero(np.diff(t["freq_sp"]) != 0) + 1
        k0, k1 = int(changes[0]), int(changes[1])
        rises.append(float(t["z"][k1] - t["z"][k0]))
        tilts.append(_deg(np.max(np.abs(t["theta"][k0:k1]))))
    rise, tilt = float(np.mean(rises)), float(np.mean(tilts))
    return rise, rise >= 0.2 and tilt <= 10.0, f"climbs {rise:.2f} m at the raised frequency, |θ| ≤ {tilt:.1f}°"


def _ol_flip(f: Flights) -> tuple[float, bool, str]:
    trials = f.trials("open_loop_flip")
    ends, turns = [], []
    for t in trials:
        mode = t["mode"]
        back = np.flatnonzero((mode[1:] == 0.0) & (mode[:-1] != 0.0)) + 1
        if back.size == 0:
            raise ClaimError("open_loop_flip never returns to closed loop")
        k = int(back[-1])
        turns.append(_deg(t["theta"][0] + np.sum(t["gyro_y"][:k + 1]) * t.dt))
        ends.append(_deg(t["theta"][-1]))
    end, turn = float(np.mean(ends)), float(np.mean(turns))
    return end, abs(turn - 270.0) <= 10.0 and abs(end - 360.0) <= 30.0, \
        f"recaptured at ∫q = {turn:.0f}°, ends at θ = {end:.0f}°"


CLAIMS: tuple[Claim, ...] = (
    Claim("hover_trim_frequency", "§3.6, §4.3, Table 1",
          "a flapping frequency resulting into thrust force that is equal to the vehicle weight (inverse of "
          "(15)) was used in the simulations; Table 1: flapping frequency (hover) 17 Hz",
          ("step_30_nominal",), "f with T(f) = m g (Eq. 15)",
          "17 ± 0.5 Hz (Table 1 gives whole hertz)", _hover_frequency),
    Claim("hover_holds", "§4.3",
          "starting at a near-hover condition, i.e. with zero attitude set point and a throttle set point that "
          "resulted in zero vertical acceleration",
          ("hover_hold",), "max |θ| over the last 1 s of 4 s at θ_sp = 0 from a 3° disturbance; linearised "
          "closed loop at hover", "≤ 1° and every eigenvalue in the left half-plane (our bound)",
          _hover_holds("kd_nominal", "nominal gains")),
    Claim("ol_pitch_manoeuvre", "§3.6",
          "a maneuver where the vehicle quickly transitions from hover to forward flight and returns back to hover "
          "... all state derivatives and even the dihedral angle follow their expected trends well",
          ("open_loop_pitch",), "dq/dt over 0.1 s after the +6° and −6° dihedral steps; u gained in the first",
          "forward pitch acceleration, then backward, and forward speed gained (signs only: the recorded "
          "inputs are not published)", _ol_pitch),
    Claim("ol_climb", "§3.6",
          "a maneuver where the vehicle starts a vertical climb and returns back to hover ... especially for the "
          "excited degrees of freedom ẇ and f",
          ("open_loop_climb",), "height gained and largest |θ| while the frequency is raised",
          "≥ 0.2 m climbed (20 Hz for 1.5 s), |θ| ≤ 10° (a vertical climb)", _ol_climb),
    Claim("ol_flip", "§3.6",
          "return to the closed loop stabilization once the pitch rotation, monitored by integrating the pitch "
          "rate, approaches 270 degrees ... a 360-degree pitch flip",
          ("open_loop_flip",), "∫q when the autopilot takes over; θ at the end",
          "∫q within 10° of 270°, θ_end within 30° of 360° (upright again; 'fairly well')", _ol_flip),
    *(Claim(f"step_{s}_tracks", "§4.4, Table 3",
            "In general, the simulation is in a very good agreement with the experimental results "
            f"(Table 3, step {s}°: corr θ ≥ 0.97, NRMSE θ {STEP_NRMSE_THETA[s]})",
            (STEP_SCENARIOS[s],), "mean θ over the second half of the 2 s hold, minus the set point",
            f"|·| ≤ 2 × NRMSE θ × {s}° = {step_tolerance_deg(s):.1f}° (step_tolerance_deg)", _step_tracks(s))
      for s in sorted(STEP_SCENARIOS)),
    Claim("steps_speed_under_predicted", "§4.4, abstract",
          "The horizontal body speed component u is predicted less well by the model, which also under-predicts "
          "its steady state value, but the trends remain well captured; validated ... for air speeds from "
          "near-hover flight up to 3.5 m/s",
          tuple(STEP_SCENARIOS.values()), "u at the end of each hold (15→60°); the fastest u of any step",
          "u rises with the set point; fastest u ≤ 1.1 × 3.5 m/s (under the fastest flight, '∼3.5')",
          _speed_trend),
    Claim("front_heavy_forward_at_zero", "§4.4",
          "a notable steady state error is present in the nose heavy configuration, where the vehicle is pitched "
          "slightly forward (and as a result flies forward) even with a zero attitude command",
          ("configurations_30",), "mean θ and u over the last 0.5 s before the step",
          "1° ≤ θ ≤ 15° ('notable', 'slightly') and u ≥ 0.1 m/s", _front_heavy_at_zero),
    Claim("front_heavy_bias_after_step", "§4.4",
          "Similar positive bias in the pitch angle is observed after the step, compared to the balanced "
          "configuration", ("configurations_30",), "hold θ, front heavy minus balanced", "≥ +1°",
          _front_heavy_after_step),
    Claim("bottom_heavy_under_reaches", "§4.4",
          "The bottom heavy configuration, on the other hand, has trouble to reach the 30° reference",
          ("configurations_30",), "hold θ of the bottom-heavy robot", "≤ 29° and below the balanced robot's",
          _bottom_heavy),
    Claim("lower_kp_slower_overdamped", "§4.4",
          "longer response times and over-damped response character for lower gains",
          ("gains_kp_30",), "time to 90 % of the step and swings of θ in the hold, 0.5 × K_P vs nominal",
          "slower, and at most one extremum (no oscillation) and fewer than nominal", _lower_kp),
    Claim("higher_kp_more_oscillation", "§4.4",
          "more apparent higher order oscillation for larger gains", ("gains_kp_30",),
          "swings of θ in the hold, 1.5 × K_P vs nominal", "more than nominal", _higher_kp),
    Claim("lower_kd_less_damped", "§4.4",
          "lowering the rate gains results in a less damped response and vice-versa", ("gains_kd_30",),
          "overshoot of θ beyond the set point, K_D nominal / 0.6× / 0.3×", "strictly increasing",
          _lower_kd),
    Claim("fast_forward_kd_nominal_oscillates", "§4.6",
          "a divergent pitch oscillation with an amplitude of approximately ~30° and a frequency of ~1 Hz would "
          "develop ... the simulation does predict pitch oscillation of similar magnitude and frequency",
          ("fast_forward_70",), "θ amplitude (half peak-to-peak) 8-12 s into the 70° hold at 22 Hz, vs 4-8 s; "
          "frequency", "sustained (≥ 0.7 × the earlier amplitude), 15-60° and 0.5-2 Hz (within 2× of "
          "'~30°' and '~1 Hz')", _fast_forward_oscillates),
    Claim("fast_forward_kd_2p5x_stable", "§4.6",
          "In simulation, we could stabilize the robot by increasing the rate feedback gain by a factor of 2.5 "
          "... the steady state prediction of the model (θSS = 52°)",
          ("fast_forward_70",), "θ amplitude and mean θ 8-12 s into the 70° hold, 2.5 × K_D",
          "amplitude ≤ 2°, θ_ss within 5° of 52°", _fast_forward_stable),
    Claim("kd_2p5x_stabilises_hover", "§4.6",
          "The gains adjusted for high speed flight still stabilize the robot at hover, although with a slightly "
          "worse performance", ("hover_hold",), "as hover_holds, with 2.5 × K_D",
          "≤ 1° and every eigenvalue in the left half-plane", _hover_holds("kd_2p5x", "2.5 × K_D")),
)


def check(flights: Flights, ids: Sequence[str] | None = None) -> list[Verdict]:
    """Evaluate the claims ``ids`` (default: all) on ``flights``."""
    known = {c.id: c for c in CLAIMS}
    unknown = [i for i in (ids or ()) if i not in known]
    if unknown:
        raise ClaimError(f"unknown claim {unknown[0]!r}; the claims are: {', '.join(known)}")
    return [known[i].evaluate(flights) for i in (ids or known)]


@dataclass(frozen=True)
class SweepPoint:
    c_corr: float
    verdicts: tuple[Verdict, ...]

    @property
    def passed(self) -> bool:
        return all(v.passed for v in self.verdicts)

    @property
    def objective(self) -> float:
        """RMS over the four pitch steps of |θ − θ_sp| / tolerance (Table 3's agreement)."""
        errs = [v.value / step_tolerance_deg(int(v.claim.id.split("_")[1]))
                for v in self.verdicts if v.claim.id.endswith("_tracks")]
        return float(np.sqrt(np.mean(np.square(errs))))


def sweep(values: Sequence[float], closed_loop_params: NimbleParams | None = None,
          repeats: int | None = None, overrides: Mapping[str, Any] | None = None,
          autopilot_overrides: Mapping[str, Any] | None = None) -> list[SweepPoint]:
    """Every claim at each c_corr (``dihedral_correction``) in ``values``, all else equal
    (``overrides``/``autopilot_overrides``: another reading, as in :class:`Flights`)."""
    points = []
    for c in values:
        flights = Flights(closed_loop_params, {**(overrides or {}), "dihedral_correction": float(c)}, repeats,
                          autopilot_overrides=autopilot_overrides)
        points.append(SweepPoint(float(c), tuple(check(flights))))
    return points


@dataclass(frozen=True)
class Calibration:
    """c_corr identified against the claims: the admissible interval (every claim passes,
    on the grid) and, inside it, the value that minimises :attr:`SweepPoint.objective`."""

    points: tuple[SweepPoint, ...]
    admissible: tuple[float, float] | None
    best: float | None


def calibrate(values: Sequence[float], closed_loop_params: NimbleParams | None = None,
              repeats: int | None = None, overrides: Mapping[str, Any] | None = None,
              autopilot_overrides: Mapping[str, Any] | None = None) -> Calibration:
    """Sweep c_corr over ``values`` and identify it (see :class:`Calibration`)."""
    values = sorted(float(v) for v in values)
    if not values:
        raise ClaimError("no c_corr values to calibrate over")
    points = tuple(sweep(values, closed_loop_params, repeats, overrides, autopilot_overrides))
    ok = [p for p in points if p.passed]
    if not ok:
        return Calibration(points, None, None)
    best = min(ok, key=lambda p: (p.objective, abs(p.c_corr)))
    return Calibration(points, (ok[0].c_corr, ok[-1].c_corr), best.c_corr)
