"""The paper's validation workflow end to end, through the commands a user types.

Kajak et al. 2019 (§4.3) flew each recorded trial in simulation with its on-board pitch set
point and scored the simulation against the flight (Table 3). Here the "flight" is a robot
whose dihedral correction c_corr differs from the model's (0 instead of Table 2's
+0.175 s/m, the sign question of docs/reproduction.md), logged in the published data's
MATLAB layout (aerospace axes, degrees, 200 Hz motion tracking, 100 Hz on-board log):

    import-dataverse  →  scenario with pilot from_bag  →  simulate --bags  →  compare

The comparison must tell the two models apart: the model with the robot's c_corr scores
near 1, the other clearly worse. The converted flight is also replayed over DDS.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import yaml

from flapping_sil.bags.reader import iter_decoded, read_metadata
from flapping_sil.cli.main import main
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.paths import config_dir

T0 = 7.0                       # the log's own clock at the first motion-tracking sample [s]
FLIGHT_S = 5.0
ROBOT_C_CORR = 0.0


def scenario_yaml(path: Path, c_corr: float, pilot: dict, duration: float, repeats: dict) -> Path:
    base = yaml.safe_load((config_dir() / "scenarios" / "step_30_nominal.yaml").read_text())
    base.update(name=path.stem, duration_s=duration, pilot=pilot, repeats=repeats)
    base["plant"]["overrides"] = {"dihedral_correction": c_corr}
    path.write_text(yaml.safe_dump(base, sort_keys=False))
    return path


def fly_the_robot(tmp: Path) -> dict:
    """One trial of the 'real' robot (c_corr = 0), truth at 512 Hz."""
    path = scenario_yaml(tmp / "robot.yaml", ROBOT_C_CORR,
                         {"segments": [{"kind": "hold", "duration": 1.0},
                                       {"kind": "step", "duration": 4.0, "pitch_deg": 30}]},
                         FLIGHT_S, {"count": 1, "seed": 1234})
    scenario = load_scenario(path)
    results = simulate(build_runs(scenario), scenario.n_ticks, scenario.settings(), progress=False)
    return results.run(0)


def published_layout(r: dict, rng: np.random.Generator) -> dict:
    """The trial as a MAVLab struct: FRD axes, degrees, the logs' own rates and clock offsets."""
    t = r["time"]
    deg = np.degrees

    def at(times, name):
        return np.interp(times - T0, t, r[name])

    tm = T0 + np.arange(int(FLIGHT_S * 200)) / 200.0
    zeros = np.zeros(tm.size)
    noise = lambda scale, n: scale * rng.standard_normal(n)          # OptiTrack-like
    mocap = {"TIME": tm, "fps": 200.0, "POSx": at(tm, "x"), "POSy": zeros, "POSz": -at(tm, "z"),
             "ROLL": zeros, "PITCH": -deg(at(tm, "theta")) + noise(0.1, tm.size), "YAW": zeros,
             "VEL_BODYx": at(tm, "u") + noise(0.01, tm.size), "VEL_BODYy": zeros,
             "VEL_BODYz": -at(tm, "w") + noise(0.01, tm.size),
             "OMx": zeros, "OMy": -deg(at(tm, "q")) + noise(0.5, tm.size), "OMz": zeros,
             "DIHEDRAL": deg(at(tm, "dihedral"))}
    ta = T0 + 0.003 + np.arange(int((FLIGHT_S - 0.01) * 100)) / 100.0
    tick = np.floor((ta - T0) * 512).astype(int)                         # the set point in force
    att = {"TIME_onboard": ta, "ROLL_IMU": np.zeros(ta.size), "PITCH_IMU": -deg(at(ta, "theta_est")),
           "YAW_IMU": np.zeros(ta.size), "SETpitch": -deg(r["pitch_sp"][tick]),
           "CMDpitch": np.round(9600 * r["cmd_filtered"][tick] / math.radians(18)),
           "CMDthrottle": np.full(ta.size, 6000.0)}
    tg = T0 + 0.001 + np.arange(int((FLIGHT_S - 0.01) * 500)) / 500.0
    rates = {"TIME_onboard_rates": tg, "OMx_IMU": np.zeros(tg.size), "OMy_IMU": -deg(at(tg, "gyro_y")),
             "OMz_IMU": np.zeros(tg.size)}
    tf = T0 + 0.002 + np.arange(int((FLIGHT_S - 0.02) * 50)) / 50.0
    freq = {"TIME_onboard_freq": tf, "FREQright_wing": at(tf, "freq_right")}
    return {"motion_tracking": mocap, "onboard": {"angles_commands_setpoints": att, "rates": rates,
                                                  "frequency": freq}}


