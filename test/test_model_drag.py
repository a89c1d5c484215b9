"""The drag models (Kajak et al. 2019 §3.1): the paper's linear drag and its quasi-steady
continuation beyond the wing speed U = Φ f R."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flapping_sil.config import ConfigError, build
from flapping_sil.models.nimble import (
    S_DIH_RATE, S_Q, S_THETA, S_U, S_W, Y_FX, Y_FZ, NimbleParams, NimblePlant, flap_drag, hover_frequency,
    hover_state,
)

LINEAR = NimbleParams()
QUASI = dataclasses.replace(LINEAR, drag_model="quasi_steady")
PHI_R = math.radians(LINEAR.flap_amplitude_deg) * LINEAR.wing_length
F = hover_frequency(LINEAR)
U = PHI_R * F


def test_wing_speed_is_figure_5s():
    # Fig. 5: f = 17 Hz, Φ = 40°, R = 0.14 m give U ≈ 1.7 m/s
    assert LINEAR.wing_speed(17.0) == pytest.approx(1.66, abs=0.01)
    assert U == pytest.approx(LINEAR.wing_speed(F))


@pytest.mark.parametrize("b", [LINEAR.drag_bx, LINEAR.drag_bz])
def test_equal_to_the_linear_model_up_to_the_wing_speed(b):
    for v in np.linspace(-U, U, 41):
        assert flap_drag(b, v, F, PHI_R, True) == flap_drag(b, v, F, PHI_R, False)   # bit for bit


@pytest.mark.parametrize("b", [LINEAR.drag_bx, LINEAR.drag_bz])
def test_continuous_in_value_and_slope_at_the_edge(b):
    for sign in (1.0, -1.0):
        inside = flap_drag(b, sign * U * (1 - 1e-12), F, PHI_R, True)
        outside = flap_drag(b, sign * U * (1 + 1e-12), F, PHI_R, True)
        assert outside[0] == pytest.approx(inside[0], rel=1e-9)
        assert outside[1] == pytest.approx(inside[1], rel=1e-9)


def test_section_3_1_form_beyond_the_edge():
    # d = −b̂ (U² + u²) with b̂ = b / (2 Φ R): the linear slope is −2 b̂ U = −b f
    b = LINEAR.drag_bx
    for v in (1.5 * U, 2 * U, 5 * U):
        assert flap_drag(b, v, F, PHI_R, True)[0] == pytest.approx(-b / (2 * PHI_R) * (U * U + v * v), rel=1e-14)
    # Fig. 5: at u/U = 2 the linear model is off by 20 % (4 b̂U² against 5 b̂U²)
    lin, qs = flap_drag(b, 2 * U, F, PHI_R, False)[0], flap_drag(b, 2 * U, F, PHI_R, True)[0]
    assert lin / qs == pytest.approx(0.8, rel=1e-12)


def test_drag_opposes_motion_grows_quadratically_and_exceeds_the_linear_beyond_the_edge():
    b = LINEAR.drag_bz
    vs = np.linspace(-10 * U, 10 * U, 401)
    d = np.array([flap_drag(b, v, F, PHI_R, True)[0] for v in vs])
    assert np.all(np.diff(d) < 0)                            # monotone: always a drag
    assert np.allclose(d, -d[::-1], rtol=0, atol=1e-15)      # odd
    big = 50 * U
    ratio = flap_drag(b, 2 * big, F, PHI_R, True)[0] / flap_drag(b, big, F, PHI_R, True)[0]
    assert ratio == pytest.approx(4.0, rel=1e-3)             # ∝ v² at speed
    for v in (1.01 * U, 3 * U):
        assert abs(flap_drag(b, v, F, PHI_R, True)[0]) > abs(flap_drag(b, v, F, PHI_R, False)[0])
    # wings not flapping (U = 0): plain quadratic drag, not zero as the linear law has it
    assert flap_drag(b, 2.0, 0.0, PHI_R, True)[0] == pytest.approx(-b / (2 * PHI_R) * 4.0)
    assert flap_drag(b, 2.0, 0.0, PHI_R, False)[0] == 0.0


def _derivatives(params, u, w, q=0.0, theta=0.3, dihedral_rate=0.0):
    x = hover_state(params)
    x[S_U], x[S_W], x[S_Q], x[S_THETA], x[S_DIH_RATE] = u, w, q, theta, dihedral_rate
    return NimblePlant(params).derivatives(x, np.array([0.0, F, F]))


def test_whole_model_equal_below_the_edge_and_different_beyond():
    slow = _derivatives(LINEAR, 0.5 * U, -0.4 * U, q=0.5, dihedral_rate=0.3)
    assert np.array_equal(slow[0], _derivatives(QUASI, 0.5 * U, -0.4 * U, q=0.5, dihedral_rate=0.3)[0])
    fast_lin = _derivatives(LINEAR, 1.2 * U, 3.0 * U)[0]
    fast_qs = _derivatives(QUASI, 1.2 * U, 3.0 * U)[0]
    assert fast_qs[S_W] < fast_lin[S_W]      # more drag along the fuselage at w/U = 3
    assert fast_qs[S_U] < fast_lin[S_U]


@pytest.mark.parametrize("c_corr", [0.0, 0.094, 0.175, -0.175])
def test_implicit_du_dt_is_solved_exactly_with_quasi_steady_drag(c_corr):
    # u_CoP contains dl_d/dt, which contains c_corr du/dt: Eq. 12 must hold with the force
    # evaluated at the du/dt it returns, beyond the edge where the drag is nonlinear.
    p = dataclasses.replace(QUASI, dihedral_correction=c_corr)
    for u, w, q, rate in ((3.0 * U, 2.5 * U, 2.0, 4.0), (-2.5 * U, 0.3, -3.0, -6.0)):
        xdot, y = _derivatives(p, u, w, q=q, dihedral_rate=rate)
        body = p.mass * (-q * w + p.gravity * math.sin(0.3))
        assert p.mass * xdot[S_U] == pytest.approx(body + y[Y_FX], rel=1e-13, abs=1e-15)
        assert p.mass * xdot[S_W] == pytest.approx(p.mass * (q * u - p.gravity * math.cos(0.3)) + y[Y_FZ],
                                                   rel=1e-13)


def test_drag_model_is_validated():
    with pytest.raises(ConfigError, match="drag_model"):
        build(NimbleParams, {"drag_model": "cubic"}, "test.yaml")
    with pytest.raises(ConfigError, match="flap_amplitude_deg"):
        build(NimbleParams, {"flap_amplitude_deg": 0.0}, "test.yaml")
