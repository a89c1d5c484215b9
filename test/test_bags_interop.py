"""Every kind of bag this project writes is read completely by independent readers:
rosbags (on the folder, with the project's message types registered from their .msg
files), mcap's own reader, mcap_ros2's decoder, and ``pymcap-cli doctor
--strict-message-order`` finds no error nor warning. Every file's log times never go back
(:func:`assert_log_time_monotonic`: what the upstream ``mcap doctor --strict-message-order``
requires, across chunks too, which pymcap-cli's checks only within a chunk); with
``MCAP_CLI`` naming an upstream ``mcap`` executable, its doctor runs on every file as well.
The kinds covered:

- BagWriter: plain, zstd, lz4, split by size, split by duration, recovered after SIGKILL;
- a recording by the real node graph;
- the published-data converter (``flapping-sil import-dataverse``, bags/dataverse.py):
  two runs of test_dataverse's synthetic flights, zstd, and lz4 without a frequency log
  (NaN set-point frequencies);
- batch-engine exports (bags/export.py ``export_run``) of a short flight: uncompressed in
  small chunks, lz4 (zstd: the reference bags);
- the 18 reference bags shipped under bags/<scenario>/<variant>/ (``flapping-sil
  reproduce``, zstd), exactly those in docs/reproduction.md's table.

The BagWriter and graph bags are compared with test_bags_writer's ``fingerprint`` (the
values its synthetic messages carry). The others, whose topics and types fingerprint does
not know, with :func:`check_all_fields_everywhere`: metadata.yaml's counts are what every
reader finds, the readers name the same types, and rosbags and mcap_ros2 decode every
field of every message (:func:`fields`, by name, each from its own type definition:
rosbags' typestore, the ``ros2msg`` schema stored in the bag) to the same value; each
test also checks some values against what was written (the flight, the batch arrays).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.reader import read_ros2_messages
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flapping_sil.bags.reader import read_metadata
from flapping_sil.bags.recover import recover
from test_bags_writer import TICK_HZ, expected, fingerprint, killed_recording, record
from test_dataverse import cells, flight, save

ROOT = Path(__file__).resolve().parents[1]
TICKS = 450             # 0.88 s of the graph: 3 files when split

Values = Callable[[str, Any], tuple]


@lru_cache(maxsize=1)
def typestore() -> Any:
    """ROS 2 Kilted's types plus this project's, from the package's own .msg files."""
    store = get_typestore(Stores.ROS2_KILTED)
    types: dict = {}
    for path in sorted((ROOT / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"flapping_sil/msg/{path.stem}"))
    store.register(types)
    return store


# ------------------------------------------------------------------ every field, by name
_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(m: Any) -> tuple[str, ...]:
    """A decoded message's fields in definition order: for rosbags those of its type in
    the typestore (its dataclass also lists the constants), for mcap_ros2 the
    ``__slots__`` it gives each class it builds from the bag's schema (the fields only)."""
    cls = type(m)
    names = _FIELD_NAMES.get(cls)
    if names is None:
        if dataclasses.is_dataclass(cls):
            names = tuple(name for name, _ in typestore().fielddefs[m.__msgtype__][1])
        else:
            names = tuple(cls.__slots__)
        _FIELD_NAMES[cls] = names
    return names


class _NaN:
    """The mark a NaN is compared as (NaN != NaN, so a float NaN would never match)."""

    def __repr__(self) -> str:
        return "NaN"


NAN = _NaN()


def _float(x: float) -> Any:
    return NAN if x != x else x


