"""The four-bar robot's split-cycle wingbeat (Vejdani et al. §5.1) and its crank motion."""

import math

import numpy as np
import pytest

from flapping_sil.analysis.fourbar_design import STARTING_SET
from flapping_sil.models.fourbar_wingbeat import WingTimes, crank_schedule, from_control, wing_motion

LO, HI, _, _ = STARTING_SET.swing()
PHI0 = 0.5 * (HI - LO)
T = 1.0 / 36.0
SKEWED = WingTimes(0.3 * T, 0.2 * T, 0.22 * T, 0.28 * T)


def test_every_stroke_sweeps_the_linkages_range_and_the_wing_returns():
    t = np.linspace(0.0, SKEWED.period, 4001)
    phi, rate, _ = wing_motion(SKEWED, PHI0, t)
    assert phi[0] == pytest.approx(PHI0) and phi[-1] == pytest.approx(PHI0, abs=1e-12)
    reversal = SKEWED.t1 + SKEWED.t2
    assert wing_motion(SKEWED, PHI0, reversal)[0] == pytest.approx(-PHI0, abs=1e-12)
    assert phi.min() == pytest.approx(-PHI0, abs=1e-9) and phi.max() == pytest.approx(PHI0, abs=1e-12)
    # C¹: the rate is continuous across every segment boundary, zero at both reversals
    edges = np.cumsum([SKEWED.t1, SKEWED.t2, SKEWED.t3])
    for edge in edges:
        before = wing_motion(SKEWED, PHI0, edge - 1e-9)[1]
        after = wing_motion(SKEWED, PHI0, edge + 1e-9)[1]
        assert after == pytest.approx(before, abs=1e-3 * abs(SKEWED.peaks(PHI0)[0]))
    assert wing_motion(SKEWED, PHI0, reversal)[1] == pytest.approx(0.0, abs=1e-9)
    w0, w1 = SKEWED.peaks(PHI0)
    assert wing_motion(SKEWED, PHI0, SKEWED.t1)[1] == pytest.approx(w0)
    assert wing_motion(SKEWED, PHI0, reversal + SKEWED.t3)[1] == pytest.approx(w1)


def test_equal_segments_give_a_mirror_symmetric_wingbeat():
    even = WingTimes(T / 4, T / 4, T / 4, T / 4)
    t = np.linspace(0.0, T / 2, 500)
    assert np.allclose(wing_motion(even, PHI0, t + T / 2)[0], -wing_motion(even, PHI0, t)[0], atol=1e-12)


def test_the_control_vector_keeps_both_wings_reversing_together():
    u = np.array([0.3, 0.2, 0.22, 0.28, 0.26, 0.25]) * T
    right, left = from_control(u)
    assert left.t1 + left.t2 == pytest.approx(right.t1 + right.t2)
    assert left.t3 + left.t4 == pytest.approx(right.t3 + right.t4)
    assert left.period == pytest.approx(right.period)


@pytest.mark.parametrize("u, problem", [
    ([0.1, 0.1, 0.2, 0.2, 0.3, 0.1], "positive"),           # t_L2 = 0.1 + 0.1 - 0.3 < 0
    ([0.1, 0.1, 0.2, 0.2, 0.1, float("nan")], "finite"),
    ([0.1, 0.1, 0.2, 0.2, 0.1], "6 finite"),
])
def test_a_control_vector_without_a_wingbeat_is_refused(u, problem):
    with pytest.raises(ValueError, match=problem):
        from_control(np.array(u) * T)


def test_the_crank_schedule_reproduces_the_wingbeat_turning_one_way():
    """Through the linkage (Eq. 1) the crank angle found for each instant gives back the
    commanded flapping angle; the motor turns one way, one turn per wingbeat (§2)."""
    t = np.linspace(0.0, 2.0 * SKEWED.period, 801, endpoint=False)
    beta, beta_rate = crank_schedule(STARTING_SET, SKEWED, PHI0, t)
    phi, _, _ = wing_motion(SKEWED, PHI0, t)
    assert np.abs(STARTING_SET.flap_angle(beta) - (phi + 0.5 * (HI + LO))).max() < 1e-12
    assert np.all(np.diff(beta) > 0.0)
    ends, _ = crank_schedule(STARTING_SET, SKEWED, PHI0, [0.0, SKEWED.period])
    assert ends[1] - ends[0] == pytest.approx(2.0 * math.pi, abs=1e-9)
    interior = np.isfinite(beta_rate)
    assert np.all(beta_rate[interior] >= 0.0)


def test_the_crank_schedule_refuses_a_sweep_the_linkage_cannot_make():
    with pytest.raises(ValueError, match="half the linkage's swing"):
        crank_schedule(STARTING_SET, SKEWED, math.radians(70.0), [0.0])