@pytest.fixture(scope="module")
def flight_bag(tmp_path_factory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("paper")
    truth = fly_the_robot(tmp)
    mat = tmp / "nimble_flights.mat"
    scipy.io.savemat(mat, {"experiment001": published_layout(truth, np.random.default_rng(5))})
    assert main(["import-dataverse", str(mat), "--out", str(tmp / "flights")]) == 0
    bags = sorted((tmp / "flights").iterdir())
    assert [b.name for b in bags] == ["nimble_flights_experiment001_run1"]
    return bags[0], truth


def simulate_trial(tmp: Path, flight: Path, c_corr: float, name: str) -> list[Path]:
    """`flapping-sil simulate` of the trial on its recorded set point, 3 repeats, as bags."""
    path = scenario_yaml(tmp / f"{name}.yaml", c_corr,
                         {"from_bag": str(flight), "start_s": 0.0, "frequency_hz": "hover"}, 4.5,
                         {"count": 3, "seed": 77, "initial_pitch_std_deg": 0.5, "initial_rate_std_deg_s": 2.0,
                          "initial_speed_std": 0.05, "setpoint_delay_std_s": 0.0})
    assert main(["simulate", str(path), "--out", str(tmp / name), "--bags", str(tmp / name / "bags")]) == 0
    return sorted((tmp / name / "bags").iterdir())


def scores(out: Path) -> dict[str, tuple[float, float]]:
    with open(out / "metrics.csv") as f:
        row = next(csv.DictReader(f))
    return {s: (float(row[f"corr_{s}"]), float(row[f"nrmse_{s}"])) for s in ("u", "w", "q", "theta")}


def test_the_comparison_tells_the_robots_c_corr_from_table_2s(flight_bag, tmp_path):
    flight, truth = flight_bag
    assert truth["theta"].max() > math.radians(15)                   # the robot flew the step
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(flight)["topics_with_message_count"]}
    assert counts["/mocap/odometry"] == 1000 and counts["/pilot/setpoint"] == 499

    results = {}
    for c_corr, name in ((ROBOT_C_CORR, "same_c_corr"), (0.175, "table2_c_corr")):
        sims = simulate_trial(tmp_path, flight, c_corr, name)
        assert [b.name for b in sims] == ["nominal_r0", "nominal_r1", "nominal_r2"]
        out = tmp_path / f"compare_{name}"
        assert main(["compare", "--measured", str(flight), "--simulated", *map(str, sims), "--out", str(out),
                     "--published", "nominal", "--name", name]) == 0
        assert (out / "compare.png").stat().st_size > 10_000
        assert "Nominal" in (out / "metrics.md").read_text()           # the paper's row alongside
        results[name] = scores(out)

    same, other = results["same_c_corr"], results["table2_c_corr"]
    for s in ("u", "w", "q", "theta"):
        assert same[s][0] > 0.97, (s, same)                            # corr
    for s in ("u", "theta"):
        assert same[s][1] < 0.05, (s, same)                            # NRMSE
        # Table 2's c_corr flies a different flight (≈ 55° instead of ≈ 18°): clearly worse
        assert other[s][1] > 4 * same[s][1], (s, same, other)


def test_the_converted_flight_replays_with_its_timing(flight_bag):
    rclpy = pytest.importorskip("rclpy")
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from flapping_sil.bags.replay import ReplayOptions
    from test_replay import replay_to

    flight, _ = flight_bag
    recorded = [(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.pose.pose.orientation.y)
                for _, msg in iter_decoded(flight, ["/mocap/odometry"])]
    rclpy.init()
    node = rclpy.create_node("paper_replay_listener")
    got: list[tuple[int, int, float, int]] = []
    node.create_subscription(Odometry, "/mocap/odometry", lambda m, info: got.append(
        (m.header.stamp.sec, m.header.stamp.nanosec, m.pose.pose.orientation.y, info["source_timestamp"])),
        QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE))
    rate = 4.0
    proc = replay_to(node, flight, ReplayOptions(rate=rate, topics=("/mocap/odometry",)),
                     lambda: len(got) >= len(recorded))
    assert proc.returncode == 0, proc.stderr
    assert [g[:3] for g in got] == recorded                           # every sample, in order, intact
    span = (got[-1][3] - got[0][3]) * 1e-9
    flown = (recorded[-1][0] + recorded[-1][1] * 1e-9) - (recorded[0][0] + recorded[0][1] * 1e-9)
    assert span >= 0.9 * flown / rate                                 # never faster than asked
    assert span < flown                                               # and faster than recorded
