"""Fault injection (flapping_sil.engine.faults): what each fault does to the physics and
the sensors, the same run in the batch engine, the nodes' numerics and the node graph,
and its timeline in the bag."""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.config import ConfigError
from flapping_sil.engine import lockstep
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.faults import compile_faults, parse_faults, timeline
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.models import nimble
from flapping_sil.models.plant import PlantFaultEffects

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
DT = 1.0 / 512


def _with_faults(name: str, faults: list[dict], repeats: int = 1, source: str | None = None):
    scenario = load_scenario(SCENARIOS / name)
    scenario = dataclasses.replace(scenario, faults=parse_faults(faults, "test"))
    runs = build_runs(scenario, repeats=repeats)
    if source is not None:
        runs = [dataclasses.replace(r, autopilot=dataclasses.replace(r.autopilot, attitude_source=source)) for r in runs]
    return scenario, runs


def _fly(scenario, runs):
    return simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)


def _derivatives(params: nimble.NimbleParams, row: np.ndarray, x: np.ndarray) -> np.ndarray:
    xdot, y = np.empty(len(nimble.STATE_NAMES)), np.empty(nimble.NimblePlant(params).n_output)
    cmd = np.array([x[nimble.S_DIH], x[nimble.S_FL], x[nimble.S_FR]])
    nimble.nimble_evaluate(x, cmd, row, xdot, y)
    return xdot


# ------------------------------------------------------------------ physics
def test_wind_acts_on_the_air_relative_velocity():
    """At rest in hover a wind of v along x is a relative air speed −v: the drag pushes the
    robot along the wind with b_x f v / m (Eq. 17's dihedral correction off: with it the
    relative speed also moves the CoP), the kinematics still see it at rest."""
    params = dataclasses.replace(nimble.load_params(ROOT / "config" / "nimble" / "closed_loop.yaml"),
                                 dihedral_correction=0.0)
    plant = nimble.NimblePlant(params)
    x = nimble.hover_state(params)
    calm = _derivatives(params, plant.params, x)
    row = plant.params.copy()
    row[nimble.P_WIND_X] = -1.0
    windy = _derivatives(params, row, x)
    f = nimble.hover_frequency(params)
    assert windy[nimble.S_U] - calm[nimble.S_U] == pytest.approx(-params.drag_bx * f * 1.0 / params.mass, rel=1e-9)
    assert windy[nimble.S_X] == calm[nimble.S_X] == 0.0
    # an upward wind: the body-z drag pushes up by b_z f v / m
    row = plant.params.copy()
    row[nimble.P_WIND_Z] = 0.5
    assert _derivatives(params, row, x)[nimble.S_W] - calm[nimble.S_W] == pytest.approx(
        params.drag_bz * f * 0.5 / params.mass, rel=1e-9)


def test_a_steady_wind_carries_the_hovering_robot_along():
    """Holding hover attitude in a 0.5 m/s wind, the robot drifts until it moves with the
    air (the air-relative speed decays, time constant m / (b_x f) ≈ 0.4 s)."""
    scenario, runs = _with_faults("hover_hold.yaml", [{"kind": "wind", "start_s": 0.5, "x": 0.5}])
    res = _fly(scenario, runs)
    clean = _fly(scenario, [dataclasses.replace(runs[0], faults=())])
    drift = res["u"][0] - clean["u"][0]       # the same start (a repeat's initial speed) without the wind
    t = res.time
    assert np.all(drift[t < 0.5] == 0.0)
    assert drift[-1] == pytest.approx(0.5, abs=0.03) and np.all(np.diff(drift[t > 0.6]) > -1e-3)


