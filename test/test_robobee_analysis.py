"""RoboBee set points, wingbeat-map modes and DMD (Clawson et al. 2020 §V, VII, VIII)."""

import math

import numpy as np
import pytest

from flapping_sil.analysis import robobee_modes as rm
from flapping_sil.analysis import robobee_trim as tr
from flapping_sil.analysis.dmd import dmd, eigenplane_normal, snapshot_pairs
from flapping_sil.analysis.periodic import TangentSpace, wingbeat_map
from flapping_sil.models import robobee as rb

MODEL = rb.default_model()


@pytest.fixture(scope="module")
def hover():
    return tr.hover_set_point(MODEL)


def test_hover_set_point_is_a_periodic_orbit(hover):
    """Re-simulating one wingbeat from x*(0) at u* returns to x*(0) (Eq. 56): checked
    here by the flow itself, not by the solver's residual."""
    plant = rb.RoboBeePlant(MODEL)
    x_t = wingbeat_map(plant, hover.state, hover.cmd, MODEL.period, hover.steps_per_period)
    space = TangentSpace(rb.STATE_NAMES)
    gap = space.local(x_t, hover.state)
    names = space.names
    pos = [names.index(n) for n in ("x", "y", "z")]
    assert np.abs(gap[pos]).max() < 1e-9                    # m: the robot stays put
    assert np.abs(np.delete(gap, pos)).max() < 1e-6
    # symmetric: no yaw or roll input, the wings mirror each other
    assert hover.cmd[rb.U_Y] == 0.0 and hover.cmd[rb.U_R] == 0.0
    assert hover.state[rb.S_PSI_R] == hover.state[rb.S_PSI_L]


def test_hover_needs_a_stroke_inside_the_joint_limit(hover):
    assert hover.within_envelope(MODEL.params.stroke_limit_deg)
    assert 20.0 < hover.max_stroke_deg < 45.0
    assert hover.max_stroke_deg == pytest.approx(math.degrees(rb.stroke_amplitude(MODEL, hover.cmd[rb.U_A])),
                                                 abs=0.2)


def test_a_known_set_point_is_found_again_from_a_perturbed_guess(hover):
    bumped = tr.SetPoint(hover.speed, hover.climb_deg, hover.direction,
                         hover.state * (1.0 + 0.05 * np.sin(np.arange(rb.N_STATE))),
                         hover.cmd * np.array([1.1, 1.0, 1.0, 1.0]) + np.array([0.0, 2e3, 0.0, 0.0]),
                         hover.max_stroke_deg, hover.residual, hover.steps_per_period)
    again = tr.longitudinal_set_point(MODEL, 0.0, guess=bumped)
    assert again.cmd == pytest.approx(hover.cmd, rel=1e-8, abs=1e-6)
    assert np.abs(again.state - hover.state).max() < 1e-6


def test_the_set_point_has_converged_in_the_step(hover):
    """The default step (T/200) against twice as many steps: the trim input and the modes
    move by far less than the differences the report discusses."""
    fine = tr.hover_set_point(MODEL, steps_per_period=2 * tr.DEFAULT_STEPS_PER_PERIOD)
    assert fine.cmd[rb.U_A] == pytest.approx(hover.cmd[rb.U_A], rel=1e-6)
    coarse_modes = rm.dominant_modes(hover, MODEL)
    fine_modes = rm.dominant_modes(fine, MODEL)
    for family in ("longitudinal", "lateral"):
        assert fine_modes[family].omega == pytest.approx(coarse_modes[family].omega, rel=2e-3)
        assert fine_modes[family].zeta == pytest.approx(coarse_modes[family].zeta, rel=2e-3)


def test_longitudinal_flight_moves_the_robot_by_v_t_per_wingbeat(hover):
    sp = tr.longitudinal_set_point(MODEL, 0.5, 0.0, guess=hover)
    plant = rb.RoboBeePlant(MODEL)
    x_t = wingbeat_map(plant, sp.state, sp.cmd, MODEL.period, sp.steps_per_period)
    assert x_t[rb.S_X] - sp.state[rb.S_X] == pytest.approx(0.5 * MODEL.period, rel=1e-8)
    assert abs(x_t[rb.S_Z] - sp.state[rb.S_Z]) < 1e-10
    # flying forward needs the thrust tilted forward: positive pitch (FLU)
    pitch = 2.0 * math.atan2(sp.state[rb.S_QY], sp.state[rb.S_QW])
    assert pitch > 0.0


