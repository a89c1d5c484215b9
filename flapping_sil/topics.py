"""The SIL graph's topic names and history depth: the one definition the nodes, the
recorder and the offline bag writers (batch export, published-data converter) share.
No rclpy here, so the numerics side can name topics too.

The names below are as they resolve for a robot in the root namespace, which is what
offline bags hold. The nodes use the robot topics relative (:func:`relative`), so
``-r __ns:=/nimble1`` moves them to ``/nimble1/imu`` … and several robots share a domain;
``/clock`` and ``/diagnostics`` stay global, as ROS expects (a namespaced lockstep run
remaps its ``/clock`` into its namespace: docs/architecture.md)."""

from dataclasses import dataclass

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

#: Topics each robot has under its own namespace.
ROBOT_TOPICS = (TOPIC_IMU, TOPIC_GROUND_TRUTH, TOPIC_ACTUATOR_STATE, TOPIC_MOCAP, TOPIC_MOCAP_TICK,
                TOPIC_SETPOINT, TOPIC_COMMAND, TOPIC_STATUS)


#: A robot's progress in a multi-robot simulation (its arbitrated plant -> the clock node),
#: under the robot's namespace: the clock's plumbing, not among the recorded SIL topics
#: (/clock holds what the clock node made of it; docs/architecture.md).
TOPIC_SIM_TICK = "/sim/tick"


def relative(topic: str) -> str:
    """The name a node uses for ``topic``: relative for a robot topic, as is for a global one."""
    return topic.lstrip("/") if topic in ROBOT_TOPICS else topic


def in_namespace(topic: str, namespace: str) -> str:
    """Where ``topic`` of a robot in ``namespace`` resolves (global topics do not move)."""
    if topic not in ROBOT_TOPICS:
        return topic
    return f"/{namespace.strip('/')}{topic}" if namespace.strip("/") else topic

#: History depth of the lockstep topics and /clock: a reliable keep-last writer drops its
#: oldest sample when a slow reader (the recorder, on a busy machine) has not acknowledged
#: it yet, so this many ticks (8 s at 512 Hz) of lag are allowed before anything is lost.
LAG_TICKS = 4096


# -- QoS, chosen per topic and mode (docs/architecture.md, "QoS"); nodes/common.py turns
# these into rclpy profiles, the offline bag writers record them as offered.
MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class TopicQos:
    """A topic's QoS by rosbag2's policy names (keep_last history of ``depth``)."""

    reliability: str          # reliable | best_effort
    durability: str           # transient_local | volatile
    depth: int
    why: str


# Lockstep: every message matters and each tick waits for it, so reliable; transient local
# so a node that matches a moment late still gets the first ticks (they key everything by
# tick and ignore what they had); LAG_TICKS deep so a reader the middleware has to resend
# to (the recorder on a loaded machine) loses nothing within 8 s of lag.
_LOCKSTEP = TopicQos("reliable", "transient_local", LAG_TICKS,
                     "each tick waits for it; late joiners get the first ticks; 8 s of recorder lag lose nothing")
# Real time: a robot's own links. The mocap stream comes over a radio link that drops
# packets: sensor-data QoS (best effort, the latest few), which the autopilot tolerates.
# On-board signals and the simulator's own truth are reliable, volatile and shallow: a
# late subscriber gets what comes next, as from a running robot.
_REALTIME_LOSSY = TopicQos("best_effort", "volatile", 5, "a radio link: lossy, only the latest matters (sensor data)")
_REALTIME_LINK = TopicQos("reliable", "volatile", LAG_TICKS,
                          "on-board or simulator link: nothing lost (8 s of reader lag), no history for late joiners")
DIAGNOSTICS_QOS = TopicQos("reliable", "transient_local", 10,
                           "a monitor that matches late still gets the last reports (a start-up failure)")

TOPIC_QOS: dict[str, dict[str, TopicQos]] = {
    "lockstep": {**{t: _LOCKSTEP for t in (TOPIC_CLOCK, *ROBOT_TOPICS, TOPIC_SIM_TICK)},
                 TOPIC_DIAGNOSTICS: DIAGNOSTICS_QOS},
    # (a multi-robot simulation, the one user of /sim/tick, runs in lockstep only)
    "realtime": {**{t: _REALTIME_LINK for t in (TOPIC_CLOCK, *ROBOT_TOPICS, TOPIC_SIM_TICK)},
                 TOPIC_MOCAP: _REALTIME_LOSSY, TOPIC_DIAGNOSTICS: DIAGNOSTICS_QOS},
}


def topic_qos(topic: str, mode: str) -> TopicQos:
    """The QoS the SIL's nodes use for ``topic`` (as it resolves in the root namespace) in ``mode``."""
    if mode not in TOPIC_QOS:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    return TOPIC_QOS[mode][topic]
