"""The published DelFly Nimble flight data (DataverseNL 10411/YPGWY3, MATLAB structs) as
rosbag2 (MCAP) bags, one per run, on the SIL graph's own topics and types, so replay and
comparison read a flight and a simulation alike (docs/published-data.md has the mapping).

| topic | type | from |
|---|---|---|
| /mocap/odometry | nav_msgs/msg/Odometry | motion_tracking: POS*, ROLL/PITCH/YAW, VEL_BODY*, OM* |
| /imu | sensor_msgs/msg/Imu | onboard.rates OM*_IMU (+ ROLL/PITCH/YAW_IMU as orientation) |
| /pilot/setpoint | flapping_sil/msg/PilotSetpoint | SETpitch (closed loop), FREQright_wing |
| /actuator_state | sensor_msgs/msg/JointState | DIHEDRAL, FREQright_wing |
| /onboard/paparazzi_commands | sensor_msgs/msg/JointState | CMD* as logged (not converted) |

Stamps are the sample times (seconds from the run's first sample); log time = publish
time = stamp. Serialized with :mod:`flapping_sil.bags.cdr` (no rclpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from flapping_sil.bags import cdr
from flapping_sil.bags.nimble_structs import (DataverseError, FileRuns, ImportOptions, Run, Stream,
                                              attitude_quaternion, interpolate_angle, read_file)
from flapping_sil.bags.writer import COMPRESSIONS, BagWriter, BagWriteError, qos_profile
from flapping_sil.topics import (FRAME_BASE_LINK, FRAME_IMU, FRAME_MOCAP, TOPIC_ACTUATOR_STATE, TOPIC_IMU,
                                 TOPIC_MOCAP, TOPIC_SETPOINT, topic_qos)

__all__ = ["DataverseError", "ImportOptions", "ImportReport", "RunBag", "TOPICS", "import_dataverse", "write_run"]

#: The Paparazzi command channels as logged: their mapping to dihedral [rad] and
#: frequency [Hz] is not documented (nimble-model.md infers ±9600 ↔ ±18° only), so they
#: are kept raw instead of being guessed onto /autopilot/actuator_cmd.
TOPIC_RAW_COMMANDS = "/onboard/paparazzi_commands"
TOPICS = {TOPIC_MOCAP: "nav_msgs/msg/Odometry", TOPIC_IMU: "sensor_msgs/msg/Imu",
          TOPIC_SETPOINT: "flapping_sil/msg/PilotSetpoint", TOPIC_ACTUATOR_STATE: "sensor_msgs/msg/JointState",
          TOPIC_RAW_COMMANDS: "sensor_msgs/msg/JointState"}
# As the SIL's logger records the lockstep topics, so a replay offers the same QoS.
_LOCKSTEP = topic_qos(TOPIC_IMU, "lockstep")
QOS = qos_profile(depth=_LOCKSTEP.depth, reliability=_LOCKSTEP.reliability, durability=_LOCKSTEP.durability)
MODE_CLOSED_LOOP = 0
CONTROL_RATE_HZ = 512.0   # Paparazzi main loop (Kajak et al. 2019 §4.1): PilotSetpoint.tick


@dataclass
class RunBag:
    """One written bag: where, how many messages per topic, over how long."""

    bag: Path
    source: Path
    experiment: str
    run: int
    counts: dict[str, int]
    spans: dict[str, tuple[int, int]]   # first and last stamp [ns] per topic
    duration_s: float
    skipped: dict[str, int]             # samples not written, per reason
    warnings: list[str] = field(default_factory=list)

    def rate_hz(self, topic: str) -> float:
        """Mean message rate of a topic from its own stamps."""
        n = self.counts.get(topic, 0)
        if n < 2:
            return math.nan
        first, last = self.spans[topic]
        return (n - 1) / ((last - first) * 1e-9) if last > first else math.nan


AXES_TEXT = {"frd": "frd (aerospace: world x forward, y right, z down; body FRD; pitch > 0 nose up) -> "
                     "REP-103 by the rotation of pi about x",
             "flu": "flu (already REP-103: world x forward, y left, z up; body FLU; pitch > 0 forward), copied"}


@dataclass
class ImportReport:
    options: ImportOptions
    files: list[FileRuns]
    bags: list[RunBag]

    def lines(self) -> list[str]:
        """A readable account: conventions used, bags written (counts, duration), fields
        ignored, warnings."""
        o = self.options
        out = [f"axes: {AXES_TEXT[o.axes]}",
               f"units: angles {o.angles}, rates {o.rate_unit}/s, positions m, velocities m/s"
               + (", aligned position/yaw" if o.aligned else "")
               + f"; DIHEDRAL sign {o.dihedral_sign:+g}"]
        for f in self.files:
            out.append(f"{f.source}: {len(f.runs)} run(s) from {len({r.experiment for r in f.runs})} experiment(s)")
            for b in (b for b in self.bags if b.source == f.source):
                counts = ", ".join(f"{t} {n}" + (f" ({b.rate_hz(t):.0f} Hz)" if n > 1 else "")
                                   for t, n in b.counts.items() if n)
                out.append(f"  wrote {b.bag} ({b.experiment} run {b.run}): {b.duration_s:.2f} s; {counts}")
                skipped = ", ".join(f"{n} {why}" for why, n in b.skipped.items() if n)
                if skipped:
                    out.append(f"    skipped: {skipped}")
                out += [f"    warning: {w}" for w in b.warnings]
            out += [f"  warning: {w}" for w in f.warnings]
            for e in f.empty_runs:
                out.append(f"  skipped empty run: {e}")
            if f.unknown:
                out.append(f"  warning: {len(f.unknown)} field(s) not in the documented layout, ignored: "
                           f"{', '.join(f.unknown)}")
            if f.ignored:
                out.append(f"  not converted ({len(f.ignored)} documented field(s)): {_compact(f.ignored)}")
            if f.skipped_variables:
                out.append(f"  ignored variable(s) that are not structs: {', '.join(f.skipped_variables)}")
        return out


def _compact(paths: list[str], limit: int = 12) -> str:
    shown = ", ".join(paths[:limit])
    return shown + (f", ... and {len(paths) - limit} more" if len(paths) > limit else "")


def bag_name(source: Path, run: Run) -> str:
    return f"{source.stem}_{run.experiment}_run{run.index}"


def import_dataverse(files: Sequence[str | Path], out_dir: str | Path, options: ImportOptions = ImportOptions(),
                     compression: str = "none") -> ImportReport:
    """Convert every run of every file into ``out_dir/<file>_<experiment>_run<k>/``.

    Every file is read and checked before anything is written, so bad input leaves no
    partial output. Raises :class:`DataverseError` on bad input or existing bags.
    """
    if not files:
        raise DataverseError("no input file; give one or more .mat files of the data set")
    if compression not in COMPRESSIONS:
        raise DataverseError(f"compression {compression!r}: use one of {', '.join(COMPRESSIONS)}")
    out_dir = Path(out_dir)
    read = [read_file(f, options) for f in files]
    targets = [(f, run, out_dir / bag_name(f.source, run)) for f in read for run in f.runs]
    names = [t[2] for t in targets]
    if len(set(names)) != len(names):
        raise DataverseError("two inputs give the same bag name (same file name and experiment); rename one")
    existing = [str(p) for p in names if p.exists()]
    if existing:
        raise DataverseError(f"bag folder(s) exist: {', '.join(existing)}; choose a new --out (bags are never "
                             "overwritten)")
    try:
        bags = [write_run(run, bag, f.source, options, compression) for f, run, bag in targets]
    except BagWriteError as exc:
        raise DataverseError(f"writing the bags failed: {exc}") from None
    return ImportReport(options, read, bags)


# -------------------------------------------------------------------------------- messages
def _stamp_ns(t: float) -> int:
    return int(round(t * 1e9))


def _header(t_ns: int, frame: str) -> Any:
    return cdr.new("std_msgs/msg/Header", stamp=cdr.stamp(t_ns), frame_id=frame)


def _vector3(x: float, y: float, z: float) -> Any:
    return cdr.new("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def _quaternion(w: float, x: float, y: float, z: float) -> Any:
    return cdr.new("geometry_msgs/msg/Quaternion", w=float(w), x=float(x), y=float(y), z=float(z))


def _odometry(s: Stream) -> Iterable[tuple[int, bytes]]:
    v = s.values
    zeros = np.zeros(36)   # measured, accuracy not given: >= 0 marks the fields as present
    for i, t in enumerate(s.t):
        t_ns = _stamp_ns(t)
        pose = cdr.new("geometry_msgs/msg/Pose",
                       position=cdr.new("geometry_msgs/msg/Point", x=float(v["x"][i]), y=float(v["y"][i]),
                                        z=float(v["z"][i])),
                       orientation=_quaternion(v["qw"][i], v["qx"][i], v["qy"][i], v["qz"][i]))
        twist = cdr.new("geometry_msgs/msg/Twist", linear=_vector3(v["u"][i], v["v"][i], v["w"][i]),
                        angular=_vector3(v["p"][i], v["q"][i], v["r"][i]))
        msg = cdr.new("nav_msgs/msg/Odometry", header=_header(t_ns, FRAME_MOCAP), child_frame_id=FRAME_BASE_LINK,
                      pose=cdr.new("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=zeros),
                      twist=cdr.new("geometry_msgs/msg/TwistWithCovariance", twist=twist, covariance=zeros))
        yield t_ns, cdr.serialize(msg)


def _imu_orientation(run: Run, t: np.ndarray, axes: str) -> tuple[tuple[np.ndarray, ...], np.ndarray, str]:
    """On-board attitude at the IMU stamps: quaternion, validity, how it was obtained."""
    a = run.attitude
    assert a is not None
    same = a.t.size == t.size and bool(np.all(np.abs(a.t - t) < 1e-6))
    if same:
        angles = [a.values[n] for n in ("roll", "pitch", "yaw")]
        valid = np.all(np.isfinite(angles), axis=0)
        how = "on-board attitude at its own samples"
    else:
        interp = [interpolate_angle(t, a.t, a.values[n]) for n in ("roll", "pitch", "yaw")]
        angles = [x for x, _ in interp]
        valid = np.logical_and.reduce([ok for _, ok in interp])
        how = f"on-board attitude ({a.source}) interpolated linearly onto the gyro samples"
    return attitude_quaternion(*(np.where(valid, x, 0.0) for x in angles), axes), valid, how


def _imu(run: Run, axes: str, notes: dict[str, str], skipped: dict[str, int]) -> list[tuple[int, bytes]]:
    if run.rates is None and run.attitude is None:
        return []
    t = run.rates.t if run.rates is not None else run.attitude.t
    if run.attitude is not None:
        (qw, qx, qy, qz), valid, notes["imu_orientation"] = _imu_orientation(run, t, axes)
    else:
        qw, qx, qy, qz = np.ones(t.size), np.zeros(t.size), np.zeros(t.size), np.zeros(t.size)
        valid = np.zeros(t.size, dtype=bool)
        notes["imu_orientation"] = "none (no on-board attitude log)"
    skipped["IMU samples without orientation (covariance[0] = -1)"] = int(t.size - np.count_nonzero(valid))
    unknown = np.zeros(9)
    unknown[0] = -1.0    # REP-145: this field is not provided
    out = []
    for i, ti in enumerate(t):
        t_ns = _stamp_ns(ti)
        rates = ((run.rates.values["p"][i], run.rates.values["q"][i], run.rates.values["r"][i])
                 if run.rates is not None else (0.0, 0.0, 0.0))
        msg = cdr.new("sensor_msgs/msg/Imu", header=_header(t_ns, FRAME_IMU),
                      orientation=_quaternion(qw[i], qx[i], qy[i], qz[i]) if valid[i] else _quaternion(1, 0, 0, 0),
                      orientation_covariance=np.zeros(9) if valid[i] else unknown,
                      angular_velocity=_vector3(*rates),
                      angular_velocity_covariance=np.zeros(9) if run.rates is not None else unknown,
                      linear_acceleration_covariance=unknown)
        out.append((t_ns, cdr.serialize(msg)))
    return out


def _setpoints(run: Run, notes: dict[str, str], skipped: dict[str, int], warnings: list[str]
               ) -> list[tuple[int, bytes]]:
    a = run.attitude
    if a is None:
        return []
    ok = np.isfinite(a.values["setpoint"])
    skipped["set points with NaN SETpitch"] = int(ok.size - np.count_nonzero(ok))
    t, pitch = a.t[ok], a.values["setpoint"][ok]
    freq = np.full(t.size, np.nan)
    if run.frequency is not None and run.frequency.t.size >= 2:
        f = run.frequency
        step = float(np.median(np.diff(f.t)))     # the log's ends are held for one of its samples
        inside = (t >= f.t[0] - step) & (t <= f.t[-1] + step)
        freq[inside] = np.interp(t[inside], f.t, f.values["f"])
        notes["setpoint_frequency"] = "measured FREQright_wing interpolated onto the set-point samples (not commanded)"
    else:
        notes["setpoint_frequency"] = "NaN: no frequency log"
    missing = int(np.count_nonzero(np.isnan(freq)))
    if missing:
        warnings.append(f"{TOPIC_SETPOINT}: frequency is NaN on {missing} of {t.size} set point(s) "
                        "(no frequency log at those times); a replay must supply its own throttle there")
    out = []
    for ti, p, fi in zip(t, pitch, freq):
        t_ns = _stamp_ns(ti)
        msg = cdr.new("flapping_sil/msg/PilotSetpoint", header=_header(t_ns, FRAME_BASE_LINK), mode=MODE_CLOSED_LOOP,
                      pitch=float(p), dihedral=0.0, frequency=float(fi), tick=int(round(ti * CONTROL_RATE_HZ)))
        out.append((t_ns, cdr.serialize(msg)))
    return out


def _joint_state(t_ns: int, names: list[str], position: Sequence[float], velocity: Sequence[float]) -> bytes:
    return cdr.serialize(cdr.new("sensor_msgs/msg/JointState", header=_header(t_ns, ""), name=names,
                                 position=np.ascontiguousarray(position, dtype=np.float64),
                                 velocity=np.ascontiguousarray(velocity, dtype=np.float64)))


def _actuator_state(run: Run) -> list[tuple[int, bytes]]:
    """Each joint where it was measured: the dihedral on the motion-tracking samples, the
    right wing pair's flapping (velocity 2π f) on the frequency log's; the left wing pair
    is not measured, so it is not published."""
    out = []
    if run.dihedral is not None:
        out += [(_stamp_ns(t), _joint_state(_stamp_ns(t), ["dihedral"], [g], []))
                for t, g in zip(run.dihedral.t, run.dihedral.values["dihedral"])]
    if run.frequency is not None:
        out += [(_stamp_ns(t), _joint_state(_stamp_ns(t), ["flapping_right"], [], [2.0 * math.pi * f]))
                for t, f in zip(run.frequency.t, run.frequency.values["f"])]
    return out


def _raw_commands(run: Run, skipped: dict[str, int]) -> list[tuple[int, bytes]]:
    if run.attitude is None or not run.commands:
        return []
    values = np.array([run.attitude.values[n] for n in run.commands])
    some = np.any(np.isfinite(values), axis=0)
    skipped["command samples all NaN"] = int(some.size - np.count_nonzero(some))
    names = list(run.commands)
    return [(_stamp_ns(t), _joint_state(_stamp_ns(t), names, values[:, i], []))
            for i, t in enumerate(run.attitude.t) if some[i]]


def write_run(run: Run, bag: str | Path, source: str | Path, options: ImportOptions = ImportOptions(),
              compression: str = "none") -> RunBag:
    """Write one converted run as a bag folder; messages in stamp order."""
    notes: dict[str, str] = {}
    warnings = list(run.warnings)
    skipped = {"motion-tracking samples with NaN (dropouts)": run.mocap.dropped}
    if run.rates is not None:
        skipped["gyro samples with NaN"] = run.rates.dropped
    if run.frequency is not None:
        skipped["frequency samples with NaN"] = run.frequency.dropped
    if run.dihedral is not None:
        skipped["DIHEDRAL samples with NaN"] = run.dihedral.dropped
    streams = {TOPIC_MOCAP: list(_odometry(run.mocap)),
               TOPIC_IMU: _imu(run, options.axes, notes, skipped),
               TOPIC_SETPOINT: _setpoints(run, notes, skipped, warnings),
               TOPIC_ACTUATOR_STATE: _actuator_state(run),
               TOPIC_RAW_COMMANDS: _raw_commands(run, skipped)}
    order = {topic: i for i, topic in enumerate(TOPICS)}
    merged = sorted(((t, order[topic], topic, data) for topic, msgs in streams.items() for t, data in msgs),
                    key=lambda m: (m[0], m[1]))
    custom = {
        "converter": "flapping-sil import-dataverse", "source_file": str(Path(source).resolve()),
        "experiment": run.experiment, "run_index": str(run.index), "run_index_base": "1 (MATLAB)",
        "time_origin_s": repr(run.time_origin), "angles_unit": options.angles, "rates_unit": options.rate_unit,
        "axes": options.axes, "aligned": str(options.aligned).lower(), "dihedral_sign": f"{options.dihedral_sign:+g}",
        "raw_commands_topic": TOPIC_RAW_COMMANDS, "raw_commands": ",".join(run.commands), **notes}
    # Offline: chunks close by size only (no wall-clock flushes).
    writer = BagWriter(Path(bag), compression=compression, flush_interval_s=0.0, custom_data=custom)
    try:
        for topic, msgs in streams.items():
            if msgs:
                writer.add_topic(topic, TOPICS[topic], [QOS])
        for t_ns, _, topic, data in merged:
            writer.write(topic, data, t_ns, t_ns)
    finally:
        writer.close()
    counts = {topic: len(msgs) for topic, msgs in streams.items()}
    spans = {topic: (min(t for t, _ in msgs), max(t for t, _ in msgs)) for topic, msgs in streams.items() if msgs}
    duration = (merged[-1][0] - merged[0][0]) * 1e-9 if merged else 0.0
    return RunBag(Path(bag), Path(source), run.experiment, run.index, counts, spans, duration, skipped, warnings)