def test_a_gust_rises_and_falls_over_its_window():
    scenario, runs = _with_faults("hover_hold.yaml", [{"kind": "wind", "start_s": 1.0, "duration_s": 0.5, "x": 1.0,
                                                      "shape": "one_minus_cosine"}])
    c = compile_faults(runs[0].faults, runs[0].plant, DT)
    from flapping_sil.engine.faults import wind_at

    p = runs[0].plant.params.copy()
    speeds = []
    for k in (511, 512, 640, 768 - 1, 768):
        wind_at(k, c.wind, c.wind_columns, p)
        speeds.append(p[nimble.P_WIND_X])
    assert speeds[0] == speeds[1] == 0.0 and speeds[2] == pytest.approx(1.0) and 0 < speeds[3] < 1e-3
    assert speeds[4] == 0.0


def test_thrust_loss_and_a_slow_or_stuck_servo_change_the_model_as_stated():
    params = nimble.load_params(ROOT / "config" / "nimble" / "closed_loop.yaml")
    x = nimble.hover_state(params)
    x[nimble.S_DIH_RATE] = 0.3
    base = nimble.nimble_fault_params(params, PlantFaultEffects())
    assert np.array_equal(base, params.as_array())
    calm = _derivatives(params, base, x)
    # 20 % of both pairs' thrust lost in hover: the weight's 20 % pulls down
    weak = nimble.nimble_fault_params(params, PlantFaultEffects(thrust_gains=(0.8, 0.8)))
    assert _derivatives(params, weak, x)[nimble.S_W] - calm[nimble.S_W] == pytest.approx(-0.2 * params.gravity, rel=1e-9)
    # one pair: a pitching moment appears only with the CoP off the thrust line; here the loss is half
    left = nimble.nimble_fault_params(params, PlantFaultEffects(thrust_gains=(0.8, 1.0)))
    assert _derivatives(params, left, x)[nimble.S_W] - calm[nimble.S_W] == pytest.approx(-0.1 * params.gravity, rel=1e-9)
    # slow servo: its stiffness and damping with ω_n × 0.5
    x[nimble.S_DIH] = 0.1
    slow = nimble.nimble_fault_params(params, PlantFaultEffects(actuator_bandwidth=0.5))
    wn, z = 0.5 * params.dihedral_omega_n, params.dihedral_zeta
    cmd_zero = -wn * wn * x[nimble.S_DIH] - 2 * z * wn * x[nimble.S_DIH_RATE]
    xdot, y = np.empty(len(nimble.STATE_NAMES)), np.empty(40)
    nimble.nimble_evaluate(x, np.array([0.0, x[nimble.S_FL], x[nimble.S_FR]]), slow, xdot, y)
    assert xdot[nimble.S_DIH_RATE] == pytest.approx(cmd_zero, rel=1e-12)
    # stuck: the angle holds whatever the command; the stored rate bleeds off
    stuck = nimble.nimble_fault_params(params, PlantFaultEffects(actuator_stuck=True))
    nimble.nimble_evaluate(x, np.array([0.3, x[nimble.S_FL], x[nimble.S_FR]]), stuck, xdot, y)
    assert xdot[nimble.S_DIH] == 0.0 and xdot[nimble.S_DIH_RATE] * x[nimble.S_DIH_RATE] < 0
    # a CoM shift is the battery configuration of the same shift
    shifted = nimble.nimble_fault_params(params, PlantFaultEffects(com_forward=0.003))
    assert np.array_equal(shifted, nimble.MassConfiguration(com_forward=0.003).apply(params).as_array())


def test_a_stuck_servo_ignores_the_commands_in_flight_and_follows_again_after():
    scenario, runs = _with_faults("step_30_nominal.yaml", [{"kind": "actuator_stuck", "start_s": 1.2, "duration_s": 0.3}])
    res = _fly(scenario, runs)
    t, dih, cmd = res.time, res["dihedral"][0], res["cmd_dihedral_cmd"][0]
    jammed = (t > 1.2 + DT) & (t < 1.5)
    assert np.ptp(dih[jammed]) == 0.0 and np.ptp(cmd[jammed]) > math.radians(1)
    later = (t > 1.6) & (t < 2.0)
    assert np.ptp(dih[later]) > 0.0


