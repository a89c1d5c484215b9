"""The SIL graph's topic and frame names and history depths: the one definition the nodes,
the recorder and the offline bag writers (batch export, published-data converter) share.
No rclpy here, so the numerics side can name topics and frames too.

The names below are as they resolve for a robot in the root namespace, which is what
offline bags hold. The nodes use the robot topics relative (:func:`relative`), so
``-r __ns:=/nimble1`` moves them to ``/nimble1/imu`` … and several robots share a domain;
``/clock``, ``/diagnostics``, ``/tf`` and ``/tf_static`` stay global, as ROS expects (a
namespaced lockstep run remaps its ``/clock`` into its namespace: docs/architecture.md);
on /tf a robot's frames carry its namespace instead (:func:`frame_id`)."""

import dataclasses
import math
import signal

TOPIC_CLOCK = "/clock"
TOPIC_IMU = "/imu"
TOPIC_GROUND_TRUTH = "/ground_truth"
TOPIC_ACTUATOR_STATE = "/actuator_state"
TOPIC_MOCAP = "/mocap/odometry"
TOPIC_MOCAP_TICK = "/mocap/tick"
TOPIC_SETPOINT = "/pilot/setpoint"
TOPIC_COMMAND = "/autopilot/actuator_cmd"
TOPIC_STATUS = "/autopilot/status"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
#: The fault timeline of a run with injected faults (flapping_sil/msg/FaultEvent).
TOPIC_FAULTS = "/faults"

#: Wingbeat-resolved robots (the four-bar): the state at each wingbeat's start (the
#: Poincaré section, nav_msgs/Odometry) and the robot-neutral actuator command
#: (flapping_sil/ActuatorControls) a once-per-wingbeat controller answers it with.
TOPIC_SECTION_STATE = "/section_state"
TOPIC_ACTUATOR_CONTROLS = "/actuator_controls"
#: The wingbeat robots' set point: the commanded flight velocity (geometry_msgs/TwistStamped).
TOPIC_VELOCITY_SETPOINT = "/pilot/velocity_setpoint"
WINGBEAT_TOPICS = (TOPIC_SECTION_STATE, TOPIC_VELOCITY_SETPOINT, TOPIC_ACTUATOR_CONTROLS)

#: Global topics every robot of a domain publishes on (a robot's recorder gets the others' too).
SHARED_TOPICS = (TOPIC_DIAGNOSTICS, TOPIC_TF, TOPIC_TF_STATIC)
#: Topics each robot has under its own namespace.
ROBOT_TOPICS = (TOPIC_IMU, TOPIC_GROUND_TRUTH, TOPIC_ACTUATOR_STATE, TOPIC_MOCAP, TOPIC_MOCAP_TICK,
                TOPIC_SETPOINT, TOPIC_COMMAND, TOPIC_STATUS)
#: A robot's topics that only some runs have (the fault timeline: runs with faults).
OPTIONAL_ROBOT_TOPICS = (TOPIC_FAULTS,)


#: A robot's progress in a multi-robot simulation (its arbitrated plant -> the clock node),
#: under the robot's namespace: the clock's plumbing, not among the recorded SIL topics
#: (/clock holds what the clock node made of it; docs/architecture.md).
TOPIC_SIM_TICK = "/sim/tick"

#: The recorder's progress through a lockstep run (std_msgs/UInt64: the sim time [ns] every
#: per-tick topic of the robot has reached), under the robot's namespace: the plant's
#: back-pressure (nodes/step_gate.py), not recorded.
TOPIC_RECORDER_PROGRESS = "/recorder/progress"


def _namespaced(topic: str) -> bool:
    return topic in ROBOT_TOPICS or topic in WINGBEAT_TOPICS or topic in OPTIONAL_ROBOT_TOPICS


def relative(topic: str) -> str:
    """The name a node uses for ``topic``: relative for a robot topic, as is for a global one."""
    return topic.lstrip("/") if _namespaced(topic) else topic


def in_namespace(topic: str, namespace: str) -> str:
    """Where ``topic`` of a robot in ``namespace`` resolves (global topics do not move)."""
    if not _namespaced(topic):
        return topic
    return f"/{namespace.strip('/')}{topic}" if namespace.strip("/") else topic

#: REP-105 frame names, as in the root namespace: the world frame the plant integrates in
#: (ENU, flight direction along east), the FLU body frame, the IMU's frame (coincident
#: with base_link) and the motion-capture world (aligned with odom).
FRAME_ODOM = "odom"
FRAME_BASE_LINK = "base_link"
FRAME_IMU = "imu_link"
FRAME_MOCAP = "mocap"
#: Frames each robot has of its own; the mocap world is the lab's, shared by every robot.
ROBOT_FRAMES = (FRAME_ODOM, FRAME_BASE_LINK, FRAME_IMU)
ALL_FRAMES = (*ROBOT_FRAMES, FRAME_MOCAP)


