"""Batch-engine runs exported as rosbag2 bags: values, counts, metadata, readers, errors."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from flapping_sil.bags import cdr
from flapping_sil.bags.export import (
    ALL_TOPICS, TOPIC_ACTUATOR_STATE, TOPIC_CLOCK, TOPIC_COMMAND, TOPIC_GROUND_TRUTH, TOPIC_IMU, TOPIC_SETPOINT,
    TOPIC_STATUS, TOPIC_TF, TOPIC_TF_STATIC, TOPIC_TYPES, ExportError, export_run, run_custom_data,
)
from flapping_sil.bags.reader import iter_decoded, iter_raw, read_metadata, stamp_ns
from flapping_sil.bags.writer import BagWriteError
from flapping_sil.engine.batch import simulate
from flapping_sil.engine.results import Results
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.frames import quaternion_to_pitch
from flapping_sil.paths import config_dir


@pytest.fixture(scope="module")
def flown():
    """Two repeats of the nominal step, cut to 1.3 s (the 30° step starts at 1 s)."""
    scenario = load_scenario(config_dir() / "scenarios" / "step_30_nominal.yaml")
    scenario = dataclasses.replace(scenario, duration_s=1.3)
    runs = build_runs(scenario, repeats=2)
    results = simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)
    return scenario, runs, results


def _export(flown, path: Path, **kw) -> Path:
    _, runs, results = flown
    kw.setdefault("attitude_source", runs[1].autopilot.attitude_source)
    return export_run(results, 1, path, **kw)


def _counts(n_ticks: int, topics=ALL_TOPICS, tf_every: int = 4, clock_every: int = 8) -> dict[str, int]:
    """Messages per topic of an export of n ticks: one per tick, /tf every tf_every-th
    (128 Hz of 512 by default), /clock every clock_every-th (64 Hz), /tf_static once."""
    special = {TOPIC_TF: len(range(0, n_ticks, tf_every)) if tf_every else 0, TOPIC_TF_STATIC: 1,
               TOPIC_CLOCK: len(range(0, n_ticks, clock_every))}
    return {t: special.get(t, n_ticks) for t in topics}


def _by_topic(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for raw, msg in iter_decoded(bag):
        out.setdefault(raw.topic, []).append((raw, msg))
    return out


def test_exported_values_decode_to_the_batch_arrays_exactly(flown, tmp_path):
    scenario, runs, results = flown
    bag = _export(flown, tmp_path / "bag", custom_data=run_custom_data(runs[1]))
    run = results.run(1)
    n = scenario.n_ticks
    topics = _by_topic(bag)
    assert {t: len(items) for t, items in topics.items()} == _counts(n)
    for topic, items in topics.items():
        assert all(raw.type == TOPIC_TYPES[topic] for raw, _ in items)
        if topic in (TOPIC_TF, TOPIC_TF_STATIC):
            continue                                # below
        stamps = [(m.clock.sec * 10**9 + m.clock.nanosec) if topic == TOPIC_CLOCK else stamp_ns(m) for _, m in items]
        assert stamps == [round(k / 512 * 1e9) for k in range(0, n, 8 if topic == TOPIC_CLOCK else 1)], topic
        assert all(raw.log_time == raw.publish_time == s for (raw, _), s in zip(items, stamps))

    def column(topic, get):
        return np.array([get(m) for _, m in topics[topic]])

    gt = topics[TOPIC_GROUND_TRUTH][0][1]
    assert (gt.header.frame_id, gt.child_frame_id) == ("odom", "base_link")
    np.testing.assert_array_equal(column(TOPIC_GROUND_TRUTH, lambda m: m.pose.pose.position.x), run["y_pos_x"])
    np.testing.assert_array_equal(column(TOPIC_GROUND_TRUTH, lambda m: m.pose.pose.position.z), run["y_pos_z"])
    np.testing.assert_array_equal(column(TOPIC_GROUND_TRUTH, lambda m: m.twist.twist.linear.x), run["u"])
    np.testing.assert_array_equal(column(TOPIC_GROUND_TRUTH, lambda m: m.twist.twist.linear.z), run["w"])
    np.testing.assert_array_equal(column(TOPIC_GROUND_TRUTH, lambda m: m.twist.twist.angular.y), run["q"])
    pitch = column(TOPIC_GROUND_TRUTH, lambda m: quaternion_to_pitch(m.pose.pose.orientation.w, m.pose.pose.orientation.x,
                                                                     m.pose.pose.orientation.y, m.pose.pose.orientation.z))
    np.testing.assert_allclose(pitch, run["theta"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(column(TOPIC_IMU, lambda m: m.angular_velocity.y), run["gyro_y"])
    np.testing.assert_array_equal(column(TOPIC_IMU, lambda m: m.linear_acceleration.z), run["accel_z"])
    imu = topics[TOPIC_IMU][0][1]
    assert imu.header.frame_id == "imu_link" and imu.orientation.w == 1.0 and imu.orientation_covariance[0] == -1.0
    np.testing.assert_array_equal(column(TOPIC_SETPOINT, lambda m: m.pitch), run["pitch_sp"])
    np.testing.assert_array_equal(column(TOPIC_SETPOINT, lambda m: m.frequency), run["freq_sp"])
    np.testing.assert_array_equal(column(TOPIC_SETPOINT, lambda m: m.tick), np.arange(n))
    np.testing.assert_array_equal(column(TOPIC_COMMAND, lambda m: m.dihedral), run["cmd_dihedral_cmd"])
    np.testing.assert_array_equal(column(TOPIC_COMMAND, lambda m: m.frequency_left), run["cmd_freq_cmd_left"])
    np.testing.assert_array_equal(column(TOPIC_STATUS, lambda m: m.pitch_ref), run["theta_ref"])
    np.testing.assert_array_equal(column(TOPIC_STATUS, lambda m: m.pitch_measured), run["theta_meas"])
    np.testing.assert_array_equal(column(TOPIC_STATUS, lambda m: m.command_filtered), run["cmd_filtered"])
    assert {m.attitude_source for _, m in topics[TOPIC_STATUS]} == {runs[1].autopilot.attitude_source}
    np.testing.assert_array_equal(column(TOPIC_ACTUATOR_STATE, lambda m: m.position[0]), run["dihedral"])
    np.testing.assert_allclose(column(TOPIC_ACTUATOR_STATE, lambda m: m.velocity[1]), 2 * math.pi * run["freq_left"],
                               rtol=0, atol=0)
    assert np.ptp(run["pitch_sp"]) > 0 and np.ptp(run["theta"]) > math.radians(5)   # the data moved

    # /tf: odom -> base_link = ground truth, every 4th tick; /tf_static: once, first, identities
    (raw_static, static), = topics[TOPIC_TF_STATIC]
    assert raw_static.log_time == 0 and [(t.header.frame_id, t.child_frame_id) for t in static.transforms] == \
        [("base_link", "imu_link"), ("mocap", "odom")]
    for t in static.transforms:
        assert stamp_ns(t) == 0
        assert [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z] == [0, 0, 0]
        assert [t.transform.rotation.w, t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z] == \
            [1, 0, 0, 0]
    ticks = range(0, n, 4)
    tfs = [m.transforms for _, m in topics[TOPIC_TF]]
    assert all(len(t) == 1 for t in tfs)
    tf = [t[0] for t in tfs]
    assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {("odom", "base_link")}
    assert [stamp_ns(t) for t in tf] == [round(k / 512 * 1e9) for k in ticks]
    assert [raw.log_time for raw, _ in topics[TOPIC_TF]] == [stamp_ns(t) for t in tf]
    np.testing.assert_array_equal([t.transform.translation.x for t in tf], run["y_pos_x"][::4])
    np.testing.assert_array_equal([t.transform.translation.z for t in tf], run["y_pos_z"][::4])
    gt = [m.pose.pose.orientation for _, m in topics[TOPIC_GROUND_TRUTH]][::4]
    assert [(t.transform.rotation.w, t.transform.rotation.y) for t in tf] == [(q.w, q.y) for q in gt]


def test_metadata_counts_and_custom_data(flown, tmp_path):
    scenario, runs, _ = flown
    bag = _export(flown, tmp_path / "bag", custom_data=run_custom_data(runs[1], {"note": "x"}))
    info = read_metadata(bag)
    assert info["message_count"] == sum(_counts(scenario.n_ticks).values())
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == \
        _counts(scenario.n_ticks)
    custom = info["custom_data"]
    assert custom["scenario"] == "step_30_nominal" and custom["variant"] == "nominal" and custom["note"] == "x"
    assert json.loads(custom["repeat"]) == 1 and json.loads(custom["seed"]) == runs[1].seed
    assert json.loads(custom["plant_parameters"])["dihedral_correction"] == runs[1].plant.record.dihedral_correction
    assert json.loads(custom["autopilot_parameters"])["pd"]["kd"] == runs[1].autopilot.pd.kd
    # the MCAP's own rosbag2 record carries the same metadata
    from mcap.reader import make_reader

    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"])["rosbag2_bagfile_information"]["custom_data"] == custom


def test_rosbags_reads_every_message_with_the_same_values(flown, tmp_path):
    from rosbags.highlevel import AnyReader

    scenario, _, results = flown
    bag = _export(flown, tmp_path / "bag", compression="lz4")
    with AnyReader([bag], default_typestore=cdr.typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == _counts(scenario.n_ticks)
        cmds = [reader.deserialize(raw, c.msgtype).dihedral
                for c, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == TOPIC_COMMAND])]
    np.testing.assert_array_equal(cmds, results["cmd_dihedral_cmd"][1])


def test_tf_rate_as_the_plants(flown, tmp_path):
    scenario, _, _ = flown
    n = scenario.n_ticks
    every_tick = _by_topic(_export(flown, tmp_path / "a", topics=[TOPIC_TF, TOPIC_TF_STATIC], tf_rate_hz=512))
    assert [stamp_ns(m.transforms[0]) for _, m in every_tick[TOPIC_TF]] == [round(k / 512 * 1e9) for k in range(n)]
    none = read_metadata(_export(flown, tmp_path / "b", topics=[TOPIC_TF, TOPIC_TF_STATIC], tf_rate_hz=0))
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in none["topics_with_message_count"]} == \
        {TOPIC_TF: 0, TOPIC_TF_STATIC: 1}


def test_clock_rate_as_the_plants(flown, tmp_path):
    scenario, _, _ = flown
    n = scenario.n_ticks
    for rate, every in ((512, 1), (64, 8), (1, 512)):
        clock = _by_topic(_export(flown, tmp_path / f"c{rate}", topics=[TOPIC_CLOCK], clock_rate_hz=rate))[TOPIC_CLOCK]
        assert [m.clock.sec * 10**9 + m.clock.nanosec for _, m in clock] == \
            [round(k / 512 * 1e9) for k in range(0, n, every)], rate


def test_subset_decimation_and_zstd(flown, tmp_path):
    scenario, _, results = flown
    bag = _export(flown, tmp_path / "bag", topics=[TOPIC_GROUND_TRUTH, TOPIC_STATUS], every=4, compression="zstd")
    topics = _by_topic(bag)
    assert set(topics) == {TOPIC_GROUND_TRUTH, TOPIC_STATUS}
    ticks = [m.tick for _, m in topics[TOPIC_STATUS]]
    assert ticks == list(range(0, scenario.n_ticks, 4))
    assert [stamp_ns(m) for _, m in topics[TOPIC_GROUND_TRUTH]] == [round(k / 512 * 1e9) for k in ticks]
    np.testing.assert_array_equal([m.twist.twist.linear.x for _, m in topics[TOPIC_GROUND_TRUTH]],
                                  results["u"][1][::4])
    from mcap.reader import make_reader

    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        chunks = list(make_reader(f).get_summary().chunk_indexes)
    assert chunks and all(c.compression == "zstd" for c in chunks)


def test_topic_names_types_and_qos_match_the_node_graph():
    pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from flapping_sil import topics
    from flapping_sil.bags import export
    from flapping_sil.nodes import common
    from flapping_sil.nodes.logger_node import TOPICS

    for topic, type_name in TOPIC_TYPES.items():
        assert TOPICS[topic][1] == type_name
    for name in ("CLOCK", "IMU", "GROUND_TRUTH", "ACTUATOR_STATE", "SETPOINT", "COMMAND", "STATUS", "TF", "TF_STATIC"):
        # the names a graph in the root namespace records (the nodes use them relative)
        assert getattr(export, f"TOPIC_{name}") == topics.in_namespace("/" + getattr(common, f"TOPIC_{name}").lstrip("/"), "/")
    for topic in set(TOPIC_TYPES) & set(topics.TOPIC_QOS["lockstep"]):   # as the lockstep nodes offer it
        offered, ours = export._offered(topic), common.topic_qos(topic, "lockstep")
        assert offered["depth"] == ours.depth
        assert (offered["durability"] == "transient_local") == (ours.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        assert (offered["reliability"] == "reliable") == (ours.reliability == ReliabilityPolicy.RELIABLE)
    # /tf as the plant offers it at its default rate, /tf_static as tf2's static broadcaster
    assert (export._tf_qos(4)["depth"], export._tf_qos(4)["durability"]) == (1024, "volatile")
    assert (common.TF_QOS.depth, common.TF_QOS.durability) == (1024, DurabilityPolicy.VOLATILE)
    assert (export._TF_STATIC_QOS["depth"], export._TF_STATIC_QOS["durability"]) == (1, "transient_local")
    assert (common.TF_STATIC_QOS.depth, common.TF_STATIC_QOS.durability) == (1, DurabilityPolicy.TRANSIENT_LOCAL)


def test_messages_equal_what_the_nodes_publish(flown, tmp_path):
    """Each exported message, read with rclpy, equals the one the plant/pilot/autopilot
    node builds from the same numbers (nodes/convert.py and the nodes' own fields)."""
    pytest.importorskip("rclpy")
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu, JointState

    from tf2_msgs.msg import TFMessage

    from flapping_sil.msg import ActuatorCommand, AutopilotStatus, PilotSetpoint
    from flapping_sil.nodes import common, convert

    scenario, runs, results = flown
    bag = _export(flown, tmp_path / "bag", topics=[t for t in ALL_TOPICS if t != TOPIC_CLOCK])
    classes = {TOPIC_IMU: Imu, TOPIC_GROUND_TRUTH: Odometry, TOPIC_ACTUATOR_STATE: JointState,
               TOPIC_COMMAND: ActuatorCommand, TOPIC_SETPOINT: PilotSetpoint, TOPIC_STATUS: AutopilotStatus,
               TOPIC_TF: TFMessage, TOPIC_TF_STATIC: TFMessage}
    rows: dict[str, list] = {}
    for m in iter_raw(bag):
        rows.setdefault(m.topic, []).append(deserialize_message(m.data, classes[m.topic]))
    run = results.run(1)
    n_x, n_y = runs[1].plant.n_state, runs[1].plant.n_output
    for k in (0, 300, scenario.n_ticks - 1):
        stamp = common.stamp_of_tick(k, 1 / 512)
        x, y = results.data[1, k, :n_x], results.data[1, k, n_x:n_x + n_y]
        imu = np.array([run[n][k] for n in ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")])
        cmd = ActuatorCommand(tick=k, dihedral=run["cmd_dihedral_cmd"][k], frequency_left=run["cmd_freq_cmd_left"][k],
                              frequency_right=run["cmd_freq_cmd_right"][k])
        cmd.header.stamp = stamp
        sp = PilotSetpoint(tick=k, mode=int(run["mode"][k]), pitch=run["pitch_sp"][k], dihedral=run["dihedral_sp"][k],
                           frequency=run["freq_sp"][k])
        sp.header.stamp = stamp
        st = AutopilotStatus(tick=k, pitch_setpoint=run["pitch_sp"][k], pitch_ref=run["theta_ref"][k],
                             rate_ref=run["q_ref"][k], accel_ref=run["a_ref"][k], pitch_measured=run["theta_meas"][k],
                             rate_measured=run["q_meas"][k], command_raw=run["cmd_raw"][k],
                             command_filtered=run["cmd_filtered"][k], saturated=bool(run["cmd_saturated"][k]),
                             attitude_source=runs[1].autopilot.attitude_source)
        st.header.stamp = stamp
        expected = {
            TOPIC_IMU: convert.imu_message(imu, stamp),
            TOPIC_GROUND_TRUTH: convert.ground_truth_message(y, stamp),
            TOPIC_ACTUATOR_STATE: convert.actuator_state_message(x, runs[1].plant.state_names, stamp),
            TOPIC_COMMAND: cmd, TOPIC_SETPOINT: sp, TOPIC_STATUS: st,
        }
        for topic, msg in expected.items():
            assert rows[topic][k] == msg, (topic, k)
        if k % 4 == 0:
            assert rows[TOPIC_TF][k // 4] == convert.tf_message(y, stamp), k
    assert rows[TOPIC_TF_STATIC] == [convert.tf_static_message(common.stamp_of_tick(0, 1 / 512))]


# ------------------------------------------------------------------------ errors
def test_bad_requests_fail_clearly(flown, tmp_path):
    scenario, runs, results = flown
    src = runs[0].autopilot.attitude_source
    with pytest.raises(ExportError, match="choose from"):
        export_run(results, 0, tmp_path / "a", attitude_source=src, topics=["/nope"])
    with pytest.raises(ExportError, match="out of range"):
        export_run(results, 2, tmp_path / "b", attitude_source=src)
    with pytest.raises(ExportError, match="attitude_source"):
        export_run(results, 0, tmp_path / "c", attitude_source="gps")
    with pytest.raises(ExportError, match="compression"):
        export_run(results, 0, tmp_path / "d", attitude_source=src, compression="bz2")
    with pytest.raises(ExportError, match="json.dumps"):
        export_run(results, 0, tmp_path / "e", attitude_source=src, custom_data={"repeat": 1})
    with pytest.raises(ExportError, match="every"):
        export_run(results, 0, tmp_path / "f", attitude_source=src, every=0)
    with pytest.raises(ExportError, match="tf_rate_hz 100 Hz must be 0 .no /tf. or the tick rate 512 Hz divided"):
        export_run(results, 0, tmp_path / "g", attitude_source=src, tf_rate_hz=100.0)
    for rate in (0, 100.0):        # /clock cannot be left out: every sim-time node needs it
        with pytest.raises(ExportError, match=f"clock_rate_hz {rate:g} Hz must be the tick rate 512 Hz divided"):
            export_run(results, 0, tmp_path / "h", attitude_source=src, clock_rate_hz=rate)
    assert not any(tmp_path.iterdir()), "a refused export must not leave a bag behind"
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagWriteError, match="already exists"):
        export_run(results, 0, tmp_path / "exists", attitude_source=src)


def test_results_without_settings_need_the_rate(flown, tmp_path):
    _, runs, results = flown
    path = results.save(tmp_path / "r.npz")
    loaded = Results.load(path)
    with pytest.raises(ExportError, match="control_rate_hz"):
        export_run(loaded, 0, tmp_path / "a", attitude_source="mocap", topics=[TOPIC_STATUS])
    bag = export_run(loaded, 0, tmp_path / "b", attitude_source="mocap", topics=[TOPIC_STATUS], control_rate_hz=512.0)
    assert [m.tick for _, m in iter_decoded(bag)] == list(range(results.data.shape[1]))


def test_missing_and_non_finite_signals_are_refused(flown, tmp_path):
    _, runs, results = flown
    keep = [i for i, n in enumerate(results.names) if n != "theta_ref"]
    partial = Results(results.time, tuple(results.names[i] for i in keep), results.data[:, :, keep],
                      results.mocap, results.metadata, results.settings)
    with pytest.raises(ExportError, match="theta_ref.*/autopilot/status"):
        export_run(partial, 0, tmp_path / "a", attitude_source="mocap")
    # a signal the other topics do not need is no obstacle to them
    export_run(partial, 0, tmp_path / "b", attitude_source="mocap", topics=[TOPIC_GROUND_TRUTH])
    data = results.data.copy()
    data[0, 100, results.names.index("y_vel_u")] = np.nan
    broken = Results(results.time, results.names, data, results.mocap, results.metadata, results.settings)
    with pytest.raises(ExportError, match="'y_vel_u' is non-finite from sample 100"):
        export_run(broken, 0, tmp_path / "c", attitude_source="mocap")


def test_delayed_commands_cannot_be_exported_as_published(flown, tmp_path):
    scenario, runs, _ = flown
    settings = dataclasses.replace(scenario.settings(), command_delay_ticks=1)
    delayed = simulate(runs[:1], 64, settings, progress=False)
    with pytest.raises(ExportError, match="command_delay_ticks"):
        export_run(delayed, 0, tmp_path / "a", attitude_source="mocap")
    bag = export_run(delayed, 0, tmp_path / "b", attitude_source="mocap",
                     topics=[t for t in ALL_TOPICS if t != TOPIC_COMMAND])
    assert sum(1 for _ in iter_raw(bag)) == sum(_counts(64, [t for t in ALL_TOPICS if t != TOPIC_COMMAND]).values())


def test_a_graph_recording_and_the_export_of_the_same_run_agree(tmp_path):
    """Fly run 0 through the node graph (separate processes, real DDS) with the logger,
    export the batch run, and compare every message of the exported topics."""
    pytest.importorskip("rclpy")
    import io

    from flapping_sil.cli.graph import run_graph

    text = (config_dir() / "scenarios" / "step_30_nominal.yaml").read_text()
    text = text.replace("duration_s: 5.0", "duration_s: 1.2")
    for sub in ("nimble/", "autopilot/"):
        text = text.replace(f"  params: {sub}", f"  params: {config_dir()}/{sub}")
    path = tmp_path / "short.yaml"
    path.write_text(text)
    log = io.StringIO()
    assert run_graph(path, 0, bag=tmp_path / "graph", log=log) == 0, log.getvalue()
    scenario = load_scenario(path)
    run = build_runs(scenario)[0]
    results = simulate([run], scenario.n_ticks, scenario.settings(), progress=False)
    exported = export_run(results, 0, tmp_path / "export", attitude_source=run.autopilot.attitude_source)

    def messages(bag):
        out: dict[tuple[str, int], object] = {}
        for raw, msg in iter_decoded(bag, ALL_TOPICS):
            stamp = (msg.clock.sec * 10**9 + msg.clock.nanosec) if raw.topic == TOPIC_CLOCK \
                else stamp_ns(msg.transforms[0]) if raw.topic in (TOPIC_TF, TOPIC_TF_STATIC) else stamp_ns(msg)
            assert (raw.topic, stamp) not in out, (raw.topic, stamp)
            out[(raw.topic, stamp)] = msg
        return out

    graph, ours = messages(tmp_path / "graph"), messages(exported)
    assert set(graph) == set(ours) and len(ours) == sum(_counts(scenario.n_ticks).values())
    for key, msg in ours.items():
        _assert_same(msg, graph[key], key)


def _assert_same(a, b, where) -> None:
    if hasattr(a, "__dict__"):
        assert vars(a).keys() == vars(b).keys(), where
        for name in vars(a):
            _assert_same(getattr(a, name), getattr(b, name), (*where, name))
    elif isinstance(a, (list, tuple)) and a and isinstance(a[0], float):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=str(where))
    elif isinstance(a, list) and a and hasattr(a[0], "__dict__"):       # /tf's transforms
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, (*where, i))
    elif isinstance(a, float):
        assert a == pytest.approx(b, abs=1e-9), where
    else:
        assert a == b, where
