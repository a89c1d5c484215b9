"""Identifying the Nimble's model parameters from flight data (Kajak et al. 2019 §3.5).

The paper's two steps, from bags (:func:`flapping_sil.analysis.flight_data.load_flight`:
a recorded SIL flight and a converted measured log alike) or a table:

1. **Drag coefficients b_x, b_z from steady trimmed flights.** At a steady state
   (du/dt = dw/dt = q = dγ/dt = 0) the model's Eq. 12-13 (in FLU, models/nimble.py) leave

       b_x f u = m g sin θ − m du/dt,    b_z f w = T(f) − m g cos θ − m dw/dt,
       T = Σ_pairs (c1 f_i + c2)   (du/dt, dw/dt = 0 in a trim; see below),

   each linear in its coefficient (the paper's "D_x = m g sin θ, D_z = −m g cos θ − T"
   in its own axes): one linear least-squares fit per coefficient over the points, with
   the standard error from its residuals. A bag gives one point per segment of constant
   closed-loop set point at least ``min_hold_s`` long: the means over its last
   ``window_s`` of θ and f, and of u, w — from the mocap's positions when the bag has a
   mocap (the slope at the window's centre of a parabola through them, turned into the
   body axes by the mean θ: what a motion-capture lab measures), else from the flight
   state. The acceleration still left in the window (the parabola's curvature, or the
   slope of u, w) enters the equations as m du/dt, m dw/dt on their right-hand side: w
   settles slowly (m / (b_z f) ≈ 2.5 s) and the z balance is a small difference of large
   forces (b_z f w ≈ 3 % of T), so 0.05 m/s² left over biased b_z by 5 % in a 2 s window
   3 s into a hold (measured) when taken as steady. A window accelerating by more than
   ``max_accel`` is refused: it is no trim.
2. **l_z and I_yy (or any of :data:`FREE_COLUMNS`) by global optimisation** of the
   squared pitch error between the recorded pitch (the mocap's when recorded, else the
   flight state's) and the model driven by the recorded dihedral and flapping frequency
   (:func:`flapping_sil.models.nimble_driven.driven_pitch`), from the recorded state at
   the window's start, over one or many manoeuvres. scipy's differential evolution (the
   paper used particle swarm) searches the box; each generation is one call of the
   parallel kernel per manoeuvre (or chunks of it on a distributed engine, see
   :mod:`flapping_sil.engine.distributed`); a least-squares polish from its best point
   gives the optimum and its Jacobian.
   **Identifiability**: the cost over the box of the first two free parameters (one
   batch) and, from the Gauss-Newton Hessian at the optimum, the standard errors and the
   correlation of the parameters (l_z and I trade against each other along a valley).

Plain numpy/scipy; the report and figure are in :mod:`flapping_sil.cli.identify`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, least_squares

from flapping_sil.analysis.flight_data import FlightData, Series
from flapping_sil.config import ConfigError, load_yaml
from flapping_sil.engine.distributed import Mapper
from flapping_sil.models import nimble
from flapping_sil.models.nimble import NimbleParams
from flapping_sil.models.nimble_driven import driven_pitch

__all__ = ["ALIASES", "DragFit", "FREE_COLUMNS", "FreeParameter", "GlobalFit", "IdentifyError", "Manoeuvre",
           "PitchFit", "PitchProblem", "SteadyFlight", "fit_drag", "fit_pitch", "global_fit", "load_trim_table",
           "manoeuvre_from_flight", "steady_flights_from_flight"]

FloatArray = NDArray[np.float64]

#: NimbleParams fields a pitch manoeuvre can identify, and their column in ``as_array``.
FREE_COLUMNS = {"inertia_yy": nimble.P_INERTIA, "cop_above_com": nimble.P_LZ, "drag_bx": nimble.P_BX,
                "drag_bz": nimble.P_BZ, "mass": nimble.P_MASS, "hinge_to_cop": nimble.P_LW,
                "cop_forward_of_com": nimble.P_X0, "dihedral_correction": nimble.P_CCORR,
                "thrust_c1": nimble.P_C1, "thrust_c2": nimble.P_C2}
#: The paper's symbols (Table 2) for the fields.
ALIASES = {"I_yy": "inertia_yy", "I": "inertia_yy", "l_z": "cop_above_com", "b_x": "drag_bx", "b_z": "drag_bz",
           "m": "mass", "l_w": "hinge_to_cop", "c_corr": "dihedral_correction", "c1": "thrust_c1",
           "c2": "thrust_c2"}
SYMBOLS = {field: symbol for symbol, field in ALIASES.items() if symbol != "I"}


class IdentifyError(ValueError):
    """Flight data that cannot identify what was asked; the message says why and what to do."""


# ------------------------------------------------------------------ drag (step 1)
@dataclass(frozen=True)
class SteadyFlight:
    """One trimmed flight: body velocities [m/s], pitch [rad], frequency per wing pair [Hz],
    the body accelerations left over [m/s²]."""

    u: float
    w: float
    theta: float
    f_left: float
    f_right: float
    source: str
    du_dt: float = 0.0
    dw_dt: float = 0.0

    @property
    def frequency(self) -> float:
        return 0.5 * (self.f_left + self.f_right)


@dataclass(frozen=True)
class DragFit:
    b_x: float
    b_z: float
    b_x_std: float                 # standard errors from the residuals (NaN with one point)
    b_z_std: float
    rms_residual_x: float          # [N]: b_x f u − m (g sin θ − du/dt)
    rms_residual_z: float          # [N]: b_z f w − (T − m (g cos θ + dw/dt))
    points: tuple[SteadyFlight, ...]
    max_speed_ratio: float         # largest |u|/U, |w|/U (U the wing speed): linear drag holds to ≈ 2


def _window(series: Series, t0: float, t1: float) -> tuple[FloatArray, FloatArray]:
    keep = (series.t >= t0) & (series.t <= t1)
    return series.t[keep], series.x[keep]


def _steady_point(flight: FlightData, t0: float, t1: float, max_accel: float) -> SteadyFlight:
    where = f"{flight.bag} [{t0:.2f}, {t1:.2f}] s"
    for name in ("f_left", "f_right"):
        if name not in flight:
            raise IdentifyError(f"{where}: no {name} (the flapping frequency from /actuator_state): a trim needs f")
    if "mocap_x" in flight:
        tt, theta = _window(flight["mocap_theta"], t0, t1)
        tx, x = _window(flight["mocap_x"], t0, t1)
        _, z = _window(flight["mocap_z"], t0, t1)
        how = "mocap positions"
        if tx.size < 10:
            raise IdentifyError(f"{where}: {tx.size} mocap samples in the window; a trim needs at least 10")
        # a parabola through each coordinate: its slope at the centre is the velocity, its
        # curvature the acceleration left in the window
        c = 0.5 * (tx[0] + tx[-1])
        px, pz = np.polyfit(tx - c, x, 2), np.polyfit(tx - c, z, 2)
        th = float(np.mean(theta))
        # world to body: the inverse of models/nimble.py's ẋ = cos θ u + sin θ w, ż = −sin θ u + cos θ w
        u, w = math.cos(th) * px[1] - math.sin(th) * pz[1], math.sin(th) * px[1] + math.cos(th) * pz[1]
        ax, az = 2.0 * px[0], 2.0 * pz[0]
        du, dw = math.cos(th) * ax - math.sin(th) * az, math.sin(th) * ax + math.cos(th) * az
    else:
        tu, us = _window(flight["u"], t0, t1)
        _, ws = _window(flight["w"], t0, t1)
        tt, theta = _window(flight["theta"], t0, t1)
        how = f"flight state ({flight.state_source})"
        if tu.size < 10:
            raise IdentifyError(f"{where}: {tu.size} flight-state samples in the window; a trim needs at least 10")
        du, dw = float(np.polyfit(tu, us, 1)[0]), float(np.polyfit(tu, ws, 1)[0])
        u, w, th = float(np.mean(us)), float(np.mean(ws)), float(np.mean(theta))
    accel = math.hypot(du, dw)
    if accel > max_accel:
        raise IdentifyError(f"{where}: not a steady flight: the speed still changes by {accel:.3f} m/s² "
                            f"(> max_accel {max_accel:g}); take a later or shorter window, or hold the set "
                            "point longer")
    fl = float(np.mean(_window(flight["f_left"], t0, t1)[1]))
    fr = float(np.mean(_window(flight["f_right"], t0, t1)[1]))
    return SteadyFlight(float(u), float(w), th, fl, fr, f"{where} ({how})", float(du), float(dw))


def steady_flights_from_flight(flight: FlightData, window_s: float = 2.0, min_hold_s: float = 4.0,
                               max_accel: float = 0.3) -> list[SteadyFlight]:
    """The trimmed flights of one bag (module doc): the last ``window_s`` of every
    closed-loop set point held ``min_hold_s`` or longer, or of the whole flight when the bag
    has no set points."""
    if not 0.0 < window_s <= min_hold_s:
        raise IdentifyError(f"window_s must be positive and at most min_hold_s ({window_s}, {min_hold_s})")
    end = float(flight["theta"].t[-1])
    if "theta_sp" not in flight:
        return [_steady_point(flight, end - window_s, end, max_accel)]
    sp = flight["theta_sp"]
    changes = np.flatnonzero(np.diff(sp.x) != 0.0) + 1
    starts = np.concatenate([[0], changes])
    ends = np.concatenate([changes, [sp.t.size]])
    points = []
    for a, b in zip(starts, ends):
        t_start = float(sp.t[a])
        t_end = float(sp.t[b]) if b < sp.t.size else min(float(sp.t[-1]), end)
        if t_end - t_start >= min_hold_s and abs(sp.x[a]) > 0.0:   # a hover (θ_sp = 0) holds no drag
            points.append(_steady_point(flight, t_end - window_s, t_end, max_accel))
    if not points:
        raise IdentifyError(f"{flight.bag}: no closed-loop set point other than 0 held {min_hold_s:g} s or longer: "
                            "no trimmed flight (lower --min-hold-s, or fly a pitch held longer)")
    return points


def load_trim_table(path: str | Path) -> list[SteadyFlight]:
    """Trim points from a table: CSV with the header ``u,w,theta_deg,frequency_hz`` or a YAML
    ``points:`` list of mappings with those keys (m/s, m/s, deg, Hz of both wing pairs)."""
    path = Path(path)
    src = str(path)
    keys = ("u", "w", "theta_deg", "frequency_hz")
    if path.suffix.lower() == ".csv":
        try:
            with path.open(newline="", encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
        except FileNotFoundError:
            raise ConfigError(src, "", "file not found") from None
    else:
        data = load_yaml(path)
        rows = data.get("points")
        if set(data) != {"points"} or not isinstance(rows, list):
            raise ConfigError(src, "points", "a trim table is a mapping with one key, points: a list of "
                                             "{u, w, theta_deg, frequency_hz}")
    points = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or set(row) != set(keys):
            raise ConfigError(src, f"points[{i}]", f"needs exactly the keys {', '.join(keys)}")
        try:
            u, w, theta_deg, f = (float(row[k]) for k in keys)
        except (TypeError, ValueError):
            raise ConfigError(src, f"points[{i}]", "every value must be a number") from None
        if not all(math.isfinite(v) for v in (u, w, theta_deg, f)) or f <= 0.0:
            raise ConfigError(src, f"points[{i}]", "values must be finite and the frequency positive")
        points.append(SteadyFlight(u, w, math.radians(theta_deg), f, f, f"{src} row {i + 1}"))
    if not points:
        raise ConfigError(src, "points", "the table is empty")
    return points


def fit_drag(points: Sequence[SteadyFlight], params: NimbleParams) -> DragFit:
    """b_x and b_z by linear least squares over the trim points (module doc, step 1); the
    mass, thrust fit and gravity from ``params``."""
    if not points:
        raise IdentifyError("no trim points to fit")
    m, g = params.mass, params.gravity
    f = np.array([p.frequency for p in points])
    u = np.array([p.u for p in points])
    w = np.array([p.w for p in points])
    th = np.array([p.theta for p in points])
    du = np.array([p.du_dt for p in points])
    dw = np.array([p.dw_dt for p in points])
    thrust = np.array([max(params.thrust_c1 * p.f_left + params.thrust_c2, 0.0)
                       + max(params.thrust_c1 * p.f_right + params.thrust_c2, 0.0) for p in points])
    fits = []
    for regressor, target, name in ((f * u, m * (g * np.sin(th) - du), "u"),
                                    (f * w, thrust - m * (g * np.cos(th) + dw), "w")):
        ss = float(regressor @ regressor)
        if ss < 1e-12:
            raise IdentifyError(f"every trim point has f·{name} = 0 (hover): it holds no information on the "
                                f"drag along {name}; fly trims at speed")
        b = float(regressor @ target) / ss
        resid = b * regressor - target
        dof = len(points) - 1
        std = math.sqrt(float(resid @ resid) / dof / ss) if dof > 0 else math.nan
        fits.append((b, std, math.sqrt(float(np.mean(resid ** 2)))))
    wing_speed = np.array([params.wing_speed(p.frequency) for p in points])
    ratio = float(np.max(np.maximum(np.abs(u), np.abs(w)) / wing_speed))
    return DragFit(fits[0][0], fits[1][0], fits[0][1], fits[1][1], fits[0][2], fits[1][2], tuple(points), ratio)


# ------------------------------------------------------------ l_z, I (step 2)
@dataclass(frozen=True)
class Manoeuvre:
    """One recorded manoeuvre: the driving inputs on their sample times, the start state,
    the measured pitch."""

    source: str
    t: FloatArray               # (K,) actuator-state sample times
    inputs: FloatArray          # (K, 4): models/nimble_driven.DRIVEN_INPUTS
    x0: FloatArray              # (x, z, u, w, θ, q) at t[0]
    theta_t: FloatArray         # measured pitch times, inside [t[0], t[-1]]
    theta: FloatArray
    theta_source: str

    def simulate(self, params: FloatArray) -> FloatArray:
        """The model's pitch at the measured times, per parameter row."""
        sim = driven_pitch(params, self.t, self.inputs, self.x0)
        i = np.clip(np.searchsorted(self.t, self.theta_t, side="right") - 1, 0, self.t.size - 2)
        frac = (self.theta_t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return sim[:, i] * (1.0 - frac) + sim[:, i + 1] * frac


def manoeuvre_from_flight(flight: FlightData, window: tuple[float, float] | None = None) -> Manoeuvre:
    """A manoeuvre from a bag's flight over ``window`` [s of the bag's stamps] (default: all)."""
    for name in ("gamma", "f_left", "f_right"):
        if name not in flight:
            raise IdentifyError(f"{flight.bag}: no {name} (from /actuator_state): the model is driven by the "
                                "recorded dihedral and flapping frequency")
    gamma = flight["gamma"]
    t0, t1 = window if window is not None else (float(gamma.t[0]), float(gamma.t[-1]))
    if not t1 > t0:
        raise IdentifyError(f"window [{t0}, {t1}] s is empty")
    t, g = _window(gamma, t0, t1)
    if t.size < 10:
        raise IdentifyError(f"{flight.bag}: {t.size} actuator samples in [{t0}, {t1}] s; a manoeuvre needs at least 10")
    rate = (np.interp(t, flight["gamma_rate"].t, flight["gamma_rate"].x) if "gamma_rate" in flight
            else np.gradient(g, t))
    inputs = np.stack([g, rate, np.interp(t, flight["f_left"].t, flight["f_left"].x),
                       np.interp(t, flight["f_right"].t, flight["f_right"].x)], axis=1)
    x0 = np.array([0.0, 0.0] + [float(np.interp(t[0], flight[n].t, flight[n].x)) for n in ("u", "w", "theta", "q")])
    measured = flight["mocap_theta"] if "mocap_theta" in flight else flight["theta"]
    keep = (measured.t >= t[0]) & (measured.t <= t[-1])
    if np.count_nonzero(keep) < 10:
        raise IdentifyError(f"{flight.bag}: fewer than 10 pitch samples ({measured.source}) in the window")
    return Manoeuvre(f"{flight.bag} [{t[0]:.2f}, {t[-1]:.2f}] s", t, inputs, x0, measured.t[keep],
                     measured.x[keep], measured.source)


@dataclass(frozen=True)
class FreeParameter:
    name: str                   # a NimbleParams field (FREE_COLUMNS) or its symbol (ALIASES)
    lo: float
    hi: float

    @property
    def field(self) -> str:
        return ALIASES.get(self.name, self.name)

    def validate(self) -> None:
        if self.field not in FREE_COLUMNS:
            raise IdentifyError(f"cannot identify {self.name!r} from pitch manoeuvres; choose from "
                                f"{', '.join(sorted(set(FREE_COLUMNS) | set(ALIASES)))}")
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise IdentifyError(f"{self.name}: the search range [{self.lo}, {self.hi}] must be finite and increasing")


def _chunk_costs(manoeuvres: Sequence[Manoeuvre], rows: FloatArray) -> FloatArray:
    """Sum of squared pitch errors and sample count over the manoeuvres, per parameter row."""
    sse = np.zeros(rows.shape[0])
    for man in manoeuvres:
        sse += np.sum((man.simulate(rows) - man.theta) ** 2, axis=1)
    return sse


class PitchProblem:
    """The pitch-error cost of parameter vectors over the manoeuvres (module doc, step 2).
    ``mapper(fn, chunks)`` evaluates chunks of candidates: the default runs them here (the
    kernel is parallel over this machine's cores); a distributed engine's runs them there."""

    def __init__(self, manoeuvres: Sequence[Manoeuvre], base: NimbleParams, free: Sequence[FreeParameter],
                 mapper: Mapper | None = None, chunks: int = 1) -> None:
        if not manoeuvres:
            raise IdentifyError("no manoeuvres to fit")
        if not free:
            raise IdentifyError("no free parameter")
        for p in free:
            p.validate()
        if len({p.field for p in free}) != len(free):
            raise IdentifyError("a parameter is free twice")
        self.manoeuvres = tuple(manoeuvres)
        self.base = base
        self.free = tuple(free)
        self.columns = [FREE_COLUMNS[p.field] for p in free]
        self.samples = sum(m.theta.size for m in manoeuvres)
        self.mapper = mapper
        self.chunks = max(1, chunks)
        self.evaluations = 0

    def rows(self, values: FloatArray) -> FloatArray:
        """Parameter arrays (layout NimbleParams.as_array) for candidates ``values`` (S, D)."""
        rows = np.repeat(self.base.as_array()[None, :], values.shape[0], axis=0)
        rows[:, self.columns] = values
        return rows

    def cost(self, values: FloatArray) -> FloatArray:
        """Mean squared pitch error [rad²] of candidates ``values`` (S, D); non-finite → inf."""
        values = np.atleast_2d(values)
        rows = self.rows(values)
        self.evaluations += rows.shape[0]
        if self.mapper is None:
            sse = _chunk_costs(self.manoeuvres, rows)
        else:
            parts = np.array_split(rows, min(self.chunks, rows.shape[0]))
            sse = np.concatenate(self.mapper(_chunk_costs, [(self.manoeuvres, part) for part in parts]))
        return np.where(np.isfinite(sse), sse / self.samples, np.inf)

    def residuals(self, values: FloatArray) -> FloatArray:
        rows = self.rows(np.atleast_2d(values))
        self.evaluations += 1
        return np.concatenate([m.simulate(rows)[0] - m.theta for m in self.manoeuvres])


@dataclass(frozen=True)
class PitchFit:
    names: tuple[str, ...]           # NimbleParams fields
    values: tuple[float, ...]
    std: tuple[float, ...]           # standard errors (Gauss-Newton, residual variance)
    correlation: FloatArray          # (D, D)
    rms_deg: float                   # pitch error at the optimum
    start_rms_deg: float             # with the base parameters
    evaluations: int
    generations: int
    landscape: tuple[FloatArray, FloatArray, FloatArray] | None   # first two params' grids, cost (rad²)
    manoeuvres: tuple[str, ...]

    def params(self, base: NimbleParams) -> NimbleParams:
        return dataclasses.replace(base, **dict(zip(self.names, self.values)))


@dataclass(frozen=True)
class GlobalFit:
    """What :func:`global_fit` finds: the values, standard errors (Gauss-Newton, residual
    variance), correlation, residual RMS at the optimum and at the start, the search's size
    and the cost over the first two parameters' box (None with fewer)."""

    values: FloatArray
    std: FloatArray
    correlation: FloatArray
    rms: float
    start_rms: float
    evaluations: int
    generations: int
    landscape: tuple[FloatArray, FloatArray, FloatArray] | None


def global_fit(problem, bounds: Sequence[tuple[float, float]], start: FloatArray, seed: int = 0,
               generations: int = 30, population: int = 10, landscape_points: int = 21) -> GlobalFit:
    """Differential evolution over ``bounds`` (``population`` × D candidates a generation,
    each generation one ``problem.cost(values (S, D))`` call, seeded), polished by least
    squares on ``problem.residuals(values (D,))``; the identifiability figures at the
    optimum; ``start``: the values the search starts from, for the report."""
    de = differential_evolution(lambda x: problem.cost(x.T), bounds,   # vectorised: x is (D, S)
                                seed=seed, maxiter=generations, popsize=population,
                                vectorized=True, updating="deferred", polish=False, tol=1e-8)
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    scale = hi - lo
    polished = least_squares(lambda z: problem.residuals(lo + z * scale), (de.x - lo) / scale,
                             bounds=(0.0, 1.0), x_scale="jac", xtol=1e-12, ftol=1e-12)
    best = lo + polished.x * scale
    if problem.cost(best[None])[0] > de.fun:          # the polish cannot lose the search's best
        best = de.x
    resid = problem.residuals(best)
    n, d = resid.size, best.size
    jac = polished.jac / scale                        # d residual / d parameter
    sigma2 = float(resid @ resid) / max(n - d, 1)
    try:
        cov = sigma2 * np.linalg.inv(jac.T @ jac)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        corr = cov / np.outer(std, std)
    except np.linalg.LinAlgError:                     # a parameter the data do not see
        std = np.full(d, np.inf)
        corr = np.full((d, d), np.nan)
    start_cost = problem.cost(np.asarray(start, dtype=float)[None])[0]
    grid = None
    if d >= 2 and landscape_points >= 2:
        a = np.linspace(bounds[0][0], bounds[0][1], landscape_points)
        b = np.linspace(bounds[1][0], bounds[1][1], landscape_points)
        aa, bb = np.meshgrid(a, b, indexing="ij")
        values = np.repeat(best[None, :], aa.size, axis=0)
        values[:, 0], values[:, 1] = aa.ravel(), bb.ravel()
        grid = (a, b, problem.cost(values).reshape(aa.shape))
    return GlobalFit(best, std, corr, math.sqrt(float(resid @ resid) / n), math.sqrt(start_cost),
                     problem.evaluations, int(de.nit), grid)


def fit_pitch(problem: PitchProblem, seed: int = 0, generations: int = 30, population: int = 10,
              landscape_points: int = 21) -> PitchFit:
    """The free parameters minimising the pitch error (module doc, step 2): :func:`global_fit`."""
    fit = global_fit(problem, [(p.lo, p.hi) for p in problem.free], problem.base.as_array()[problem.columns],
                     seed, generations, population, landscape_points)
    return PitchFit(tuple(p.field for p in problem.free), tuple(float(v) for v in fit.values),
                    tuple(float(s) for s in fit.std), fit.correlation, math.degrees(fit.rms),
                    math.degrees(fit.start_rms), fit.evaluations, fit.generations, fit.landscape,
                    tuple(m.source for m in problem.manoeuvres))

