"""flapping-sil identify (Kajak et al. 2019 §3.5): b_x, b_z from trimmed flights, l_z and
I_yy from pitch manoeuvres. The parameters come back from synthetic bags flown with
perturbed values and sensor noise, through the bag path a user's flight takes: the batch
engine's run written as the graph records it (mocap included), read by load_flight."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis import identify as idf
from flapping_sil.analysis.flight_data import load_flight
from flapping_sil.analysis.trim import level_flight_trim
from flapping_sil.bags.export import export_run
from flapping_sil.bags.reader import iter_decoded, stamp_ns
from flapping_sil.cli.identify import parse_free
from flapping_sil.cli.main import main
from flapping_sil.config import ConfigError
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.models.nimble import load_params
from flapping_sil.models.nimble_driven import driven_pitch
from flapping_sil.topics import TOPIC_ACTUATOR_STATE, TOPIC_GROUND_TRUTH, TOPIC_MOCAP, TOPIC_SETPOINT

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
TOPICS = (TOPIC_GROUND_TRUTH, TOPIC_ACTUATOR_STATE, TOPIC_SETPOINT, TOPIC_MOCAP)
# a noisier motion capture than the scenarios' OptiTrack (0.2 mm, 0.06°): 1 mm and 0.3°
NOISY_MOCAP = {"position_noise_std": 1e-3, "attitude_noise_std": math.radians(0.3)}


def _fly(scenario_file: str, plant_changes: dict, repeats: int | None = None):
    scenario = load_scenario(SCENARIOS / scenario_file)
    truth = dataclasses.replace(scenario.plant_params, **plant_changes)
    flown = dataclasses.replace(scenario, plant_params=truth)
    runs = [dataclasses.replace(r, mocap=dataclasses.replace(r.mocap, **NOISY_MOCAP))
            for r in build_runs(flown, repeats=repeats)]
    return scenario, truth, runs, simulate(runs, flown.n_ticks, flown.settings(), progress=False)


def _bags(tmp: Path, runs, results, topics=TOPICS) -> list[Path]:
    return [export_run(results, i, tmp / f"r{i}", attitude_source=run.autopilot.attitude_source, topics=topics,
                       mocap=run.mocap) for i, run in enumerate(runs)]


@pytest.fixture(scope="module")
def trim_flight(tmp_path_factory):
    """steady_flights.yaml flown with b_x 25 % up and b_z 20 % down."""
    base = load_scenario(SCENARIOS / "steady_flights.yaml").plant_params
    scenario, truth, runs, results = _fly("steady_flights.yaml", {"drag_bx": 1.25 * base.drag_bx,
                                                                  "drag_bz": 0.8 * base.drag_bz}, repeats=1)
    tmp = tmp_path_factory.mktemp("trims")
    return scenario, truth, _bags(tmp, runs, results)[0], _bags(tmp / "state", runs, results, TOPICS[:3])[0]


@pytest.fixture(scope="module")
def manoeuvres(tmp_path_factory):
    """Two repeats of open_loop_pitch.yaml with l_z 14 mm (Table 2 OL: 11) and I_yy 1.2e-4 (1.0e-4)."""
    scenario, truth, runs, results = _fly("open_loop_pitch.yaml", {"cop_above_com": 0.014, "inertia_yy": 1.2e-4},
                                          repeats=2)
    return scenario, truth, runs, results, _bags(tmp_path_factory.mktemp("manoeuvres"), runs, results)


def test_the_driven_model_reproduces_the_engines_flight(manoeuvres):
    """Driven by the recorded actuator states, the rigid body flies the engine's pitch (the
    engine integrates the actuator dynamics inside each tick; the Hermite dihedral follows)."""
    _, _, runs, results, _ = manoeuvres
    s = results.run(0)
    inputs = np.stack([s["dihedral"], s["dihedral_rate"], s["freq_left"], s["freq_right"]], axis=1)
    x0 = np.array([s[n][0] for n in ("x", "z", "u", "w", "theta", "q")])
    theta = driven_pitch(runs[0].plant.params[None], s["time"], inputs, x0)[0]
    assert np.ptp(s["theta"]) > 1.0                       # a real manoeuvre
    assert np.max(np.abs(theta - s["theta"])) < 1e-5      # measured 3e-7 rad
    # the physics: more inertia, less pitch in the same time (the first 0.3 s after the step)
    heavy = runs[0].plant.params.copy()
    heavy[1] *= 2.0                                        # P_INERTIA
    both = driven_pitch(np.stack([runs[0].plant.params, heavy]), s["time"], inputs, x0)
    k = int(np.searchsorted(s["time"], 0.8))
    assert abs(both[1, k] - x0[4]) < abs(both[0, k] - x0[4])


def test_the_drag_fit_recovers_exact_trims():
    """Trims solved by the model itself (level flight at the paper's 1-2.4 m/s) give b_x,
    b_z back to rounding: the signs and the thrust term of the steady balances are right."""
    base = load_params(ROOT / "config" / "nimble" / "closed_loop.yaml")
    truth = dataclasses.replace(base, drag_bx=1.3 * base.drag_bx, drag_bz=0.7 * base.drag_bz)
    points = []
    for speed in (1.0, 1.5, 2.0, 2.4):
        t = level_flight_trim(truth, speed)
        points.append(idf.SteadyFlight(t.u, t.w, t.pitch, t.frequency, t.frequency, f"{speed} m/s"))
    fit = idf.fit_drag(points, base)
    assert fit.b_x == pytest.approx(truth.drag_bx, rel=1e-9) and fit.b_z == pytest.approx(truth.drag_bz, rel=1e-9)
    assert fit.rms_residual_x < 1e-12 and fit.rms_residual_z < 1e-12
    with pytest.raises(idf.IdentifyError, match="hover"):
        idf.fit_drag([idf.SteadyFlight(0.0, 0.0, 0.0, 16.6, 16.6, "hover")], base)


def test_drag_from_trimmed_flight_bags(trim_flight, tmp_path):
    scenario, truth, bag, state_only = trim_flight
    flight = load_flight(bag)
    points = idf.steady_flights_from_flight(flight)
    assert len(points) == 4 and all("mocap positions" in p.source for p in points)
    fit = idf.fit_drag(points, scenario.plant_params)
    # noisy mocap (1 mm): within 1 % (measured 0.01 % with the scenario's own mocap)
    assert fit.b_x == pytest.approx(truth.drag_bx, rel=0.01) and fit.b_z == pytest.approx(truth.drag_bz, rel=0.01)
    # the scenario's values are 25 % / 20 % away: the fit moved
    assert abs(fit.b_x / scenario.plant_params.drag_bx - 1.25) < 0.02
    # without mocap, the flight state (ground truth) averaged
    exact = idf.fit_drag(idf.steady_flights_from_flight(load_flight(state_only)), scenario.plant_params)
    assert exact.b_x == pytest.approx(truth.drag_bx, rel=0.005) and exact.b_z == pytest.approx(truth.drag_bz, rel=0.005)
    # the command line, from the bag to the params file the plant reads
    out = tmp_path / "id"
    assert main(["identify", "--trims", str(bag), "--out", str(out)]) == 0
    written = load_params(out / "identified_params.yaml")
    assert written.drag_bx == pytest.approx(fit.b_x, rel=1e-12) and written.mass == scenario.plant_params.mass
    assert "b_z [N s²/m]" in (out / "report.md").read_text()


def test_pitch_parameters_from_manoeuvre_bags(manoeuvres, tmp_path):
    scenario, truth, _, _, bags = manoeuvres
    problem = idf.PitchProblem([idf.manoeuvre_from_flight(load_flight(b), (0.0, 2.0)) for b in bags],
                               scenario.plant_params, [parse_free("l_z", scenario.plant_params),
                                                       parse_free("I_yy", scenario.plant_params)])
    assert problem.manoeuvres[0].theta_source.startswith(TOPIC_MOCAP)
    fit = idf.fit_pitch(problem, seed=0)
    assert fit.names == ("cop_above_com", "inertia_yy")
    assert fit.values[0] == pytest.approx(truth.cop_above_com, rel=0.02)
    assert fit.values[1] == pytest.approx(truth.inertia_yy, rel=0.02)
    # the residual is the mocap's noise (0.3°), the start is far off
    assert fit.rms_deg < 0.4 and fit.start_rms_deg > 10 * fit.rms_deg
    assert all(0 < s < 0.05 * v for s, v in zip(fit.std, fit.values))
    assert -1.0 < fit.correlation[0, 1] < 1.0
    a, b, cost = fit.landscape
    i, j = np.unravel_index(np.argmin(cost), cost.shape)
    assert abs(a[i] - truth.cop_above_com) <= 2 * (a[1] - a[0]) and abs(b[j] - truth.inertia_yy) <= 2 * (b[1] - b[0])
    # the same through the command line: report, figure, params file
    out = tmp_path / "id"
    assert main(["identify", "--params", str(ROOT / "config" / "nimble" / "open_loop.yaml"), "--manoeuvres",
                 *map(str, bags), "--window", "0:2", "--out", str(out)]) == 0
    written = load_params(out / "identified_params.yaml")
    assert written.cop_above_com == pytest.approx(truth.cop_above_com, rel=0.02)
    assert (out / "landscape.png").stat().st_size > 10_000 and "ρ(l_z, I_yy)" in (out / "report.md").read_text()


def test_exported_mocap_is_the_mocap_streams_samples(manoeuvres):
    """/mocap/odometry in an exported bag: each delivered sample once, stamped at its
    exposure, logged no earlier than its arrival (the mocap node's timing)."""
    _, _, runs, results, bags = manoeuvres
    m = results.mocap
    # delivered: not dropped, and arrived by the last tick (the flight ends before the rest)
    valid = np.flatnonzero(m["valid"][0] & (m["arrival"][0] <= results.time[-1]))
    assert valid.size < np.count_nonzero(m["valid"][0])
    got = [(raw.log_time, stamp_ns(msg), msg.pose.pose.position.x) for raw, msg in iter_decoded(bags[0], [TOPIC_MOCAP])]
    assert len(got) == valid.size
    for (log_ns, stamp, x), j in zip(got, valid):
        assert stamp == round(m["stamp"][0, j] * 1e9)
        assert log_ns >= m["arrival"][0, j] * 1e9 - 1 and log_ns - m["arrival"][0, j] * 1e9 < 1e9 / 512 + 1
        assert x == m["measurement"][0, j, 0]


def test_a_window_that_is_no_trim_is_refused(tmp_path):
    _, _, runs, results = _fly("step_30_nominal.yaml", {}, repeats=1)
    flight = load_flight(_bags(tmp_path, runs, results)[0])
    with pytest.raises(idf.IdentifyError, match="not a steady flight"):
        idf.steady_flights_from_flight(flight, window_s=1.5, min_hold_s=1.5)
    with pytest.raises(idf.IdentifyError, match="no closed-loop set point"):
        idf.steady_flights_from_flight(flight, window_s=2.0, min_hold_s=4.0)


def test_trim_tables(tmp_path):
    csv_file = tmp_path / "trims.csv"
    csv_file.write_text("u,w,theta_deg,frequency_hz\n1.0,0.2,13.5,16.4\n2.0,0.8,25,15.9\n")
    yaml_file = tmp_path / "trims.yaml"
    yaml_file.write_text("points:\n  - {u: 1.0, w: 0.2, theta_deg: 13.5, frequency_hz: 16.4}\n")
    assert [p.u for p in idf.load_trim_table(csv_file)] == [1.0, 2.0]
    assert idf.load_trim_table(yaml_file)[0].theta == pytest.approx(math.radians(13.5))
    for text, problem in (("points:\n  - {u: .nan, w: 0, theta_deg: 1, frequency_hz: 16}\n", "finite"),
                          ("points:\n  - {u: 1, w: 0, theta_deg: 1}\n", "exactly the keys"),
                          ("points:\n  - {u: 1, w: 0, theta_deg: 1, frequency_hz: -3}\n", "positive"),
                          ("points: []\n", "empty"), ("rows: 3\n", "one key")):
        yaml_file.write_text(text)
        with pytest.raises(ConfigError, match=problem):
            idf.load_trim_table(yaml_file)
    with pytest.raises(ConfigError, match="not found"):
        idf.load_trim_table(tmp_path / "missing.csv")


def test_bad_requests_say_what_to_do(trim_flight, tmp_path, capsys):
    scenario, _, bag, state_only = trim_flight
    base = scenario.plant_params
    for spec, problem in (("dihedral_omega_n", "cannot identify"), ("l_z:0.02:0.01", "increasing"),
                          ("l_z:1", "NAME:LO:HI"), ("l_z:a:b", "numbers"), ("cop_forward_of_com", "give its range")):
        with pytest.raises(idf.IdentifyError, match=problem):
            parse_free(spec, base)
    with pytest.raises(idf.IdentifyError, match="twice"):
        idf.PitchProblem([object()], base, [idf.FreeParameter("l_z", 0.01, 0.02),
                                            idf.FreeParameter("cop_above_com", 0.01, 0.02)])
    # a bag without the actuator states cannot drive the model
    no_actuators = export_run(*_fly("open_loop_pitch.yaml", {}, repeats=1)[3:], 0, tmp_path / "bag",
                              attitude_source="truth", topics=(TOPIC_GROUND_TRUTH,))
    with pytest.raises(idf.IdentifyError, match="actuator_state"):
        idf.manoeuvre_from_flight(load_flight(no_actuators))
    assert main(["identify", "--out", str(tmp_path / "x")]) == 2
    assert "nothing to identify" in capsys.readouterr().err
    assert main(["identify", "--manoeuvres", str(tmp_path / "missing"), "--out", str(tmp_path / "x")]) == 2
    assert main(["identify", "--manoeuvres", str(no_actuators), "--out", str(tmp_path / "x")]) == 2
    assert "actuator_state" in capsys.readouterr().err


def test_identification_from_a_bag_the_node_graph_recorded(tmp_path):
    """The user's path itself: the node graph flies the manoeuvre with l_z 14 mm, I_yy
    1.2e-4 (the scenario's plant overrides), the logger records it, identify reads the bag."""
    pytest.importorskip("rclpy")
    import io

    import yaml

    from flapping_sil.cli.graph import run_graph

    data = yaml.safe_load((SCENARIOS / "open_loop_pitch.yaml").read_text())
    data["plant"] = {"params": str(ROOT / "config" / "nimble" / "open_loop.yaml"),
                     "overrides": {"cop_above_com": 0.014, "inertia_yy": 1.2e-4}}
    data["duration_s"] = 2.0
    path = tmp_path / "manoeuvre.yaml"
    path.write_text(yaml.safe_dump(data))
    log = io.StringIO()
    assert run_graph(path, 0, bag=tmp_path / "bag", log=log) == 0, log.getvalue()[-3000:]
    out = tmp_path / "id"
    assert main(["identify", "--params", str(ROOT / "config" / "nimble" / "open_loop.yaml"),
                 "--manoeuvres", str(tmp_path / "bag"), "--out", str(out)]) == 0
    written = load_params(out / "identified_params.yaml")
    assert written.cop_above_com == pytest.approx(0.014, rel=0.02)
    assert written.inertia_yy == pytest.approx(1.2e-4, rel=0.02)
