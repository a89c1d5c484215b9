"""Trim points of the Nimble model (flapping_sil.analysis.trim; Kajak et al. 2019 §3).

Expected values are derived from the equations of docs/model.md, not copied from runs.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis.trim import (
    RESIDUAL_TOL, TrimError, hover_trim, level_flight_trim, steady_flight_trim, trim_residual,
)
from flapping_sil.models.nimble import (
    S_PHASE, S_X, S_Z, NimbleParams, NimblePlant, hover_frequency, hover_state,
    load_configurations,
)

CONFIG = Path(__file__).resolve().parents[1] / "config" / "nimble"
CORRECTIONS = (0.175, 0.0, -0.175)
# With c_corr < 0 the servo trim γ − c_corr u passes the 18° limit near 1.3 m/s; tests of
# the equilibrium itself (not of the limit) widen the limit so every speed trims.
WIDE = 60.0


def kappa(p: NimbleParams) -> float:
    """κ = b_x f_h/(m g): small-speed slope dθ/dV of level flight (module docstring)."""
    return p.drag_bx * hover_frequency(p) / (p.mass * p.gravity)


@pytest.mark.parametrize("config", ["balanced", "front_heavy", "bottom_heavy"])
def test_hover_trim_has_zero_derivative(config):
    p = load_configurations(CONFIG / "configurations.yaml")[config].apply(NimbleParams())
    t = hover_trim(p)
    xdot, _ = NimblePlant(p).derivatives(t.state, t.command)
    assert np.max(np.abs(np.delete(xdot, S_PHASE))) < 1e-12  # at rest: even x, z still
    assert t.speed == t.pitch == t.u == t.w == t.climb_rate == 0.0
    assert t.frequency == pytest.approx(hover_frequency(p), rel=1e-14)
    assert t.thrust == pytest.approx(p.mass * p.gravity, rel=1e-12)
    np.testing.assert_allclose(t.state, hover_state(p), atol=1e-15)
    # CoP centred over the CoM: l_w sin γ = x0; front heavy (x0 < 0) needs wings forward.
    assert p.hinge_to_cop * math.sin(t.dihedral) == pytest.approx(p.cop_forward_of_com, abs=1e-15)
    if config == "front_heavy":
        assert t.dihedral < 0.0
    assert t.dihedral_effective == t.dihedral  # u = 0: no in-flight correction


@pytest.mark.parametrize("c_corr", CORRECTIONS)
@pytest.mark.parametrize("speed", [-0.5, 0.3, 1.0, 2.0, 3.0])
def test_level_trim_is_an_equilibrium_with_world_velocity_v_0(c_corr, speed):
    p = NimbleParams(dihedral_correction=c_corr, dihedral_limit_deg=WIDE)
    t = level_flight_trim(p, speed)
    xdot, _ = NimblePlant(p).derivatives(t.state, t.command)
    assert t.residual <= RESIDUAL_TOL
    assert trim_residual(p, t.state, t.command) <= RESIDUAL_TOL
    assert xdot[S_X] == pytest.approx(speed, abs=1e-12)   # world x velocity V
    assert xdot[S_Z] == pytest.approx(0.0, abs=1e-12)     # level
    assert (t.u, t.w) == pytest.approx((speed * math.cos(t.pitch), speed * math.sin(t.pitch)), abs=1e-14)
    assert t.dihedral_effective == pytest.approx(t.dihedral + c_corr * t.u, abs=1e-15)


@pytest.mark.parametrize("speed", [0.5, 2.0, 3.5])
def test_level_trim_satisfies_the_closed_form_balances(speed):
    """Derived equilibrium relations (trim.py docstring): tan θ = b_x f V/(m g) (surge),
    T = m g cos θ + b_z f V sin θ (heave), l_w sin γ = x0 + l_z tan θ (pitch)."""
    for p in (NimbleParams(), NimbleParams(cop_forward_of_com=-0.004, cop_above_com=0.033)):
        t = level_flight_trim(p, speed)
        mg = p.mass * p.gravity
        f = t.frequency
        assert math.tan(t.pitch) == pytest.approx(p.drag_bx * f * speed / mg, rel=1e-10)
        assert t.thrust == pytest.approx(mg * math.cos(t.pitch) + p.drag_bz * f * speed * math.sin(t.pitch),
                                         rel=1e-10)
        assert p.hinge_to_cop * math.sin(t.dihedral_effective) == pytest.approx(
            p.cop_forward_of_com + p.cop_above_com * math.tan(t.pitch), rel=1e-9)


def test_correction_changes_only_the_servo_trim():
    """c_corr enters only through γ = γ_servo + c_corr u (Eq. 17), so θ, f and the effective
    dihedral of a trim do not depend on it; the servo trim shifts by −c_corr u."""
    trims = [level_flight_trim(NimbleParams(dihedral_correction=c, dihedral_limit_deg=WIDE), 1.5)
             for c in CORRECTIONS]
    for t, c in zip(trims, CORRECTIONS):
        assert t.pitch == pytest.approx(trims[0].pitch, abs=1e-12)
        assert t.frequency == pytest.approx(trims[0].frequency, abs=1e-10)
        assert t.dihedral_effective == pytest.approx(trims[0].dihedral_effective, abs=1e-12)
        assert t.dihedral == pytest.approx(trims[1].dihedral - c * t.u, abs=1e-12)


def test_pitch_grows_with_speed():
    speeds = np.linspace(0.0, 4.0, 17)
    for c in CORRECTIONS[:2]:
        pitch = [level_flight_trim(NimbleParams(dihedral_correction=c), v).pitch for v in speeds]
        assert np.all(np.diff(pitch) > 0.0)
    # backward flight pitches back, symmetric about hover (the balances are odd in V for θ).
    p = NimbleParams()
    assert level_flight_trim(p, -1.0).pitch == pytest.approx(-level_flight_trim(p, 1.0).pitch, rel=1e-12)


def test_small_speed_trim_approaches_hover():
    """The trim state moves away from hover linearly in V: u ≈ V, θ ≈ κ V,
    γ_servo ≈ (l_z κ/l_w − c_corr) V (from l_w sin γ = l_z tan θ), w and f − f_h are O(V²)."""
    p = NimbleParams()
    h = hover_trim(p)
    k = kappa(p)
    slope = max(1.0, k, abs(p.cop_above_com * k / p.hinge_to_cop - p.dihedral_correction))
    for v in (0.1, 0.01, 0.001):
        dist = np.max(np.abs(level_flight_trim(p, v).state - h.state))
        assert dist <= 1.01 * slope * v


@pytest.mark.parametrize("c_corr", CORRECTIONS)
def test_small_speed_pitch_matches_first_and_second_order_theory(c_corr):
    """θ = κ V (1 + C₂ V² + O(V⁴)), κ = b_x f_h/(m g),
    C₂ = b_z κ/(2 c1) − m g κ²/(4 c1 f_h) − κ²/3 (derived in trim.py's docstring from the
    frequency change of the heave balance and atan's cubic term)."""
    p = NimbleParams(dihedral_correction=c_corr)
    k = kappa(p)
    fh = hover_frequency(p)
    c2 = p.drag_bz * k / (2 * p.thrust_c1) - p.mass * p.gravity * k ** 2 / (4 * p.thrust_c1 * fh) - k ** 2 / 3
    for v in (0.01, 0.03, 0.1):
        ratio = level_flight_trim(p, v).pitch / (k * v)
        # First order: the neglected terms are |C₂| V² (+ O(V⁴), bounded by a factor 2).
        assert abs(ratio - 1.0) <= 2.0 * abs(c2) * v ** 2
        # Second order: the remaining error is O(V⁴) relative, i.e. C₂ to ≈ (κ V)² relative.
        assert (ratio - 1.0) / v ** 2 == pytest.approx(c2, rel=max(2 * (k * v) ** 2, 1e-4))


def test_given_frequency_gives_the_climb_rate_at_hover():
    """V = 0, f fixed: surge balance sin θ (m g + b_x f h) = 0 ⇒ θ = 0, and the heave
    balance T = m g + b_z f h gives h = (T − m g)/(b_z f)."""
    p = NimbleParams()
    for f in (hover_frequency(p) - 0.5, hover_frequency(p) + 0.5):
        t = level_flight_trim(p, 0.0, frequency=f)
        thrust = 2 * (p.thrust_c1 * f + p.thrust_c2)
        assert t.pitch == pytest.approx(0.0, abs=1e-12)
        assert t.climb_rate == pytest.approx((thrust - p.mass * p.gravity) / (p.drag_bz * f), rel=1e-9)
        assert np.sign(t.climb_rate) == np.sign(f - hover_frequency(p))
        xdot, _ = NimblePlant(p).derivatives(t.state, t.command)
        assert xdot[S_Z] == pytest.approx(t.climb_rate, abs=1e-12)


def test_given_level_trim_frequency_reproduces_level_trim():
    p = NimbleParams()
    level = level_flight_trim(p, 2.0)
    fixed = level_flight_trim(p, 2.0, frequency=level.frequency)
    assert fixed.climb_rate == pytest.approx(0.0, abs=1e-9)
    assert fixed.pitch == pytest.approx(level.pitch, abs=1e-10)
    assert fixed.dihedral == pytest.approx(level.dihedral, abs=1e-10)
    # more frequency at the same speed climbs
    assert level_flight_trim(p, 2.0, frequency=level.frequency + 0.3).climb_rate > 0.0


def test_missing_trim_raises_a_clear_error():
    # Without correction the servo trim is the effective dihedral asin(l_z tan θ / l_w),
    # which passes 18° before 5 m/s (tan θ ≈ κ V ≈ 1.2 ⇒ l_z tan θ/l_w ≈ 0.4 ⇒ γ ≈ 23°).
    with pytest.raises(TrimError, match="dihedral") as err:
        level_flight_trim(NimbleParams(dihedral_correction=0.0), 5.0)
    assert err.value.reason == "dihedral_limit" and err.value.speed == 5.0
    assert "18" in str(err.value)
    # A correction of the other sign adds −c_corr u to the servo trim: fails earlier.
    with pytest.raises(TrimError, match="dihedral"):
        level_flight_trim(NimbleParams(dihedral_correction=-0.175), 2.5)
    # CoP cannot move far enough at all: l_z tan θ > l_w.
    with pytest.raises(TrimError, match="l_d") as err:
        level_flight_trim(NimbleParams(cop_above_com=0.2, dihedral_limit_deg=60.0), 4.0)
    assert err.value.reason == "dihedral_limit"
    # Frequencies outside the actuator range.
    p = NimbleParams()
    with pytest.raises(TrimError, match="frequency") as err:
        level_flight_trim(p, 1.0, frequency=p.freq_max_hz + 1.0)
    assert err.value.reason == "frequency_limit"
    weak = dataclasses.replace(p, freq_max_hz=hover_frequency(p) - 1.0)
    with pytest.raises(TrimError, match="frequency") as err:
        hover_trim(weak)
    assert err.value.reason == "frequency_limit"
    assert isinstance(err.value, ValueError)


def test_a_root_a_full_turn_of_dihedral_away_is_the_same_trim():
    # γ enters only through sin/cos: fsolve may land 2πk away; that is no limit breach
    # (regression: 'the servo dihedral would be 2521°' at 2.5 m/s, 22 Hz, quasi-steady drag)
    p = dataclasses.replace(NimbleParams(), drag_model="quasi_steady")
    trim = steady_flight_trim(p, 2.5, 22.0)
    assert abs(trim.dihedral) < math.radians(18.0)
    assert trim.residual < 1e-9


def test_continuation_from_a_nearby_trim_finds_what_the_closed_form_start_misses():
    p = dataclasses.replace(NimbleParams(), drag_model="quasi_steady")
    # from the linear drag's closed-form balances fsolve lands on a wings-reversed root
    # (γ ≈ 137°) at 5.5 m/s here; started from the trim at 5 m/s it finds the real one
    near = steady_flight_trim(p, 5.0, 16.59)
    trim = steady_flight_trim(p, 5.5, 16.59, guess=near)
    assert trim.residual < 1e-9 and trim.speed == 5.5
    assert near.dihedral < trim.dihedral < math.radians(18.0)
