"""Scale-out on Dask distributed (flapping_sil.engine.distributed): sweeps, tuning and
identification on a LocalCluster give the local run's numbers to the bit, and a worker
killed mid-sweep costs nothing but time."""

import dataclasses
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flapping_sil.analysis import identify as idf
from flapping_sil.analysis.tuning import Tuner, load_requirements
from flapping_sil.cli.main import main
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.distributed import DaskMapper, LocalMapper, SchedulerError, join_results, simulate_chunked
from flapping_sil.engine.results import Results
from flapping_sil.engine.scenario import build_runs, load_scenario

distributed = pytest.importorskip("dask.distributed")

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        yield cluster, client


def _same(a: Results, b: Results) -> None:
    assert np.array_equal(a.data, b.data, equal_nan=True) and a.names == b.names
    assert all(np.array_equal(a.mocap[k], b.mocap[k], equal_nan=True) for k in a.mocap)
    assert list(a.metadata) == list(b.metadata)


def _sweep(name: str, repeats: int):
    scenario = load_scenario(SCENARIOS / name)
    return scenario, build_runs(scenario, repeats=repeats)


def test_a_sweep_on_the_cluster_is_the_local_run(cluster):
    _, client = cluster
    scenario, runs = _sweep("step_30_nominal.yaml", 6)
    local = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
    mapper = DaskMapper(client=client, progress=False)
    assert mapper.workers == 2
    _same(simulate_chunked(runs, scenario.n_ticks, scenario.settings(), mapper), local)
    _same(simulate_chunked(runs, scenario.n_ticks, scenario.settings(), mapper, chunks=6), local)
    _same(simulate_chunked(runs, scenario.n_ticks, scenario.settings(), LocalMapper(), chunks=4), local)


def test_chunks_with_different_mocap_schedules_join_as_one_batch():
    """Runs whose mocaps expose at different rates: the chunks' per-exposure arrays are
    padded as the batch pads them."""
    scenario, runs = _sweep("step_15.yaml", 3)
    runs = [runs[0], dataclasses.replace(runs[1], mocap=dataclasses.replace(runs[1].mocap, rate_hz=120.0)), runs[2]]
    local = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
    parts = [simulate(runs[i:i + 1], scenario.n_ticks, scenario.settings(), progress=False) for i in range(3)]
    assert parts[1].mocap["stamp"].shape[1] < parts[0].mocap["stamp"].shape[1]
    _same(join_results(parts), local)


def test_a_killed_worker_is_replaced_and_the_sweep_is_unchanged(cluster):
    _, client = cluster
    scenario, runs = _sweep("fast_forward_70.yaml", 8)
    local = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
    pids = client.run(os.getpid)
    killed: list[str] = []

    def kill_a_busy_worker() -> None:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not killed:
            busy = [w for w, keys in client.processing().items() if keys and w in pids]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.005)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    result = simulate_chunked(runs, scenario.n_ticks, scenario.settings(), DaskMapper(client=client, progress=False),
                              chunks=8)
    killer.join()
    assert killed, "no worker was busy to kill"
    _same(result, local)
    # the nanny started a new worker in its place
    client.wait_for_workers(2, timeout=60)
    assert killed[0] not in client.scheduler_info()["workers"]


def test_tuning_and_identification_through_the_cluster_are_the_local_ones(cluster):
    _, client = cluster
    mapper = DaskMapper(client=client, progress=False)
    req = load_requirements(ROOT / "config" / "tuning" / "nimble_pd.yaml")
    gains = [(0.5, 0.0654), (0.5, 0.15), (0.9, 0.1)]
    assert Tuner(req, mapper).evaluate(gains) == Tuner(req).evaluate(gains)

    scenario = load_scenario(SCENARIOS / "open_loop_pitch.yaml")
    truth = dataclasses.replace(scenario.plant_params, cop_above_com=0.014)
    runs = build_runs(dataclasses.replace(scenario, plant_params=truth), repeats=1)
    s = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False).run(0)
    keep = s["time"] <= 1.5
    man = idf.Manoeuvre("synthetic", s["time"][keep],
                        np.stack([s[n][keep] for n in ("dihedral", "dihedral_rate", "freq_left", "freq_right")], 1),
                        np.array([s[n][0] for n in ("x", "z", "u", "w", "theta", "q")]), s["time"][keep],
                        s["theta"][keep], "truth")
    free = [idf.FreeParameter("l_z", 0.002, 0.06), idf.FreeParameter("I_yy", 2e-5, 5e-4)]
    here = idf.fit_pitch(idf.PitchProblem([man], scenario.plant_params, free), generations=8, landscape_points=0)
    there = idf.fit_pitch(idf.PitchProblem([man], scenario.plant_params, free, mapper=mapper, chunks=4),
                          generations=8, landscape_points=0)
    assert there.values == here.values and there.evaluations == here.evaluations


