"""Closed-loop stability maps and figures (flapping_sil.analysis.stability / figures).

Kajak et al. 2019 §4.1: parallel PD K_P = 0.511, K_D = 0.0654 s, 15 Hz Butterworth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flapping_sil.analysis.figures import display_unit, plot_stability_map, plot_time_series
from flapping_sil.analysis.linearise import (
    closed_loop_matrix, damping_ratio, eigenvalues, jacobians,
)
from flapping_sil.analysis.stability import NOMINAL_KD, NOMINAL_KP, StabilityMap, stability_map
from flapping_sil.analysis.trim import hover_trim, level_flight_trim
from flapping_sil.models.nimble import NimbleParams, NimblePlant, hover_frequency

CORRECTIONS = (0.175, 0.0, -0.175)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("c_corr", CORRECTIONS)
@pytest.mark.parametrize("filt", [True, False])
def test_hover_is_stable_with_the_paper_gains(c_corr, filt):
    p = NimbleParams(dihedral_correction=c_corr)
    lam = np.linalg.eigvals(closed_loop_matrix(p, hover_trim(p), NOMINAL_KP, NOMINAL_KD, filter=filt))
    assert lam.real.max() < 0.0


@pytest.mark.parametrize("c_corr", CORRECTIONS)
def test_rate_feedback_adds_damping_at_hover(c_corr):
    """K_D = 0 leaves a P-only loop; the open-loop pendulum mode is unstable (see
    test_analysis_linear) and the nominal K_D must damp it better than no K_D does."""
    p = NimbleParams(dihedral_correction=c_corr)
    t = hover_trim(p)
    z0 = damping_ratio(np.linalg.eigvals(closed_loop_matrix(p, t, NOMINAL_KP, 0.0))).min()
    zn = damping_ratio(np.linalg.eigvals(closed_loop_matrix(p, t, NOMINAL_KP, NOMINAL_KD))).min()
    assert zn > z0
    m = stability_map(p, [0.0], [0.0, NOMINAL_KD])
    assert m.min_damping[0, 1] > m.min_damping[0, 0]
    assert m.max_real[0, 1] < m.max_real[0, 0]


@pytest.mark.parametrize("c_corr", CORRECTIONS)
def test_hover_invariants_of_the_closed_loop(c_corr):
    """At hover heave decouples from pitch and the frequency is held, so the PD cannot move
    the heave root −b_z f/m nor the flapping poles −1/τ: they are in every closed-loop
    spectrum, and max Re λ ≥ −b_z f/m for every gain."""
    p = NimbleParams(dihedral_correction=c_corr)
    t = hover_trim(p)
    heave = -p.drag_bz * hover_frequency(p) / p.mass
    for kd in (0.0, NOMINAL_KD, 0.15):
        lam = np.linalg.eigvals(closed_loop_matrix(p, t, NOMINAL_KP, kd))
        assert np.min(np.abs(lam - heave)) < 1e-8
        assert np.sum(np.abs(lam + 1 / p.flapping_tau) < 1e-6) == 2
    m = stability_map(p, [0.0], np.linspace(0.0, 0.2, 9))
    assert np.all(m.max_real >= heave - 1e-9)


def test_map_shape_masks_and_reasons():
    """c_corr = −0.175: the servo trim γ − c_corr u passes 18° near 1.3 m/s (see trim
    tests), so high speeds are masked with reason dihedral_limit."""
    p = NimbleParams(dihedral_correction=-0.175)
    speeds = np.array([0.0, 0.5, 1.0, 2.5, 3.0])
    kd = np.linspace(0.0, 0.2, 5)
    m = stability_map(p, speeds, kd)
    assert isinstance(m, StabilityMap) and not m.has_kp_axis
    for arr in (m.max_real, m.stable, m.min_damping, m.least_damped_omega):
        assert arr.shape == (5, 5)
    assert list(m.trim_failed) == [False, False, False, True, True]
    assert m.fail_reasons[3] == m.fail_reasons[4] == "dihedral_limit" and m.fail_reasons[0] == ""
    assert dict(m.reason_counts) == {"dihedral_limit": 2}
    assert np.all(np.isnan(m.max_real[3:])) and not m.stable[3:].any()
    assert np.all(np.isfinite(m.max_real[:3]))
    assert np.all(np.isnan(m.trim_pitch[3:])) and np.all(np.diff(m.trim_pitch[:3]) > 0)
    np.testing.assert_array_equal(m.stable[:3], m.max_real[:3] < 0)
    # With a K_P axis.
    m3 = stability_map(p, speeds, kd, kp_values=[0.3, 0.511, 0.8])
    assert m3.has_kp_axis and m3.max_real.shape == (5, 5, 3)
    np.testing.assert_allclose(m3.max_real[:, :, 1], m.max_real, rtol=1e-12, equal_nan=True)


def test_map_entries_equal_direct_eigenvalues():
    """The batched map must agree with one closed-loop matrix at a time."""
    p = NimbleParams()
    speeds, kd, kps = [0.0, 1.7], [0.0, 0.05, 0.12], [0.4, 0.6]
    m = stability_map(p, speeds, kd, kp_values=kps)
    for i, v in enumerate(speeds):
        t = level_flight_trim(p, v)
        assert m.trim_pitch[i] == t.pitch and m.trim_dihedral[i] == t.dihedral
        for j, d in enumerate(kd):
            for k, kp in enumerate(kps):
                lam = np.linalg.eigvals(closed_loop_matrix(p, t, kp, d))
                assert m.max_real[i, j, k] == pytest.approx(lam.real.max(), rel=1e-9, abs=1e-9)
                assert m.min_damping[i, j, k] == pytest.approx(damping_ratio(lam).min(), rel=1e-9, abs=1e-12)
                assert m.stable[i, j, k] == (lam.real.max() < 0)


def test_zero_gains_give_the_open_loop_spectrum():
    p = NimbleParams()
    speeds = [0.0, 1.0, 3.0]
    m = stability_map(p, speeds, [0.0], kp=0.0, filter=False)
    for i, v in enumerate(speeds):
        t = level_flight_trim(p, v)
        a, _ = jacobians(NimblePlant(p), t.state, t.command)
        assert m.max_real[i, 0] == pytest.approx(eigenvalues(a).real.max(), rel=1e-9)


@pytest.mark.parametrize("c_corr", CORRECTIONS)
def test_rate_feedback_stabilises_the_low_kd_loop_monotonically(c_corr):
    """Monotonic sanity: at low K_D the dominant root is the pitch (pendulum) mode, and
    the servo (40 rad/s) and filter (94 rad/s) are fast against it, so rate feedback acts
    as added pitch damping K_D T l_w/I and moves that root left: max Re λ decreases
    strictly with K_D up to the first stable K_D of the grid.

    (It is *not* monotonic beyond: once stable, max Re λ is set by the slow real surge
    (u–θ) root or the heave root −b_z f/m, and for c_corr > 0 the surge root moves right
    again as K_D grows, since the rate feedback resists the pitch change by which the
    surge speed is corrected.)"""
    p = NimbleParams(dihedral_correction=c_corr)
    m = stability_map(p, [0.0], np.linspace(0.0, NOMINAL_KD, 27))
    first_stable = int(np.argmax(m.stable[0]))
    assert m.stable[0, first_stable] and first_stable > 0  # K_D = 0 is unstable
    assert np.all(np.diff(m.max_real[0, : first_stable + 1]) < 0.0)


def test_filter_lag_lowers_the_largest_stable_kd():
    """Large K_D destabilises the fast servo loop (phase lag of servo + filter at ~5 Hz);
    removing the filter's lag must not lower the largest stable K_D at hover."""
    p = NimbleParams()
    kd = np.linspace(0.0, 0.4, 81)
    with_f = stability_map(p, [0.0], kd, filter=True)
    without = stability_map(p, [0.0], kd, filter=False)
    hi_with = with_f.boundary_kd()[1][0]
    hi_without = without.boundary_kd()[1][0]
    assert np.isfinite(hi_with)
    assert not np.isfinite(hi_without) or hi_without >= hi_with
    assert not with_f.stable[0, -1]  # the filtered loop does become unstable within the grid


