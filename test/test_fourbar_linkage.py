"""The four-bar flapping linkage (Vejdani et al. §2, Eq. 1-2) and its J_design optimum."""

import math

import numpy as np
import pytest

from flapping_sil.analysis.fourbar_design import STARTING_SET, design_linkage, plot_strokes
from flapping_sil.models.fourbar_linkage import Linkage, LinkageError

BETA = np.linspace(0.0, 2.0 * math.pi, 361)


def test_eq_1_closes_the_linkage():
    """Eq. (1)'s rocker angle puts the rocker tip exactly one coupler length from the crank
    pin, for every crank angle."""
    p, q, r = STARTING_SET.pins(BETA)
    assert np.abs(np.linalg.norm(q - p, axis=1) - STARTING_SET.coupler).max() < 1e-15
    assert np.abs(np.linalg.norm(q - r, axis=1) - STARTING_SET.rocker).max() < 1e-15
    assert np.abs(np.linalg.norm(p, axis=1) - STARTING_SET.crank).max() < 1e-15


def test_eq_2_is_the_derivative_of_eq_1():
    h = 1e-6
    numeric = (STARTING_SET.flap_angle(BETA + h) - STARTING_SET.flap_angle(BETA - h)) / (2.0 * h)
    assert np.abs(STARTING_SET.flap_rate(BETA) - numeric).max() < 1e-8
    assert STARTING_SET.flap_rate(BETA, 2.0) == pytest.approx(2.0 * STARTING_SET.flap_rate(BETA))


def test_the_hand_made_set_swings_70_degrees_with_equal_strokes():
    """The parameter notes' check: L1 4.6, L2 13.5, L3 8.0, L4 15 mm swing 70.2° with
    nearly equal strokes."""
    assert math.degrees(STARTING_SET.amplitude()) == pytest.approx(70.2, abs=0.05)
    assert STARTING_SET.stroke_split() == pytest.approx(0.5, abs=0.005)


def test_a_linkage_of_ratios_only_scales_freely():
    big = Linkage(*(2.0 * v for v in (STARTING_SET.crank, STARTING_SET.coupler, STARTING_SET.rocker,
                                      STARTING_SET.ground)))
    assert np.allclose(big.flap_angle(BETA), STARTING_SET.flap_angle(BETA), atol=1e-14)


def test_the_design_meets_70_degrees_and_beats_the_starting_set():
    design = design_linkage(70.0)
    assert design.converged
    assert design.amplitude_deg == pytest.approx(70.0, abs=1e-6)
    assert design.asymmetry < 0.2 * design.start_asymmetry
    assert 40.0 <= design.transmission_deg[0] and design.transmission_deg[1] <= 140.0
    # symmetric strokes: the two φ̇–φ curves nearly coincide, half a turn each
    assert design.linkage.stroke_split() == pytest.approx(0.5, abs=0.002)


def test_the_design_figure_is_written(tmp_path):
    path = tmp_path / "fourbar.png"
    plot_strokes({"start": STARTING_SET}, path)
    assert path.stat().st_size > 10_000


@pytest.mark.parametrize("links, problem", [
    ((9.0, 13.5, 8.0, 15.0), "crank must be the shortest"),
    ((4.6, 5.0, 6.0, 15.0), "Grashof"),
    ((4.6, -13.5, 8.0, 15.0), "finite and positive"),
    ((4.6, float("nan"), 8.0, 15.0), "finite and positive"),
])
def test_a_linkage_whose_crank_cannot_turn_is_refused(links, problem):
    with pytest.raises(LinkageError, match=problem):
        Linkage(*(v * 1e-3 for v in links))


def test_the_design_refuses_an_impossible_amplitude():
    with pytest.raises(ValueError, match="amplitude"):
        design_linkage(190.0)


def test_the_plus_minus_70_degree_reading_is_designable_with_poor_transmission():
    """§5.1's reading (φ₀ = 70° is half the range): a 140° swing; it converges from a
    near start, but only with transmission angles far outside [40°, 140°]."""
    design = design_linkage(140.0, start=Linkage(2.8e-3, 15e-3, 3.0e-3, 15e-3), min_transmission_deg=15.0)
    assert design.converged and design.amplitude_deg == pytest.approx(140.0, abs=1e-6)
    assert design.transmission_deg[0] < 40.0 and design.transmission_deg[1] > 140.0