def _value(v: Any) -> Any:
    kind = type(v)
    if kind is float:
        return NAN if v != v else v
    if kind is int or kind is str or kind is bool:
        return v
    if kind is np.ndarray or kind.__name__ == "array":      # rosbags' numpy arrays, array.array
        items = v.tolist()
        return tuple(map(_float, items)) if items and type(items[0]) is float else tuple(items)
    if kind is list or kind is tuple:
        return tuple(map(_value, v))
    if kind is bytes or kind is bytearray or kind is memoryview:
        return tuple(v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return _float(float(v))
    return fields(v)


def fields(m: Any) -> tuple:
    """Every field of a decoded message, recursively, as ((name, value), ...): the same for
    the message decoded by rosbags and by mcap_ros2 when both read the same values under
    the same field names (arrays as tuples, NaN as :data:`NAN`)."""
    return tuple((name, _value(getattr(m, name))) for name in _field_names(m))


def all_fields(_topic: str, m: Any) -> tuple:
    return fields(m)


def field(values: tuple, path: str) -> Any:
    """One field of :func:`fields`' result by dotted path: ``field(v, "header.stamp.sec")``."""
    for name in path.split("."):
        values = dict(values)[name]
    return values


# ------------------------------------------------------------------------------ readers
def read_with_rosbags(bag: Path, values: Values = fingerprint, types: dict[str, str] | None = None
                      ) -> dict[str, list[tuple]]:
    """Per topic, ``values`` of every message rosbags reads; its topic -> type in ``types``."""
    store = typestore()
    out: dict[str, list[tuple]] = {}
    with Reader(bag) as reader:
        if types is not None:
            types.update({c.topic: c.msgtype for c in reader.connections})
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                values(connection.topic, store.deserialize_cdr(raw, connection.msgtype)))
    return out


def read_with_mcap(bag: Path, values: Values = fingerprint) -> tuple[dict[str, int], dict[str, list[tuple]]]:
    """Counts from mcap's seeking reader and values from mcap_ros2's decoder, file by file."""
    counts: dict[str, int] = {}
    decoded: dict[str, list[tuple]] = {}
    for name in read_metadata(bag)["relative_file_paths"]:
        with open(bag / name, "rb") as f:
            reader = make_reader(f)
            for _, channel, _ in reader.iter_messages(log_time_order=True):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        for m in read_ros2_messages(str(bag / name)):
            decoded.setdefault(m.channel.topic, []).append(values(m.channel.topic, m.ros_msg))
    return counts, decoded