def test_imu_faults_bias_and_hold_the_samples():
    faults = [{"kind": "imu_bias", "start_s": 1.0, "duration_s": 0.5, "gyro_y": 0.04, "accel_z": -0.5},
              {"kind": "imu_dropout", "start_s": 2.0, "duration_s": 0.05}]
    scenario, runs = _with_faults("step_30_nominal.yaml", faults, source="truth")
    clean_scenario, clean_runs = _with_faults("step_30_nominal.yaml", [], source="truth")
    res, clean = _fly(scenario, runs), _fly(clean_scenario, clean_runs)
    t = res.time
    biased = (t >= 1.0) & (t < 1.5)
    before = t < 1.0
    # truth feedback: the flight is the same until the dropout; the samples differ by the bias
    assert np.array_equal(res["gyro_y"][0][before], clean["gyro_y"][0][before])
    assert np.allclose(res["gyro_y"][0][biased] - clean["gyro_y"][0][biased], 0.04, atol=1e-12)
    assert np.allclose(res["accel_z"][0][biased] - clean["accel_z"][0][biased], -0.5, atol=1e-12)
    k0 = int(round(2.0 * 512))
    held = res["gyro_y"][0][k0:k0 + 26]
    assert np.all(held == res["gyro_y"][0][k0 - 1]) and res["gyro_y"][0][k0 + 26] != held[0]


def test_mocap_faults_lose_and_delay_exposures_in_order():
    faults = [{"kind": "mocap_dropout", "start_s": 1.0, "duration_s": 0.2},
              {"kind": "mocap_latency", "start_s": 2.0, "duration_s": 0.1, "extra_s": 0.05}]
    scenario, runs = _with_faults("step_30_nominal.yaml", faults)
    res = _fly(scenario, runs)
    stamp, arrival, valid = res.mocap["stamp"][0], res.mocap["arrival"][0], res.mocap["valid"][0]
    latency = runs[0].mocap.latency_s
    assert not valid[(stamp >= 1.0) & (stamp < 1.2)].any()
    spiked = (stamp >= 2.0) & (stamp < 2.1)
    assert np.allclose(arrival[spiked] - stamp[spiked], latency + 0.05)
    after = (stamp >= 2.1) & (stamp < 2.2)
    assert np.all(np.diff(arrival[np.isfinite(arrival)]) >= 0)             # in order
    assert (arrival[after] - stamp[after]).max() > latency + 1e-6           # held back behind the late ones
    assert arrival[stamp >= 2.2][0] - stamp[stamp >= 2.2][0] == pytest.approx(latency)


# ------------------------------------------------------------ one run, everywhere
@pytest.mark.parametrize("source", ["truth", "mocap", "estimator"])
def test_the_nodes_numerics_fly_the_faulty_run_of_the_batch_bit_for_bit(source):
    scenario = load_scenario(SCENARIOS / "faults_tour.yaml")
    run = dataclasses.replace(build_runs(scenario, repeats=1)[0], autopilot=dataclasses.replace(
        build_runs(scenario, repeats=1)[0].autopilot, attitude_source=source))
    res = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    trace = lockstep.fly(run, scenario.n_ticks, scenario.settings())
    states = np.stack([res[n][0] for n in nimble.STATE_NAMES], axis=1)
    assert np.array_equal(np.asarray(trace.states)[:states.shape[0]], states)
    clean = simulate([dataclasses.replace(run, faults=())], scenario.n_ticks, scenario.settings(), progress=False)
    assert np.max(np.abs(res["theta"][0] - clean["theta"][0])) > math.radians(1)   # the faults were felt


def test_faults_in_a_batch_do_not_touch_its_other_runs():
    scenario = load_scenario(SCENARIOS / "faults_tour.yaml")
    faulty = build_runs(scenario, repeats=2)
    clean = [dataclasses.replace(r, faults=()) for r in faulty]
    mixed = _fly(scenario, [faulty[0], clean[1]])
    assert np.array_equal(mixed.data[1], _fly(scenario, [clean[1]]).data[0])
    assert np.array_equal(mixed.data[0], _fly(scenario, [faulty[0]]).data[0])


