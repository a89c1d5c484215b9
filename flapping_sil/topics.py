"""The SIL graph's topic names and history depth: the one definition the nodes, the
recorder and the offline bag writers (batch export, published-data converter) share.
No rclpy here, so the numerics side can name topics too.

The names below are as they resolve for a robot in the root namespace, which is what
offline bags hold. The nodes use the robot topics relative (:func:`relative`), so
``-r __ns:=/nimble1`` moves them to ``/nimble1/imu`` … and several robots share a domain;
``/clock`` and ``/diagnostics`` stay global, as ROS expects (a namespaced lockstep run
remaps its ``/clock`` into its namespace: docs/architecture.md)."""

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