def frame_id(frame: str, namespace: str = "") -> str:
    """The frame_id of ``frame`` for a robot in ``namespace``: a robot frame carries the
    namespace as a prefix (tf2 style, no leading slash: ``nimble1/base_link`` in /nimble1,
    ``lab/nimble2/odom`` in /lab/nimble2), so several robots share one /tf tree; the
    shared mocap frame does not move."""
    if frame not in ALL_FRAMES:
        raise ValueError(f"{frame!r} is not one of the SIL's frames ({', '.join(ALL_FRAMES)})")
    prefix = namespace.strip("/")
    return f"{prefix}/{frame}" if prefix and frame in ROBOT_FRAMES else frame


@dataclasses.dataclass(frozen=True)
class Frames:
    """The frame_ids one robot's messages carry (:func:`frame_id` of each frame); the
    defaults are the root namespace's."""

    odom: str = FRAME_ODOM
    base_link: str = FRAME_BASE_LINK
    imu_link: str = FRAME_IMU
    mocap: str = FRAME_MOCAP

    @classmethod
    def of(cls, namespace: str) -> "Frames":
        return cls(**{f: frame_id(f, namespace) for f in ALL_FRAMES})

    def __getitem__(self, frame: str) -> str:
        """The frame_id of ``frame`` (its root-namespace name, e.g. ``base_link``)."""
        if frame not in ALL_FRAMES:
            raise KeyError(f"{frame!r} is not one of the SIL's frames ({', '.join(ALL_FRAMES)})")
        return getattr(self, frame)          # the fields are named after the frames


#: (parent, child) of the transforms on /tf_static, both identities: the IMU sits at
#: base_link, the mocap world is aligned with odom.
STATIC_TRANSFORMS = ((FRAME_BASE_LINK, FRAME_IMU), (FRAME_MOCAP, FRAME_ODOM))
#: (parent, child) of the transform on /tf: the ground-truth pose, as on /ground_truth.
DYNAMIC_TRANSFORM = (FRAME_ODOM, FRAME_BASE_LINK)
#: /tf rate by default [Hz]: every 4th tick of 512 Hz, a divisor so TF stamps are ticks.
TF_RATE_HZ = 128
#: /clock rate by default [Hz, sim time]: every 8th tick of 512 Hz. The lockstep nodes key
#: their work by the messages' stamps, not by /clock, which only moves each node's sim-time
#: clock (logs, diagnostics stamps); each /clock message costs every use_sim_time node a
#: delivery, so it goes out at a fraction of the tick rate, as simulators do (Gazebo's
#: gazebo_ros_init publishes /clock at a settable publish_rate). Measured: docs/architecture.md.
CLOCK_RATE_HZ = 64


def every_nth_tick(rate_hz: float, control_rate_hz: float, topic: str, zero_allowed: bool) -> int:
    """Ticks between two messages of a topic sent at ``rate_hz`` (0: none, where allowed);
    tick k carries one when k is a multiple. The rate must divide the tick rate, so every
    stamp is a tick's."""
    if zero_allowed and rate_hz == 0:
        return 0
    ratio = control_rate_hz / rate_hz if rate_hz > 0 else math.nan
    every = round(ratio) if math.isfinite(ratio) else 0
    if every < 1 or abs(ratio - every) > 1e-9 * ratio:
        none = f"0 (no {topic}) or " if zero_allowed else ""
        raise ValueError(f"{rate_hz:g} Hz must be {none}the tick rate {control_rate_hz:g} Hz "
                         f"divided by a whole number (e.g. {control_rate_hz:g}, {control_rate_hz / 2:g}, "
                         f"{control_rate_hz / 4:g})")
    return every


def tf_every(tf_rate_hz: float, control_rate_hz: float) -> int:
    """Ticks between /tf messages (0: no /tf)."""
    return every_nth_tick(tf_rate_hz, control_rate_hz, TOPIC_TF, zero_allowed=True)


def clock_every(clock_rate_hz: float, control_rate_hz: float) -> int:
    """Ticks between /clock messages (a plant always sends /clock)."""
    return every_nth_tick(clock_rate_hz, control_rate_hz, TOPIC_CLOCK, zero_allowed=False)


#: History depth of the real-time links (and of /tf): a reliable keep-last writer drops its
#: oldest sample when a slow reader (the recorder, on a busy machine) has not acknowledged
#: it yet, so this many ticks (8 s at 512 Hz) of lag are allowed before anything is lost.
LAG_TICKS = 4096