def test_the_command_line_sweeps_on_a_scheduler(cluster, tmp_path, capsys):
    c, _ = cluster
    scenario = str(SCENARIOS / "step_30_nominal.yaml")
    assert main(["simulate", scenario, "--out", str(tmp_path / "here")]) == 0
    assert main(["simulate", scenario, "--out", str(tmp_path / "there"), "--scheduler", c.scheduler_address]) == 0
    _same(Results.load(tmp_path / "there" / "results.npz"), Results.load(tmp_path / "here" / "results.npz"))
    # nobody listening: a clear error, nothing flown
    with pytest.raises(SchedulerError, match="cannot reach"):
        DaskMapper("tcp://127.0.0.1:9", timeout_s=1.0)
    assert main(["simulate", scenario, "--out", str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert not (tmp_path / "x" / "results.npz").exists()


def test_a_wingbeat_robots_tuning_through_the_cluster_is_the_local_one(cluster):
    """The four-bar robot's weight search: each generation's candidates designed and flown
    on the workers (each loads the plant from the requirements once) give the local search."""
    from flapping_sil.analysis import wingbeat_tuning as wt
    from flapping_sil.engine.wingbeat_run import load_tunable_plant

    _, client = cluster
    path = ROOT / "config" / "tuning" / "fourbar_lqr.yaml"
    req = wt.load_requirements(path)
    plant = load_tunable_plant(req.scenario)
    here = wt.tune_wingbeat(plant, req, seed=3, generations=1, population=2)
    there = wt.tune_wingbeat(plant, req, seed=3, generations=1, population=2,
                             mapper=DaskMapper(client=client, progress=False), remote=(str(path),))
    assert there.evaluations == here.evaluations
    assert np.array_equal(there.best.log_scales, here.best.log_scales) and there.best.cost == here.best.cost
    assert there.best.cases == here.best.cases


def test_a_wingbeat_robots_identification_through_the_cluster_is_the_local_one(cluster, tmp_path):
    """The four-bar robot's one-step fit: each generation's parameter sets predicted on the
    workers (each loads the predictor from the scenario once) give the local fit."""
    from flapping_sil.analysis import wingbeat_identify as wi
    from flapping_sil.bags.wingbeat import export_flight, read_flight
    from flapping_sil.engine.wingbeat_run import load_identifiable_plant, load_wingbeat_run

    _, client = cluster
    scenario = SCENARIOS / "fourbar_perturbation_nose_down.yaml"
    run = load_wingbeat_run(scenario)
    export_flight(run, tmp_path / "bag")
    recorded = read_flight(tmp_path / "bag", run.input_names)
    flights = [wi.RecordedFlight("bag", recorded.sections, recorded.inputs)]
    free = [idf.FreeParameter("inertia_yy", 2.5e-6, 1e-5), idf.FreeParameter("lift_cl0", 1.0, 2.5)]
    predictor = load_identifiable_plant(scenario)
    here = wi.fit_wingbeats(wi.WingbeatProblem(predictor, flights, free), generations=2, population=3,
                            landscape_points=0)
    mapper = DaskMapper(client=client, progress=False)
    there = wi.fit_wingbeats(wi.WingbeatProblem(predictor, flights, free, mapper=mapper, scenario=str(scenario),
                                                chunks=4), generations=2, population=3, landscape_points=0)
    assert there.values == here.values and there.fit.evaluations == here.fit.evaluations


def test_a_wingbeat_robots_robustness_through_the_cluster_is_the_local_one(cluster):
    from flapping_sil.analysis import wingbeat_robustness as wr
    from flapping_sil.engine.wingbeat_run import load_tunable_plant

    _, client = cluster
    path = ROOT / "config" / "robustness" / "fourbar_hover.yaml"
    spec = dataclasses.replace(wr.load_spec(path), samples=10)
    plant = load_tunable_plant(spec.scenario)
    here = wr.run_robustness(spec, plant)
    there = wr.run_robustness(spec, plant, mapper=DaskMapper(client=client, progress=False), remote=(str(path), None))
    assert there.outcomes == here.outcomes