def test_the_timeline_orders_starts_and_ends_on_the_tick_grid():
    faults = parse_faults([{"name": "a", "kind": "imu_dropout", "start_s": 1.0, "duration_s": 0.5},
                           {"name": "b", "kind": "com_shift", "start_s": 1.5, "forward_m": 0.001},
                           {"name": "c", "kind": "mocap_dropout", "start_s": 9.0}], "test")
    events = timeline(faults, DT, 1024)
    assert [(e.tick, e.name, e.active) for e in events] == [(512, "a", True), (768, "a", False), (768, "b", True)]
    assert math.isinf(events[2].end_s) and events[2].settings == {"forward_m": 0.001, "down_m": 0.0}


@pytest.mark.parametrize("faults, key, problem", [
    ([{"kind": "hail"}], "faults[0].kind", "not one of"),
    ([{"start_s": 1.0}], "faults[0]", "needs a kind"),
    ([{"kind": "thrust_loss", "fraction": 1.5}], "faults[0].fraction", "outside"),
    ([{"kind": "wind", "x": 1.0, "shape": "one_minus_cosine"}], "duration_s", "needs a duration"),
    ([{"kind": "thrust_loss", "propulsor": "middle"}], "propulsor", "not one of"),
    ([{"kind": "wind", "y": 1.0}], "y", "no wind along world y"),
    ([{"kind": "imu_bias", "name": "x"}, {"kind": "imu_dropout", "name": "x"}], "faults", "same name"),
    ([{"kind": "imu_bias", "gyro_q": 1.0}], "faults[0].gyro_q", "unknown"),
    ({"kind": "imu_bias"}, "faults", "must be a list"),
])
def test_bad_faults_in_a_scenario_say_which_and_why(tmp_path, faults, key, problem):
    import yaml

    data = yaml.safe_load((SCENARIOS / "step_30_nominal.yaml").read_text())
    data["faults"] = faults
    data["plant"]["params"] = str(ROOT / "config" / "nimble" / "closed_loop.yaml")
    data["autopilot"]["params"] = str(ROOT / "config" / "autopilot" / "paparazzi_nimble.yaml")
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert str(path) in str(err.value) and key in str(err.value) and problem in str(err.value)


# ---------------------------------------------------------------- node graph
def test_the_node_graph_flies_the_faulty_run_and_records_its_timeline(tmp_path):
    pytest.importorskip("rclpy")
    from flapping_sil.bags.export import export_run
    from flapping_sil.bags.reader import iter_decoded, iter_raw
    from flapping_sil.cli.graph import run_graph

    text = (SCENARIOS / "faults_tour.yaml").read_text()
    path = tmp_path / "faults_tour.yaml"
    path.write_text(text.replace("  params: nimble/", f"  params: {ROOT}/config/nimble/")
                    .replace("  params: autopilot/", f"  params: {ROOT}/config/autopilot/"))
    log = io.StringIO()
    bag = tmp_path / "bag"
    assert run_graph(path, 1, bag=bag, log=log) == 0, log.getvalue()[-3000:]
    scenario = load_scenario(path)
    run = build_runs(scenario)[1]
    res = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    truth = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for _, m in iter_decoded(bag, ["/ground_truth"])}
    theta = np.array([2 * math.atan2(m.pose.pose.orientation.y, m.pose.pose.orientation.w)
                      for _, m in sorted(truth.items())])
    assert theta.size == scenario.n_ticks
    assert np.max(np.abs(np.unwrap(theta) - res["theta"][0])) < 1e-9
    # the timeline, as the offline export writes it, byte for byte
    exported = export_run(res, 0, tmp_path / "export", attitude_source=run.autopilot.attitude_source,
                          topics=("/ground_truth",), faults=run.faults)
    recorded = [m.data for m in iter_raw(bag, ["/faults"])]
    assert len(recorded) == len(timeline(run.faults, DT, scenario.n_ticks)) == 17
    assert recorded == [m.data for m in iter_raw(exported, ["/faults"])]