def mcap_types(bag: Path) -> dict[str, str]:
    """Topic -> type as the schemas in the bag's MCAP files name it."""
    schemas: dict[str, str] = {}
    for name in read_metadata(bag)["relative_file_paths"]:
        with open(bag / name, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None, f"{bag / name}: no summary section"
        schemas.update({c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()})
    return schemas


def listed_types(bag: Path) -> dict[str, str]:
    """Topic -> type as metadata.yaml lists it."""
    return {t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
            for t in read_metadata(bag)["topics_with_message_count"]}


# pymcap-cli's own command line (its cyclopts app, the one the executable runs), fed many
# files in one process: the executable spends 0.7 s importing before each file's 0.5 s.
_DOCTOR_MANY = """
import json, sys
from pymcap_cli.cli import app
for path in sys.argv[1:]:
    try:
        rc = app(["doctor", "--strict-message-order", "--format", "jsonl", path], result_action="return_value")
    except SystemExit as exc:
        rc = exc.code
    print(json.dumps({"type": "exit", "path": path, "rc": rc}), flush=True)
"""


class Doctor:
    """``pymcap-cli doctor`` on each of many files, in one background process started at
    once; :meth:`result` waits for one file's result only."""

    def __init__(self, paths: list[Path], timeout_s: float = 300.0) -> None:
        self._stderr = tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen([sys.executable, "-c", _DOCTOR_MANY, *map(str, paths)],
                                     stdout=subprocess.PIPE, stderr=self._stderr, text=True)
        self._watchdog = threading.Timer(timeout_s, self.proc.kill)
        self._watchdog.daemon = True
        self._watchdog.start()
        self._done: dict[str, dict[str, Any]] = {}
        self._summary: dict[str, Any] | None = None
        self._findings: list[dict[str, Any]] = []

    def result(self, path: Path) -> dict[str, Any]:
        """``pymcap-cli doctor`` of one file: exit code (0 = no error, 1 = errors), its JSON
        summary (None if doctor failed before writing one) and the findings above info level."""
        key = str(path)
        while key not in self._done:
            text = self.proc.stdout.readline()
            if not text:
                self.proc.wait()
                self._stderr.seek(0)
                raise AssertionError(f"doctor ended (exit {self.proc.returncode}) before {key}: "
                                     f"{self._stderr.read()[-3000:]}")
            if not text.startswith("{"):
                continue
            line = json.loads(text)
            if line["type"] == "finding" and line["severity"] != "info":
                self._findings.append(line)
            elif line["type"] == "summary":
                self._summary = line
            elif line["type"] == "exit":
                self._done[line["path"]] = {"rc": line["rc"], "summary": self._summary, "findings": self._findings}
                self._summary, self._findings = None, []
        return self._done[key]

    def stop(self) -> None:
        """End the process if it still runs (a test failed before reading all results)."""
        self._watchdog.cancel()
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.proc.stdout.close()
        self._stderr.close()


def bag_files(bag: Path) -> list[Path]:
    return [bag / name for name in read_metadata(bag)["relative_file_paths"]]


def assert_log_time_monotonic(path: Path) -> None:
    """Log times in file order (chunk after chunk) never go back: the upstream ``mcap doctor
    --strict-message-order`` rule (each message against the latest log time before it in
    the file)."""
    latest, back = 0, []
    with open(path, "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, Message):
                if record.log_time < latest:
                    back.append((record.channel_id, record.log_time, latest))
                latest = max(latest, record.log_time)
    assert not back, f"{path}: {len(back)} messages logged before the latest one, first {back[:3]}"


def upstream_doctor(path: Path) -> None:
    """The upstream ``mcap doctor --strict-message-order`` (the executable ``MCAP_CLI`` names,
    when set): exit 0 and nothing reported."""
    cli = os.environ.get("MCAP_CLI")
    if not cli:
        return
    proc = subprocess.run([cli, "doctor", "--strict-message-order", str(path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and not (proc.stdout + proc.stderr).strip(), (path, proc.stdout, proc.stderr)


def assert_doctor_clean(bag: Path, doctored: Doctor) -> None:
    """doctor on every file of the bag: exit 0, no error, no warning (message order strict),
    and as many messages as metadata.yaml lists for the file; log times never go back."""
    listed = {f["path"]: f["message_count"] for f in read_metadata(bag)["files"]}
    for path in bag_files(bag):
        result = doctored.result(path)
        assert result["rc"] == 0 and result["summary"] and result["summary"]["errors"] == 0, result
        assert result["summary"]["warnings"] == 0, result["findings"]
        assert result["summary"]["messages"] == listed[path.name], (path, result["summary"])
        assert_log_time_monotonic(path)
        upstream_doctor(path)


def check_everywhere(bag: Path, want: dict[str, list[tuple]]) -> None:
    info = read_metadata(bag)
    assert info["message_count"] == sum(len(v) for v in want.values())
    got = read_with_rosbags(bag)
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in want.items()}
    assert got == want
    counts, values = read_with_mcap(bag)
    assert counts == {t: len(v) for t, v in want.items()}
    assert values == want
    doctored = Doctor(bag_files(bag))
    try:
        assert_doctor_clean(bag, doctored)
    finally:
        doctored.stop()


def check_all_fields_everywhere(bag: Path, doctored: Doctor | None = None) -> dict[str, list[tuple]]:
    """A bag of any topics and types: metadata.yaml's counts (total, per topic, per file)
    are what rosbags, mcap and mcap_ros2 find; the three name the same type per topic;
    rosbags and mcap_ros2 decode every field of every message to the same value; doctor
    (``doctored``, if started earlier on the bag's files) is clean. Returns the messages'
    :func:`fields` per topic, in log-time order."""
    own = doctored is None
    doctored = doctored or Doctor(bag_files(bag))        # runs while the readers read
    try:
        info = read_metadata(bag)
        listed = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
        rosbags_types: dict[str, str] = {}
        got = read_with_rosbags(bag, all_fields, rosbags_types)
        found = {t: len(v) for t, v in got.items()}
        assert found == {t: n for t, n in listed.items() if n}
        assert info["message_count"] == sum(found.values()) == sum(f["message_count"] for f in info["files"])
        counts, values = read_with_mcap(bag, all_fields)
        assert counts == found
        assert {t: len(v) for t, v in values.items()} == found
        for topic, messages in got.items():       # topic by topic, so a failure names one message
            for k, (a, b) in enumerate(zip(messages, values[topic])):
                assert a == b, f"{bag}: {topic} message {k}: rosbags {a} != mcap_ros2 {b}"
        assert rosbags_types == mcap_types(bag) == listed_types(bag)
        assert_doctor_clean(bag, doctored)
    finally:
        if own:
            doctored.stop()
    return got


def stamps(messages: list[tuple]) -> list[int]:
    return [field(m, "header.stamp.sec") * 10**9 + field(m, "header.stamp.nanosec") for m in messages]


# ------------------------------------------------------------------------- BagWriter, graph
@pytest.mark.parametrize("options", [
    {},
    {"compression": "zstd"},
    {"compression": "lz4"},
    {"max_bag_size": 350 * 1024, "chunk_size": 32 * 1024},
    {"max_bag_duration_s": 0.35, "compression": "zstd"},
], ids=["plain", "zstd", "lz4", "split-size", "split-duration-zstd"])
def test_written_bags_read_completely_by_rosbags_mcap_and_doctor(tmp_path: Path, options: dict) -> None:
    bag = record(tmp_path / "bag", TICKS, **options)
    if "max_bag_size" in options or "max_bag_duration_s" in options:
        assert len(read_metadata(bag)["files"]) > 1
    check_everywhere(bag, expected(TICKS))


def test_bag_recovered_after_sigkill_is_read_by_rosbags(tmp_path: Path) -> None:
    ticks = int(1.2 * TICK_HZ)
    bag = tmp_path / "bag"
    killed_recording(bag, ticks, compression="zstd", max_bag_duration_s=0.5)
    with pytest.raises(FileNotFoundError, match="metadata"):   # before recovery rosbags cannot read it
        read_with_rosbags(bag)
    recover(bag)
    got = read_with_rosbags(bag)
    want = expected(ticks)
    assert got and all(v == want[t][:len(v)] for t, v in got.items())
    check_everywhere(bag, got)


def test_bag_recorded_by_the_node_graph_reads_everywhere(tmp_path: Path) -> None:
    from flapping_sil.cli.graph import run_graph

    bag = tmp_path / "bag"
    with open(tmp_path / "graph.log", "w") as log:
        rc = run_graph(ROOT / "config/scenarios/step_30_nominal.yaml", 0, {}, bag=bag, log=log)
    assert rc == 0, (tmp_path / "graph.log").read_text()[-3000:]
    info = read_metadata(bag)
    listed = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    got = read_with_rosbags(bag)
    assert {t: len(v) for t, v in got.items()} == {t: n for t, n in listed.items() if n}
    counts, values = read_with_mcap(bag)
    assert values == got
    assert listed["/imu"] > 1000
    doctored = Doctor(bag_files(bag))
    try:
        assert_doctor_clean(bag, doctored)          # log time = receive time, kept monotonic
    finally:
        doctored.stop()


# ------------------------------------------------------------------ published-data converter
@pytest.mark.parametrize("compression, nan_frequency", [
    ("zstd", False),
    ("lz4", True),
], ids=["zstd", "lz4-nan-frequency"])
def test_converted_flight_bags_read_completely_everywhere(tmp_path: Path, compression: str,
                                                          nan_frequency: bool) -> None:
    from flapping_sil.bags.dataverse import import_dataverse

    a, b = flight(1.0, seed=1), flight(0.6, seed=2, t0=10.0)
    if nan_frequency:               # no frequency log: every set point's frequency is NaN
        for run in (a, b):
            del run["struct"]["onboard"]["frequency"]
    mat = save(tmp_path / "nimble.mat", experiment003=cells(a, b))
    report = import_dataverse([mat], tmp_path / "out", compression=compression)
    assert len(report.bags) == 2
    doctored = Doctor([path for written in report.bags for path in bag_files(written.bag)])
    try:
        for written, run in zip(report.bags, (a, b)):
            check_converted_bag(written, run, check_all_fields_everywhere(written.bag, doctored), nan_frequency)
    finally:
        doctored.stop()


def check_converted_bag(written: Any, run: dict, got: dict[str, list[tuple]], nan_frequency: bool) -> None:
    """The readers' messages are the run the converter says it wrote, and the flight's."""
    from flapping_sil.bags.dataverse import TOPICS

    assert {t: len(v) for t, v in got.items()} == {t: n for t, n in written.counts.items() if n}
    assert set(got) == set(TOPICS)
    tr = run["truth"]
    assert len(got["/mocap/odometry"]) == tr["t"].size and len(got["/imu"]) == tr["tg"].size
    assert stamps(got["/mocap/odometry"]) == [round((t - tr["t_origin"]) * 1e9) for t in tr["t"]]
    np.testing.assert_allclose([field(m, "pose.pose.position.z") for m in got["/mocap/odometry"]], tr["z"],
                               rtol=0, atol=1e-12)
    frequency = [field(m, "frequency") for m in got["/pilot/setpoint"]]
    if nan_frequency:
        assert frequency == [NAN] * tr["ta"].size
        assert len(got["/actuator_state"]) == tr["t"].size        # the dihedral only
    else:
        np.testing.assert_allclose(frequency, np.interp(tr["ta"], tr["tf"], tr["f"]), rtol=0, atol=1e-12)
        assert len(got["/actuator_state"]) == tr["t"].size + tr["tf"].size


# ------------------------------------------------------------------- batch-engine exports
@pytest.fixture(scope="module")
def flown() -> tuple[Any, Any, Any]:
    """One run of the nominal step, cut to 0.4 s (205 ticks): enough for every topic."""
    from flapping_sil.engine.batch import simulate
    from flapping_sil.engine.scenario import build_runs, load_scenario

    scenario = dataclasses.replace(load_scenario(ROOT / "config/scenarios/step_30_nominal.yaml"), duration_s=0.4)
    runs = build_runs(scenario, repeats=1)
    return scenario, runs, simulate(runs, scenario.n_ticks, scenario.settings(), progress=False)


@pytest.mark.parametrize("options", [       # zstd: as the reference bags below
    {"compression": "none", "chunk_size": 16 * 1024},
    {"compression": "lz4", "with_mocap": True},
], ids=["plain-small-chunks", "lz4-with-mocap"])
def test_exported_run_bags_read_completely_everywhere(flown: tuple, tmp_path: Path, options: dict) -> None:
    from flapping_sil.bags.export import ALL_TOPICS, TOPIC_TYPES, export_run, run_custom_data

    scenario, runs, results = flown
    options = dict(options)
    topics = ALL_TOPICS + (("/mocap/odometry",) if options.pop("with_mocap", False) else ())
    bag = export_run(results, 0, tmp_path / "bag", attitude_source=runs[0].autopilot.attitude_source,
                     custom_data=run_custom_data(runs[0]), topics=topics, mocap=runs[0].mocap, **options)
    got = check_all_fields_everywhere(bag)
    n = scenario.n_ticks
    # one message a tick; /tf every 4th (the plant's 128 Hz), /clock every 8th (64 Hz), /tf_static once;
    # the mocap's delivered samples (200 Hz, dropouts, the last ones arriving after the end)
    delivered = int(np.count_nonzero(results.mocap["valid"][0] & (results.mocap["arrival"][0] <= results.time[-1])))
    assert {t: len(v) for t, v in got.items()} == {**{t: n for t in ALL_TOPICS}, "/tf": len(range(0, n, 4)),
                                                   "/clock": len(range(0, n, 8)), "/tf_static": 1,
                                                   **({"/mocap/odometry": delivered} if len(topics) > len(ALL_TOPICS)
                                                      else {})}
    assert listed_types(bag) == {t: TOPIC_TYPES[t] for t in topics}
    want_stamps = [round(k / 512 * 1e9) for k in range(n)]
    assert [field(m, "clock.sec") * 10**9 + field(m, "clock.nanosec") for m in got["/clock"]] == want_stamps[::8]
    assert all(stamps(got[t]) == want_stamps for t in ALL_TOPICS if t not in ("/clock", "/tf", "/tf_static"))
    run = results.run(0)
    tf = [field(m, "transforms")[0] for m in got["/tf"]]
    assert stamps(tf) == want_stamps[::4]
    assert [field(t, "transform.translation.z") for t in tf] == list(run["y_pos_z"][::4])
    assert len(field(got["/tf_static"][0], "transforms")) == 2
    assert [field(m, "pose.pose.position.z") for m in got["/ground_truth"]] == list(run["y_pos_z"])
    assert [field(m, "angular_velocity.y") for m in got["/imu"]] == list(run["gyro_y"])
    assert [field(m, "position")[0] for m in got["/actuator_state"]] == list(run["dihedral"])
    assert [field(m, "tick") for m in got["/autopilot/status"]] == list(range(n))
    assert [field(m, "command_filtered") for m in got["/autopilot/status"]] == list(run["cmd_filtered"])
    assert [field(m, "dihedral") for m in got["/autopilot/actuator_cmd"]] == list(run["cmd_dihedral_cmd"])
    if options.get("chunk_size"):
        with open(bag / read_metadata(bag)["relative_file_paths"][0], "rb") as f:
            assert len(make_reader(f).get_summary().chunk_indexes) > 1


# ---------------------------------------------------------------- shipped reference bags
REFERENCE_BAGS = sorted(p.parent for p in (ROOT / "bags").glob("*/*/metadata.yaml"))
# as docs/reproduction.md describes them (flapping_sil/cli/reproduce.py REFERENCE_TOPICS;
# not imported: that module costs 3 s of imports)
REFERENCE_TOPICS = ("/ground_truth", "/pilot/setpoint", "/autopilot/status", "/actuator_state")


def documented_reference_bags() -> list[Path]:
    """The bags listed in docs/reproduction.md's 'Reference bags' table."""
    text = (ROOT / "docs/reproduction.md").read_text()
    section = text.split("## Reference bags", 1)[1].split("\n## ", 1)[0]
    return sorted(ROOT / "bags" / m for m in re.findall(r"^\| `\.\./bags/([^`]+)` \|", section, flags=re.M))


def test_the_shipped_reference_bags_are_the_documented_ones() -> None:
    documented = documented_reference_bags()
    assert len(documented) == 18 and len(set(documented)) == 18     # a new scenario: update this too
    assert REFERENCE_BAGS == documented
    from flapping_sil.cli.reproduce import SCENARIO_ORDER

    # every scenario of the paper has its bags (hover_hold is the claims' own, without a step)
    assert {bag.parent.name for bag in REFERENCE_BAGS} == set(SCENARIO_ORDER)


@pytest.fixture(scope="module")
def reference_doctor(request: pytest.FixtureRequest) -> Any:
    """doctor on the files of every reference bag this session tests, in two background
    processes taking them in test order, so it runs while the readers read (the 18 bags
    take doctor 9 s)."""
    selected = [item.callspec.params["bag"] for item in request.session.items
                if getattr(item, "originalname", None) == "test_reference_bag_reads_completely_everywhere"]
    files = [path for bag in selected for path in bag_files(bag)]
    shares = [files[0::2], files[1::2]]
    doctors = [Doctor(share) for share in shares if share]
    owner = {str(path): d for d, share in zip(doctors, shares) for path in share}

    class Dispatch:
        def result(self, path: Path) -> dict[str, Any]:
            return owner[str(path)].result(path)

    try:
        yield Dispatch()
    finally:
        for d in doctors:
            d.stop()


@pytest.mark.parametrize("bag", REFERENCE_BAGS, ids=[f"{p.parent.name}/{p.name}" for p in REFERENCE_BAGS])
def test_reference_bag_reads_completely_everywhere(bag: Path, reference_doctor: Any) -> None:
    from flapping_sil.bags.export import TOPIC_TYPES

    info = read_metadata(bag)
    assert info["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    got = check_all_fields_everywhere(bag, reference_doctor)
    assert set(got) == set(REFERENCE_TOPICS)
    assert listed_types(bag) == {t: TOPIC_TYPES[t] for t in REFERENCE_TOPICS}
    n = len(got["/autopilot/status"])
    assert {len(v) for v in got.values()} == {n} and n > 100
    custom = info["custom_data"]
    assert (custom["scenario"], custom["variant"]) == (bag.parent.name, bag.name)
    assert Path(custom["scenario_file"]).name == f"{bag.parent.name}.yaml"
    rate = json.loads(custom["autopilot_parameters"])["control_rate_hz"]
    every = rate / json.loads(custom["reference_rate_hz"])
    assert every == 4                                         # "every 4th control tick (128 Hz)"
    ticks = [4 * k for k in range(n)]                         # from tick 0
    assert [field(m, "tick") for m in got["/autopilot/status"]] == ticks
    assert all(stamps(v) == [round(k / rate * 1e9) for k in ticks] for v in got.values())
    assert info["duration"]["nanoseconds"] == round(ticks[-1] / rate * 1e9)