def test_hover_modes_are_the_papers_unstable_oscillations(hover):
    """§VII: near hover both dominant modes are oscillatory and unstable (a complex pair
    with |λ| > 1, ζ < 0); the longitudinal one lives in pitch/u/q, the lateral one in
    roll/v/p; the four neutral directions (x, y, z, yaw) have λ = 1."""
    found, _ = rm.map_modes(hover, MODEL)
    dominant = rm.dominant_modes(hover, MODEL)
    for family in ("longitudinal", "lateral"):
        mode = dominant[family]
        assert abs(mode.eigenvalue) > 1.0 and mode.zeta < 0.0
        assert mode.eigenvalue.imag > 0.0
    lon = dominant["longitudinal"].vector
    lat = dominant["lateral"].vector
    assert np.abs(lon[[0, 3, 5, 7]]).max() < 1e-6 * np.abs(lon).max()
    assert np.abs(lat[[1, 2, 4, 6]]).max() < 1e-6 * np.abs(lat).max()
    assert np.sum(np.abs(found.eigenvalues - 1.0) < 1e-6) == 4


def test_dmd_of_simulated_flights_recovers_the_map_modes(hover):
    """DMD on open-loop flights sampled once per wingbeat (the paper's method on data)
    finds the wingbeat map's dominant modes: eigenplanes parallel (Eq. 69)."""
    model_modes = rm.dominant_modes(hover, MODEL)
    _, data_modes = rm.simulated_dmd(hover, MODEL, trials=15, wingbeats=12)
    for family in ("longitudinal", "lateral"):
        assert abs(data_modes[family].eigenvalue - model_modes[family].eigenvalue) < 1e-3
        assert float(data_modes[family].normal @ model_modes[family].normal) > 0.999


def _known_system(seed=3):
    """A 6-state real linear map with three known complex pairs."""
    rng = np.random.default_rng(seed)
    lams = [0.95 * np.exp(0.3j), 1.02 * np.exp(0.12j), 0.6 * np.exp(1.1j)]
    blocks = np.zeros((6, 6))
    for i, lam in enumerate(lams):
        blocks[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[lam.real, -lam.imag], [lam.imag, lam.real]]
    basis = rng.standard_normal((6, 6))
    return basis @ blocks @ np.linalg.inv(basis), np.array(lams), basis