def test_stability_map_figure(tmp_path):
    p = NimbleParams(dihedral_correction=-0.175)
    m = stability_map(p, np.linspace(0.0, 2.0, 9), np.linspace(0.0, 0.2, 11))
    out = plot_stability_map(m, tmp_path / "sub" / "map.png")
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000


def test_time_series_figure(tmp_path):
    t = np.linspace(0.0, 2.0, 201)
    signals = {"time": t, "theta": 0.2 * np.sin(t), "theta_ref": 0.2 * np.ones_like(t),
               "q": 0.2 * np.cos(t), "u": t, "freq_left": 16 + t}
    out = plot_time_series(signals, [["theta_ref", "theta"], "q", "u", "freq_left"], tmp_path / "ts.png")
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000
    with pytest.raises(KeyError, match="nope"):
        plot_time_series(signals, ["nope"], tmp_path / "x.png")
    with pytest.raises(ValueError, match="sequence"):
        plot_time_series(signals, "theta", tmp_path / "x.png")


def test_display_units():
    deg = 180.0 / math.pi
    assert display_unit("theta") == (deg, "deg")
    assert display_unit("pitch_ref") == (deg, "deg")
    assert display_unit("dihedral_rate") == (deg, "deg/s")
    assert display_unit("q_meas") == (deg, "deg/s")
    assert display_unit("freq_left") == (1.0, "Hz")      # contains a q but is not a rate
    assert display_unit("pitch_moment") == (1.0, "N m")  # contains pitch but is not an angle
    assert display_unit("u") == (1.0, "m/s")
    assert display_unit("pos_x") == (1.0, "m")


def test_numerics_do_not_import_matplotlib():
    import subprocess
    import sys

    code = ("import sys, flapping_sil.analysis.trim, flapping_sil.analysis.linearise, "
            "flapping_sil.analysis.stability; sys.exit('matplotlib' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_map_reports_the_trims_speeds_against_the_wing_speed():
    # where the linear drag holds (§3.1): |u|/U and |w|/U of each level trim, U = Φ f R
    p = NimbleParams()
    smap = stability_map(p, [0.0, 1.0, 3.0], [0.0654])
    assert smap.wing_speed_ratio_u[0] == 0.0 and smap.wing_speed_ratio_w[0] == 0.0
    for i, v in enumerate(smap.speeds):
        if not smap.trim_failed[i]:
            u_wing = p.wing_speed(smap.trim_frequency[i])
            assert smap.wing_speed_ratio_u[i] == pytest.approx(abs(v * np.cos(smap.trim_pitch[i])) / u_wing)
            assert smap.wing_speed_ratio_w[i] == pytest.approx(abs(v * np.sin(smap.trim_pitch[i])) / u_wing)
    assert smap.wing_speed_ratio_u[2] > smap.wing_speed_ratio_u[1] > 0.0
