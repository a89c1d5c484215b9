"""The claims, the c_corr calibration, the other readings and the drag models, as sections
of docs/reproduction.md (``flapping-sil reproduce``). Numbers from
:mod:`flapping_sil.analysis.claims` and :mod:`flapping_sil.analysis.reproduce`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from flapping_sil.analysis.claims import STEP_SCENARIOS, Calibration, Flights, Verdict, calibrate, check
from flapping_sil.analysis.reproduce import drag_model_trims
from flapping_sil.models.nimble import hover_frequency, load_params
from flapping_sil.paths import config_dir

#: c_corr grid of the calibration: the whole plausible range, and finely around the result.
COARSE_GRID = tuple(np.round(np.arange(-0.05, 0.2001, 0.01), 4))
FINE_GRID = tuple(np.round(np.arange(0.085, 0.1051, 0.001), 4))
#: Grid for re-identifying c_corr under each other reading.
READING_GRID = tuple(np.round(np.arange(0.05, 0.1501, 0.004), 4))
#: (name, plant overrides, autopilot overrides) of the readings we had to infer.
READINGS = (
    ("shipped: ±18° dihedral, motion-capture attitude, linear drag", {}, {}),
    ("±25° dihedral (servo range ±9600 pprz read as ±25°, SI gains as printed)",
     {"dihedral_limit_deg": 25.0}, {"pd": {"cmd_max": math.radians(25.0)}}),
    ("±30° dihedral (as above)", {"dihedral_limit_deg": 30.0}, {"pd": {"cmd_max": math.radians(30.0)}}),
    ("on-board attitude estimate instead of motion capture (the real robot's source)", {},
     {"attitude_source": "estimator"}),
    ("quasi-steady drag beyond U (docs/model.md §11)", {"drag_model": "quasi_steady"}, {}),
)
TRIM_SET_POINTS_DEG = (15, 30, 45, 60, 70)
#: §4.6, flown with 2.5 × K_D at full throttle: "the speed of 6.7 m/s", "θSS ∼ 70°".
FLOWN_70 = {"speed": 6.7, "theta": 70.0}


def _cell(v: Verdict) -> str:
    return f"{v.shown.replace('|', '/')} — {'pass' if v.passed else '**FAIL**'}"


def _plot_calibration(cal: Calibration, n_claims: int, path: Path) -> Path:
    c = np.array([p.c_corr for p in cal.points])
    passed = np.array([sum(v.passed for v in p.verdicts) for p in cal.points])
    obj = np.array([p.objective for p in cal.points])
    fig, (a, b) = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True, layout="constrained")
    a.plot(c, passed, "o-", ms=3)
    a.axhline(n_claims, color="k", lw=0.8, ls=":")
    a.set_ylabel("claims passing")
    b.semilogy(c, obj, "o-", ms=3, color="tab:red")
    b.set_ylabel("objective: RMS |θ − θ_sp| / tol\nover the four steps")
    b.set_xlabel("c_corr [s/m]  (γ = γ_servo + c_corr u, u forward, γ > 0 wings back)")
    for ax in (a, b):
        if cal.admissible:
            ax.axvspan(*cal.admissible, color="tab:green", alpha=0.25, lw=0)
        ax.axvline(0.175, color="0.4", ls="--", lw=1)
    a.set_title("c_corr against the paper's claims (green: every claim passes; dashed: Table 2's 0.175)",
                fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _interval(cal: Calibration) -> str:
    if cal.admissible is None:
        return "none on the grid"
    lo, hi = cal.admissible
    return f"[{lo:.3f}, {hi:.3f}] s/m, best {cal.best:.3f}"


def claims_sections(figures: Path, figures_rel: str, repeats: int | None = None) -> tuple[list[str], dict[str, Any]]:
    """The report's sections on claims, calibration, readings and drag; and a summary."""
    shipped = load_params(config_dir() / "nimble" / "closed_loop.yaml")
    table2 = load_params(config_dir() / "nimble" / "closed_loop_table2.yaml")
    flights = Flights(shipped, repeats=repeats)
    ours, theirs = check(flights), check(Flights(table2, repeats=repeats))
    n = len(ours)
    cal = calibrate(sorted(set(COARSE_GRID) | set(FINE_GRID)), shipped, repeats)
    _plot_calibration(cal, n, figures / "c_corr_calibration.png")
    L = ["## The paper's claims", "",
         "Every sentence in which Kajak et al. 2019 say what their model or their robot does, as a check "
         "(`flapping_sil/analysis/claims.py`; `flapping-sil claims [--params FILE] [--json]`, exit 1 if one fails). "
         "Where the paper gives no number the tolerance says what we chose and why. Shipped set: Table 2's CL "
         f"column with c_corr = {shipped.dihedral_correction:g} s/m (calibrated below); Table 2 literal: the same "
         "with c_corr = 0.175 s/m (`config/nimble/closed_loop_table2.yaml`).", "",
         f"**{sum(v.passed for v in ours)} of {n} claims pass with the shipped set, "
         f"{sum(v.passed for v in theirs)} of {n} with Table 2's literal set.**", "",
         "| claim | paper | shipped set | Table 2 literal | tolerance |", "|---|---|---|---|---|"]
    for a, b in zip(ours, theirs):
        paper = f"{a.claim.section}: “{a.claim.paper}”".replace("|", "/")
        L.append(f"| `{a.claim.id}` | {paper} | {_cell(a)} | {_cell(b)} | {a.claim.tolerance.replace('|', '/')} |")
    below = [p for p in cal.points if cal.admissible and p.c_corr < cal.admissible[0]]
    above = [p for p in cal.points if cal.admissible and p.c_corr > cal.admissible[1]]
    zero = min(cal.points, key=lambda p: abs(p.c_corr))
    edge = {name: [v.claim.id for v in pts[idx].verdicts if not v.passed] if pts else []
            for name, pts, idx in (("below", below, -1), ("above", above, 0))}
    L += ["", "## Calibrating c_corr (Eq. 17)", "",
          "Eq. 17, γ = γ_sim + c_corr u, gives c_corr = 0.175 s/m but neither the sign convention of u nor of γ. "
          "Read with u forward and γ > 0 wings back (docs/model.md), +0.175 feeds forward speed into more forward "
          "pitch more than twice as strongly as the pendulum moment opposes it, and the nominal 30° step settles "
          "near 55°: none of the paper's tracking claims can hold. So c_corr is identified here against the "
          "paper's own observations — the claims above — with everything else at Table 2's values:", "",
          f"- grid: {len(cal.points)} values from {cal.points[0].c_corr:g} to {cal.points[-1].c_corr:g} s/m "
          "(0.01 apart, 0.001 around the result), each flying every claim's scenario with the same seeds;",
          "- admissible: every claim passes; objective inside it: the RMS over the four pitch steps of "
          "|θ − θ_sp| divided by that step's tolerance (Table 3's 'very good agreement' is the claim the "
          "parameter moves most);",
          f"- result: **admissible interval {_interval(cal)}**; shipped c_corr = {shipped.dihedral_correction:g} s/m. "
          f"Just below the interval fails {', '.join(edge['below']) or '–'}; just above, "
          f"{', '.join(edge['above']) or '–'}. The sign is positive with our axes: at c_corr = "
          f"{zero.c_corr:g} {sum(not v.passed for v in zero.verdicts)} claims fail "
          f"({', '.join(v.claim.id for v in zero.verdicts if not v.passed)}).", "",
          f"![c_corr calibration]({figures_rel}/c_corr_calibration.png)", "",
          "This is an identification of one ambiguous parameter against published observations, not a fit to "
          "flight data: the interval is narrow because the steps pull in opposite directions (15° and 30° "
          "want less c_corr, 60° more), which a one-parameter correction cannot fully satisfy. The flight data "
          "(docs/published-data.md) would settle it: the paper's workflow test separates c_corr readings by 60× "
          "in NRMSE θ.", ""]
    L += ["## Other readings we had to infer", "",
          "Each reading flown against every claim, c_corr identified afresh on "
          f"{READING_GRID[0]:g}…{READING_GRID[-1]:g} s/m ({len(READING_GRID)} values; the shipped row: the "
          "calibration above). The gains' units need no "
          "reading of their own: K_P is rad per rad (= ° per °) and K_D seconds in either unit system; what couples "
          "them to the airframe's integer gains is the ±9600 pprz ↔ ±18° servo range, the first rows. (The "
          "variant with the integer gains kept and a wider range, i.e. SI gains scaled by range/18°, is not flown.)",
          "", f"| reading | claims passing at c_corr = {shipped.dihedral_correction:g} | failing | c_corr admissible |",
          "|---|---|---|---|"]
    readings = []
    for name, plant, autopilot in READINGS:
        # the shipped reading is the one checked and calibrated above
        shipped_row = not plant and not autopilot
        at = ours if shipped_row else check(Flights(shipped, plant, repeats, autopilot_overrides=autopilot))
        rcal = cal if shipped_row else calibrate(READING_GRID, shipped, repeats, plant, autopilot)
        fails = [v.claim.id for v in at if not v.passed]
        readings.append({"reading": name, "passed": sum(v.passed for v in at), "failing": fails,
                         "admissible": rcal.admissible, "best": rcal.best})
        L.append(f"| {name} | {sum(v.passed for v in at)} of {n} | {', '.join(fails) or '–'} | {_interval(rcal)} |")
    f_hover = hover_frequency(shipped)
    trims = {f: drag_model_trims(shipped, [math.radians(s) for s in TRIM_SET_POINTS_DEG], 0.511, 0.1635, f)
             for f in (f_hover, 22.0)}
    L += ["", "## Drag beyond the linear model (§3.1)", "",
          "The linear drag holds for |v| up to about the wing speed U = Φ f R (1.6 m/s at the hover frequency, "
          "2.2 m/s at 22 Hz; Φ = 40°, R = 0.14 m, Fig. 5) and acceptably to 2 U. `drag_model: quasi_steady` keeps it "
          "below U and continues it with §3.1's −b̂(U² + v²) beyond (docs/model.md §11). Steady flight the PD loop "
          "(2.5 × K_D, as §4.6) holds at each set point, frequency fixed (the loop has no throttle: the robot climbs "
          "or sinks), for both models:", "",
          "| f [Hz] | θ_sp [°] | linear: V [m/s], θ_ss [°], u/U, w/U | quasi-steady: V [m/s], θ_ss [°], u/U, w/U |",
          "|---|---|---|---|"]
    for f, rows in trims.items():
        for sp in TRIM_SET_POINTS_DEG:
            cells = []
            for model in ("linear", "quasi_steady"):
                d = next(r for r in rows if r.drag_model == model and abs(math.degrees(r.pitch_sp) - sp) < 1e-9)
                e = d.equilibrium
                cells.append(f"{e.trim.speed:.2f}, {math.degrees(e.trim.pitch):.1f}, {d.u_ratio:.2f}, {d.w_ratio:.2f}"
                             if e else "no steady flight on 0-15 m/s")
            L.append(f"| {f:.1f} | {sp} | {cells[0]} | {cells[1]} |")
    step_speed = {sp: max(float(np.max(np.hypot(t["u"], t["w"])[t.k0:t.k1])) for t in flights.trials(name))
                  for sp, name in STEP_SCENARIOS.items()}
    flown = {"linear": next(v.shown for v in ours if v.claim.id == "fast_forward_kd_2p5x_stable")}
    (v,) = check(Flights(shipped, {"drag_model": "quasi_steady"}, repeats), ["fast_forward_kd_2p5x_stable"])
    flown["quasi_steady"] = v.shown
    L += ["", "The 70° flight at 22 Hz with 2.5 × K_D as flown in the batch engine (8-12 s into the hold): "
          f"linear drag: {flown['linear']}; quasi-steady: {flown['quasi_steady']}. The robot flew 6.7 m/s at "
          "θ_ss ≈ 70° (§4.6). The quasi-steady drag brings the speed close to the flown one (the linear model's "
          "11-13 m/s come from drag that stays linear at w/U ≈ 5); it does not bring θ_ss closer: θ_ss is set by "
          "the moment balance, in which the same drag at the CoP above the CoM pitches the robot back, and the PD "
          "pays for the dihedral that balance needs with a pitch error. The linear model stays the default: it is "
          "the paper's, and the claims were written for it (the quasi-steady row above shows which claims move). "
          "Below U both models are the same function, so every claim flown slower than U is unchanged; the pitch "
          "steps reach airspeeds of " + ", ".join(f"{v:.1f}" for v in step_speed.values()) + " m/s (15°, 30°, 45°, "
          "60°; linear drag, in the hold), so the 45° and 60° steps already fly beyond the paper's validated "
          "3.5 m/s in this model, and there the quasi-steady drag changes their pitch.",
          ""]
    summary = {"claims": {"shipped": [_record(v) for v in ours], "table2": [_record(v) for v in theirs]},
               "calibration": {"admissible": cal.admissible, "best": cal.best,
                               "points": [{"c_corr": p.c_corr, "passed": sum(v.passed for v in p.verdicts),
                                           "objective": p.objective} for p in cal.points]},
               "readings": readings}
    return L, summary


def _record(v: Verdict) -> dict[str, Any]:
    return {"id": v.claim.id, "value": v.value, "pass": v.passed, "shown": v.shown}