#: Lockstep: how far (ticks) the plant may run ahead of what the recorder has received
#: (``recorder/progress``) before it waits for it: the recorder's back-pressure, so no
#: recorder lag, however long, loses a message.
RECORDER_LAG_TICKS = 256

#: History depth of the lockstep topics: the recorder's allowed lag and as much again for
#: the ticks in flight. Shallow on purpose: a transient-local writer serves a late
#: volatile reader (rclpy's default profile) only once its history is full (Fast DDS 3.2,
#: measured: docs/architecture.md, QoS), so 1 s of sim time rather than 8 s.
LOCKSTEP_DEPTH = 2 * RECORDER_LAG_TICKS

#: The recorder reports its progress every this many ticks (and at its end).
RECORDER_PROGRESS_EVERY = 16

#: The exit status of a node whose work succeeded but whose middleware teardown hung
#: holding Python's interpreter lock: its own alarm ended it (nodes/common.py); the graph
#: supervisor counts it as the success it was.
ABANDONED_TEARDOWN_EXIT = -int(signal.SIGALRM)      # as subprocess reports a signal


# -- QoS, chosen per topic and mode (docs/architecture.md, "QoS"); nodes/common.py turns
# these into rclpy profiles, the offline bag writers record them as offered.
MODES = ("lockstep", "realtime")


@dataclasses.dataclass(frozen=True)
class TopicQos:
    """A topic's QoS by rosbag2's policy names (keep_last history of ``depth``)."""

    reliability: str          # reliable | best_effort
    durability: str           # transient_local | volatile
    depth: int
    why: str


# Lockstep: every message matters and each tick waits for it, so reliable; transient local
# so a node that matches a moment late still gets the first ticks (they key everything by
# tick and ignore what they had: a volatile reader can lose a writer's first sample when it
# comes before the writer's first heartbeat, measured here in one of two runs);
# LOCKSTEP_DEPTH deep, which the recorder's back-pressure makes enough for any lag.
_LOCKSTEP = TopicQos("reliable", "transient_local", LOCKSTEP_DEPTH,
                     "each tick waits for it; late joiners get the first ticks; the recorder holds the plant back")
# Real time: a robot's own links. The mocap stream comes over a radio link that drops
# packets: sensor-data QoS (best effort, the latest few), which the autopilot tolerates.
# On-board signals and the simulator's own truth are reliable, volatile and shallow: a
# late subscriber gets what comes next, as from a running robot.
_REALTIME_LOSSY = TopicQos("best_effort", "volatile", 5, "a radio link: lossy, only the latest matters (sensor data)")
_REALTIME_LINK = TopicQos("reliable", "volatile", LAG_TICKS,
                          "on-board or simulator link: nothing lost (8 s of reader lag), no history for late joiners")
DIAGNOSTICS_QOS = TopicQos("reliable", "transient_local", 10,
                           "a monitor that matches late still gets the last reports (a start-up failure)")
FAULTS_QOS = TopicQos("reliable", "transient_local", 100,
                      "a run's fault timeline (a few messages): a recorder or monitor that joins late gets all of it")

TOPIC_QOS: dict[str, dict[str, TopicQos]] = {
    "lockstep": {**{t: _LOCKSTEP for t in (TOPIC_CLOCK, *ROBOT_TOPICS, *WINGBEAT_TOPICS, TOPIC_SIM_TICK)},
                 TOPIC_DIAGNOSTICS: DIAGNOSTICS_QOS, TOPIC_FAULTS: FAULTS_QOS},
    # (a multi-robot simulation, the one user of /sim/tick, runs in lockstep only)
    "realtime": {**{t: _REALTIME_LINK for t in (TOPIC_CLOCK, *ROBOT_TOPICS, *WINGBEAT_TOPICS, TOPIC_SIM_TICK)},
                 TOPIC_MOCAP: _REALTIME_LOSSY, TOPIC_DIAGNOSTICS: DIAGNOSTICS_QOS, TOPIC_FAULTS: FAULTS_QOS},
}


def topic_qos(topic: str, mode: str) -> TopicQos:
    """The QoS the SIL's nodes use for ``topic`` (as it resolves in the root namespace) in ``mode``."""
    if mode not in TOPIC_QOS:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    return TOPIC_QOS[mode][topic]
#: /tf_static: one message holding every static transform, kept for late joiners (tf2's
#: static broadcaster: reliable, transient local, depth 1).
TF_STATIC_DEPTH = 1


def tf_depth(every: int) -> int:
    """History depth of /tf when it has a message every ``every`` ticks: tf2 uses 100, but
    a lockstep plant outruns real time, so the recorder may lag as on the lockstep topics:
    as many messages as LAG_TICKS ticks hold (1024 at 128 of 512 Hz), never fewer than 100."""
    return max(100, LAG_TICKS // max(1, every))