def _trajectories(a, count, length, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        x = rng.standard_normal(a.shape[0])
        traj = [x]
        for _ in range(length):
            x = a @ x
            traj.append(x)
        out.append(np.array(traj))
    return out


def test_dmd_recovers_known_modes_of_a_linear_system():
    a, lams, basis = _known_system()
    x1, x2 = snapshot_pairs(_trajectories(a, 5, 20, seed=0))
    result = dmd(x1, x2)
    assert result.rank == 6
    found = np.sort_complex(result.eigenvalues[result.eigenvalues.imag > 0])
    expected = np.sort_complex(lams)
    assert np.abs(found - expected).max() < 1e-9
    assert np.abs(result.operator().real - a).max() < 1e-8
    # the eigenplane of the unstable pair is the plane of its real block's basis vectors
    k = int(np.argmin(np.abs(result.eigenvalues - lams[1])))
    components = (0, 2, 4)
    plane = np.cross(basis[list(components), 2], basis[list(components), 3])
    plane /= np.linalg.norm(plane)
    assert abs(float(eigenplane_normal(result.modes[:, k], components) @ plane)) > 1 - 1e-9


def test_rank_truncated_dmd_suppresses_noise():
    a, lams, _ = _known_system()
    rng = np.random.default_rng(1)
    noisy = [t + 1e-3 * rng.standard_normal(t.shape) for t in _trajectories(a, 30, 30, seed=1)]
    result = dmd(*snapshot_pairs(noisy), rank=6)
    k = int(np.argmin(np.abs(result.eigenvalues - lams[1])))
    assert abs(result.eigenvalues[k] - lams[1]) < 1e-2


def test_dmd_refuses_bad_input():
    with pytest.raises(ValueError, match="shape"):
        dmd(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="rank"):
        dmd(np.eye(3), np.eye(3), rank=4)
    with pytest.raises(ValueError, match="two samples"):
        snapshot_pairs([np.zeros((1, 3))])
    with pytest.raises(ValueError, match="no plane"):
        eigenplane_normal(np.array([1.0, 2.0, 3.0], dtype=complex), (0, 1, 2))


def test_trim_refuses_a_negative_speed():
    with pytest.raises(ValueError, match="speed"):
        tr.longitudinal_set_point(MODEL, -1.0)


def test_envelope_grid_continues_from_hover_and_writes_its_outputs(tmp_path):
    from flapping_sil.analysis.robobee_envelope import flight_envelope, write_envelope

    env = flight_envelope(MODEL, [0.5, 1.0], [-45.0, 0.0, 45.0], with_modes=False)
    assert np.all(np.isfinite(env.max_stroke_deg))
    level = env.max_stroke_deg[:, 1]
    assert level[1] > level[0]                       # faster level flight needs more stroke
    # descending at the same speed needs less stroke than level flight (§VI)
    assert np.all(env.max_stroke_deg[:, 0] < env.max_stroke_deg[:, 1])
    assert env.inside().all() and env.max_speed(0.0) == 1.0
    paths = write_envelope(env, tmp_path)
    assert [p.name for p in paths] == ["envelope_longitudinal.csv", "envelope_longitudinal.md",
                                       "envelope_longitudinal.png"]
    assert all(p.stat().st_size > 0 for p in paths)
    assert len(paths[0].read_text().splitlines()) == 1 + 6


def test_robobee_envelope_command_refuses_a_bad_grid(capsys):
    from flapping_sil.cli.main import main

    assert main(["robobee-envelope", "--speeds", "0", "1"]) == 2
    assert "positive and increasing" in capsys.readouterr().err
    assert main(["robobee-envelope", "--climbs", "120"]) == 2
    assert "[-90, 90]" in capsys.readouterr().err
    assert main(["robobee-envelope", "--directions", "backward"]) == 2
    assert "not one of longitudinal, lateral" in capsys.readouterr().err


def test_lateral_flight_moves_sideways_and_keeps_the_fore_aft_symmetry(hover):
    """Eq. 53-54, β* = 90°: one wingbeat moves the robot V* T along +y and not along x;
    the thrust tilts toward +y (negative roll, FLU); the orbit keeps the fore-aft mirror
    symmetry with a half-wingbeat shift, so the pitch averages to zero over a wingbeat
    although it is not zero at phase 0 (as in hover)."""
    sp = tr.lateral_set_point(MODEL, 0.5, 0.0, guess=hover)
    plant = rb.RoboBeePlant(MODEL)
    x_t = wingbeat_map(plant, sp.state, sp.cmd, MODEL.period, sp.steps_per_period)
    assert x_t[rb.S_Y] - sp.state[rb.S_Y] == pytest.approx(0.5 * MODEL.period, rel=1e-8)
    assert abs(x_t[rb.S_X] - sp.state[rb.S_X]) < 1e-10 and abs(x_t[rb.S_Z] - sp.state[rb.S_Z]) < 1e-10
    assert sp.cmd[rb.U_P] == 0.0 and sp.cmd[rb.U_Y] == 0.0 and sp.cmd[rb.U_R] != 0.0
    roll = 2.0 * math.atan2(sp.state[rb.S_QX], sp.state[rb.S_QW])
    assert roll < 0.0
    from flapping_sil.analysis.wingbeat import flow

    _, states = flow(plant, sp.state, sp.cmd, MODEL.period, MODEL.period / sp.steps_per_period, record_every=1)
    pitch = 2.0 * np.arctan2(states[:-1, rb.S_QY], states[:-1, rb.S_QW])
    assert abs(pitch.mean()) < 1e-3 * np.abs(pitch).max()
    assert np.abs(pitch).max() > 1e-3


def test_the_lateral_envelope_is_bounded_by_vertical_speed(hover):
    """Fig. 6b: sideways, the stroke grows with the climb angle at a given speed (the
    vertical speed costs), while level sideways flight costs no more stroke than hover."""
    from flapping_sil.analysis.robobee_envelope import flight_envelope

    env = flight_envelope(MODEL, [1.0], [0.0, 90.0], direction="lateral", with_modes=False)
    level, vertical = env.max_stroke_deg[0]
    assert vertical > level + 5.0
    assert level <= hover.max_stroke_deg


def test_mode_shapes_the_paper_describes(hover):
    """§VII: near hover the lateral mode's roll and yaw rates are nearly in phase; in
    forward flight at 1.5 m/s the longitudinal mode's w oscillates about twice as much as
    its u (Fig. 12)."""
    lateral = rm.dominant_modes(hover, MODEL)["lateral"].vector
    p, r = lateral[5], lateral[7]
    assert abs(math.degrees(np.angle(p / r))) < 45.0
    guess = hover
    for speed in (0.5, 1.0, 1.5):
        guess = tr.longitudinal_set_point(MODEL, speed, 0.0, guess=guess)
    longitudinal = rm.dominant_modes(guess, MODEL)["longitudinal"].vector
    assert 1.5 < abs(longitudinal[4]) / abs(longitudinal[2]) < 2.5
