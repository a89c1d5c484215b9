"""logger: records ROS 2 topics, losslessly, to a rosbag2 bag (MCAP storage) — by default the SIL graph's.

Which topics: ``topics`` (names), ``regex`` (names matching it) and ``exclude`` (names
matching it are left out); with neither ``topics`` nor ``regex``, the SIL graph's topics:
those of this node's namespace, or with ``namespaces`` those of every robot listed (a
multi-robot simulation: one bag), and the global ones (/clock, /diagnostics) once.
The SIL's own topics are subscribed at start, so no tick is missed; any other selected
topic is subscribed when it appears in the graph, with the type its publishers announce
and a reader QoS all of them can match. Each topic goes into the bag with the QoS
profiles its publishers offer, as discovered when its first message arrives.

Raw (still serialized) subscriptions, so nothing is decoded on the way; log time is the
receive time and publish time the source time. Reliable readers keep every sample
(keep-all history), so a burst is queued, never overwritten.

When it stops: flying a scenario (``scenario`` set, as in the graph), once every recorded
per-tick topic has the scenario's last tick and the publishers have left (or gone quiet
for ``drain_timeout_s``), or short of it once they have all left (in real time a late node
skips ticks); standalone (no scenario), when stopped. SIGINT/SIGTERM first
write what has already arrived (until nothing more comes, at most ``drain_timeout_s``); a
second signal stops at once. Either way the bag is closed valid. A bag that cannot be written (impossible path, disk full,
file too large) is reported as an ERROR on /diagnostics and in the log, naming the path
and the reason, and ends the node with exit code 4.
"""

from __future__ import annotations

import contextlib
import importlib
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.duration import Duration, Infinite
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_namespace import validate_namespace
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import UInt64, UInt64MultiArray
from tf2_msgs.msg import TFMessage

from flapping_sil import topics as sil_topics
from flapping_sil.bags.progress import ProgressError, RecorderProgress
from flapping_sil.bags.schemas import UnknownType
from flapping_sil.bags.writer import INFINITE, BagWriteError, BagWriter, qos_profile
from flapping_sil.config import ConfigError
from flapping_sil.msg import ActuatorCommand, AutopilotStatus, FaultEvent, PilotSetpoint
from flapping_sil.nodes import common
from flapping_sil.nodes.step_gate import PROGRESS_QOS

WRITE_FAILED = 4   # exit code: the bag could not be written

# topic (as in the root namespace) -> (message class, ROS type name, one message per tick?)
# (/clock goes out at the plant's clock_rate_hz, a fraction of the tick rate)
TOPICS = {
    sil_topics.TOPIC_CLOCK: (Clock, "rosgraph_msgs/msg/Clock", False),
    sil_topics.TOPIC_IMU: (Imu, "sensor_msgs/msg/Imu", True),
    sil_topics.TOPIC_GROUND_TRUTH: (Odometry, "nav_msgs/msg/Odometry", True),
    sil_topics.TOPIC_ACTUATOR_STATE: (JointState, "sensor_msgs/msg/JointState", True),
    sil_topics.TOPIC_MOCAP: (Odometry, "nav_msgs/msg/Odometry", False),
    sil_topics.TOPIC_MOCAP_TICK: (UInt64MultiArray, "std_msgs/msg/UInt64MultiArray", True),
    sil_topics.TOPIC_SETPOINT: (PilotSetpoint, "flapping_sil/msg/PilotSetpoint", True),
    sil_topics.TOPIC_COMMAND: (ActuatorCommand, "flapping_sil/msg/ActuatorCommand", True),
    sil_topics.TOPIC_STATUS: (AutopilotStatus, "flapping_sil/msg/AutopilotStatus", True),
    sil_topics.TOPIC_DIAGNOSTICS: (DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray", False),
    sil_topics.TOPIC_TF: (TFMessage, "tf2_msgs/msg/TFMessage", False),
    sil_topics.TOPIC_TF_STATIC: (TFMessage, "tf2_msgs/msg/TFMessage", False),
    sil_topics.TOPIC_FAULTS: (FaultEvent, "flapping_sil/msg/FaultEvent", False),
}


def known_offered(topic: str, mode: str = "lockstep") -> QoSProfile:
    """The QoS the SIL's nodes publish ``topic`` (a key of TOPICS) with in ``mode``."""
    return {sil_topics.TOPIC_TF: common.TF_QOS,
            # transient local: a recorder started after the plant still gets the static transforms
            sil_topics.TOPIC_TF_STATIC: common.TF_STATIC_QOS}.get(topic) or common.topic_qos(topic, mode)


@dataclass(frozen=True)
class TopicSelection:
    """Which topic names to record: ``topics`` or matching ``include``, minus matching ``exclude``;
    the SIL graph's topics (``defaults``) when neither ``topics`` nor ``include`` is given."""

    topics: tuple[str, ...] = ()
    include: re.Pattern | None = None
    exclude: re.Pattern | None = None
    defaults: frozenset[str] = frozenset(TOPICS)

    @classmethod
    def parse(cls, topics: Sequence[str] | None, include: str, exclude: str, source: str,
              defaults: frozenset[str] = frozenset(TOPICS),
              resolve: Callable[[str], str] | None = None) -> TopicSelection:
        """From parameter values; a bad name or regular expression is a ConfigError saying which.
        ``resolve`` makes a relative name absolute (the node's namespace; default: the root)."""
        names = []
        for name in topics or ():
            if not name or any(c.isspace() for c in name):
                raise ConfigError(source, "topics", f"{name!r} is not a topic name (e.g. /imu)")
            names.append(resolve(name) if resolve else name if name.startswith("/") else "/" + name)
        patterns = []
        for key, text in (("regex", include), ("exclude", exclude)):
            try:
                patterns.append(re.compile(text) if text else None)
            except re.error as exc:
                raise ConfigError(source, key, f"{text!r} is not a regular expression: {exc}") from None
        return cls(tuple(names), *patterns, defaults)

    @property
    def default(self) -> bool:
        return not self.topics and self.include is None

    def wants(self, name: str) -> bool:
        if self.exclude is not None and self.exclude.search(name):
            return False
        if self.default:
            return name in self.defaults
        return name in self.topics or (self.include is not None and self.include.search(name) is not None)


def reader_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """A reader every publisher matches, keeping every sample: reliable and transient local
    only where all offer it (a reliable reader does not match a best-effort writer, nor a
    transient-local reader a volatile one), as rosbag2 adapts its requests to the offers."""
    offered = list(offered)
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    transient = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def _duration(d: Duration) -> dict[str, int]:
    """rosbag2's {sec, nsec}; 0 (rmw's "default") means infinite for these policies."""
    ns = d.nanoseconds
    if ns == 0 or ns >= Infinite.nanoseconds:
        return dict(INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_record(q: QoSProfile) -> dict[str, Any]:
    """A QoS profile in rosbag2's metadata form (policy names in lower case, as rosbag2 writes them)."""
    profile = qos_profile(history=q.history.name.lower(), depth=q.depth, reliability=q.reliability.name.lower(),
                          durability=q.durability.name.lower())
    profile.update(deadline=_duration(q.deadline), lifespan=_duration(q.lifespan),
                   liveliness=q.liveliness.name.lower(),
                   liveliness_lease_duration=_duration(q.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))
    return profile


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type`` (rclpy needs it even for raw subscriptions)."""
    pkg, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        raise UnknownType(f"{type_name}: its Python message package is not installed") from None


def _reason(exc: BaseException) -> str:
    if isinstance(exc, BagWriteError):
        return exc.reason
    return getattr(exc, "strerror", None) or str(exc)


class LoggerNode(Node):
    message_driven = True      # spun by nodes/spin.py: its work comes with its messages

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("logger", **kwargs)
        self.plan = self._declare_plan()
        self.mode = self.plan.mode if self.plan is not None else "lockstep"   # the SIL topics' QoS
        desc = ParameterDescriptor
        self.declare_parameter("bag", "", desc(description="output bag folder (must not exist)", read_only=True))
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, desc(
            description="topics to record (with regex: these and the matching ones; neither: the SIL graph's)",
            read_only=True))
        self.declare_parameter("regex", "", desc(description="record every topic whose name matches (re.search)",
                                                  read_only=True))
        self.declare_parameter("exclude", "", desc(description="leave out every topic whose name matches", read_only=True))
        namespaces = self.declare_parameter("namespaces", Parameter.Type.STRING_ARRAY, desc(
            description="the robot namespaces whose SIL topics to record (a multi-robot simulation, e.g. "
                        "[/nimble1, /nimble2]); empty: this node's own", read_only=True)).value
        self.declare_parameter("compression", "none", desc(description="MCAP chunk compression: none | zstd | lz4", read_only=True))
        self.declare_parameter("chunk_size", 256 * 1024, desc(
            description="MCAP chunk size [bytes]: a crash loses at most the open chunk",
            integer_range=[IntegerRange(from_value=1024, to_value=1 << 30, step=1)], read_only=True))
        self.declare_parameter("flush_interval_s", 0.5, desc(
            description="finish the open chunk at least this often (0 = only by size) [s]",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0, step=0.0)], read_only=True))
        self.declare_parameter("max_bag_size", 0, desc(
            description="split the bag into files of at most this size (0 = one file) [bytes]",
            integer_range=[IntegerRange(from_value=0, to_value=1 << 50, step=1)], read_only=True))
        self.declare_parameter("max_bag_duration_s", 0.0, desc(
            description="split the bag into files of at most this duration (0 = one file) [s]",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e7, step=0.0)], read_only=True))
        self.declare_parameter("discovery_period_s", 0.2, desc(
            description="how often to look for new topics to record [s]",
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0, step=0.0)], read_only=True))
        self.declare_parameter("drain_timeout_s", 2.0, desc(
            description="after the scenario's last tick or a stop signal: longest wait for what is "
                        "still arriving (in a graph, also done once the publishers have left) [s]",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)], read_only=True))
        bag = self.get_parameter("bag").value
        if not bag:
            raise ConfigError(self.get_name(), "bag", "parameter not set: -p bag:=out/run/bag")
        self.bag = Path(bag)
        # the SIL's topics where this logger's namespace (or each robot's) and remappings put them:
        # resolved -> root name
        if namespaces:
            robot_topics = sil_topics.ROBOT_TOPICS + sil_topics.OPTIONAL_ROBOT_TOPICS
            self.sil_topics = {self.resolve_topic_name(t): t for t in TOPICS if t not in robot_topics}
            for namespace in namespaces:
                try:
                    valid = bool(namespace.strip("/")) and validate_namespace("/" + namespace.strip("/"))
                except InvalidNamespaceException:
                    valid = False
                if not valid:
                    raise ConfigError(self.get_name(), "namespaces", f"{namespace!r} is not a robot namespace "
                                                                     "(e.g. /nimble1)")
                self.sil_topics.update({sil_topics.in_namespace(t, namespace): t for t in robot_topics})
        else:
            self.sil_topics = {self.resolve_topic_name(sil_topics.relative(t)): t for t in TOPICS}
        self.selection = TopicSelection.parse(topics.value, self.get_parameter("regex").value,
                                              self.get_parameter("exclude").value, self.get_name(),
                                              frozenset(self.sil_topics), self.resolve_topic_name)
        self.drain_timeout = self.get_parameter("drain_timeout_s").value

        self.counts: dict[str, int] = {}                 # topic -> messages received and handed to the writer
        self.progress: dict[str, tuple[RecorderProgress, Any]] = {}   # per-tick topic -> its robot's progress
        self.in_bag: dict[str, int] = {}                 # topic -> messages in the bag, once it is closed
        self._last_log_time = 0
        self.types: dict[str, str] = {}                  # subscribed topic -> type
        self._subs: dict[str, Any] = {}
        self._registered: set[str] = set()
        self.finished = False
        self.exit_code = 0
        self.failure: str | None = None
        self._complete = False
        self._stop_requested: float | None = None
        self._last_message = time.monotonic()
        self._seen_at_check = -1
        self.pub_diag = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.DIAGNOSTICS_QOS)
        self.writer: BagWriter | None = None
        self._report: tuple[str, str] | None = None       # (level, text) of the closed bag, until logged
        try:
            self.writer = BagWriter(self.bag, compression=self.get_parameter("compression").value,
                                    chunk_size=self.get_parameter("chunk_size").value,
                                    flush_interval_s=self.get_parameter("flush_interval_s").value,
                                    max_bag_size=self.get_parameter("max_bag_size").value,
                                    max_bag_duration_s=self.get_parameter("max_bag_duration_s").value)
        except ValueError as exc:
            raise ConfigError(self.get_name(), "bag options", str(exc)) from None
        except (BagWriteError, OSError) as exc:
            # nobody has matched our diagnostics yet: give a listener a moment to
            self.fail(f"cannot create bag {self.bag}: {_reason(exc)}", listener_wait_s=5.0)
            return
        for topic, root in self.sil_topics.items():
            optional = root in sil_topics.OPTIONAL_ROBOT_TOPICS
            if optional and not (self.plan is not None and self.plan.run.faults):
                continue            # the fault timeline: only a run with faults has one
            if self.selection.wants(topic):
                self.subscribe(topic, TOPICS[root][1], [known_offered(root, self.mode)])
                if optional and topic in self._subs:
                    # in the bag from the start (its one publisher's QoS is known): a topic first
                    # registered at close, after the last message, would sit in an empty chunk,
                    # which the mcap writer drops while its summary still lists the channel
                    self._register(topic)
        # lockstep: each robot's plant waits for what we have received (back-pressure)
        if self.mode == "lockstep":
            for namespace in namespaces or [self.get_namespace()]:
                self._report_progress(namespace, bool(namespaces))
        if not self.selection.default:
            self.create_timer(self.get_parameter("discovery_period_s").value, self.discover)
            self.discover()
        flush_s = self.get_parameter("flush_interval_s").value
        if flush_s > 0:                      # a topic that went quiet still reaches the disk
            self.create_timer(flush_s, self.flush_idle)
        self.create_timer(0.1, self.check_done)
        # Our own stop handling instead of rclpy's (which shuts the context down at once and
        # takes the messages still queued with it): received means recorded.
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_stop_signal)
        what = "until stopped" if self.plan is None else f"until tick {self.plan.n_ticks - 1}"
        self.get_logger().info(f"recording to {self.bag} {what}: "
                               + (", ".join(self._subs) or "no topic yet") + ("" if self.selection.default
                                                                              else " (+ discovered topics)"))

    def _declare_plan(self) -> common.FlightPlan | None:
        """The scenario run, when one is given; standalone recording has none."""
        try:
            return common.declare_flight(self, sim_time=False)    # a recorder stamps on its own clock
        except ConfigError:
            if self.get_parameter("scenario").value:
                raise                                      # a scenario was given, and it is bad
            return None

    # -- subscribing --------------------------------------------------------------------
    def subscribe(self, topic: str, type_name: str, offered: Sequence[QoSProfile]) -> None:
        try:
            cls = message_class(type_name)
        except UnknownType as exc:
            self.warn(f"not recording {topic}: {exc}")
            self.types[topic] = type_name                  # do not try again
            return
        events = SubscriptionEventCallbacks(incompatible_qos=lambda event, t=topic: self.warn(
            f"a publisher on {t} offers a QoS the recorder cannot match (policy "
            f"{str(event.last_policy_kind).rsplit('RMW_QOS_POLICY_', 1)[-1].lower()}); its messages are not recorded"))
        self.types[topic] = type_name
        self._subs[topic] = self.create_subscription(cls, topic, self._recorder(topic), reader_qos(offered),
                                                     raw=True, event_callbacks=events)

    def discover(self) -> None:
        """Subscribe to selected topics that have appeared in the graph."""
        if self.failure is not None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.types or not self.selection.wants(topic):
                continue
            if len(types) != 1:
                self.warn(f"not recording {topic}: published with several types ({', '.join(types)})")
                self.types[topic] = types[0]
                continue
            offered = [i.qos_profile for i in self.remote_publishers(topic)]
            if offered:
                self.get_logger().info(f"recording {topic} ({types[0]})")
                self.subscribe(topic, types[0], offered)

    def remote_publishers(self, topic: str) -> list:
        me = (self.get_name(), self.get_namespace())
        return [i for i in self.get_publishers_info_by_topic(topic) if (i.node_name, i.node_namespace) != me]

    def _register(self, topic: str) -> None:
        """Put ``topic`` in the bag with the QoS its publishers offer (known now: one has sent)."""
        offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
        fallback = [known_offered(self.sil_topics[topic], self.mode)] if topic in self.sil_topics else []
        self.writer.add_topic(topic, self.types[topic], [qos_record(q) for q in offered or fallback])
        self._registered.add(topic)
        self.counts.setdefault(topic, 0)

    def _report_progress(self, namespace: str, several: bool) -> None:
        """Publish, on the robot's recorder/progress, how far its per-tick topics have come."""
        dt = self.plan.dt if self.plan is not None else None
        kinds = {}
        for topic, root in self.sil_topics.items():
            # several robots: each its own topics (their /clock is the clock node's, global)
            ours = sil_topics.in_namespace(root, namespace) == topic and root in sil_topics.ROBOT_TOPICS \
                if several else True
            if topic in self._subs and TOPICS[root][2] and ours:
                if root == sil_topics.TOPIC_MOCAP_TICK:
                    if dt is not None:                  # its data is a tick number
                        kinds[topic] = "tick"
                else:
                    kinds[topic] = "stamp"
        if not kinds:
            return
        name = sil_topics.TOPIC_RECORDER_PROGRESS
        name = "/" + namespace.strip("/") + name if several else name.lstrip("/")
        group = (RecorderProgress(kinds, dt), self.create_publisher(UInt64, name, PROGRESS_QOS))
        self.progress.update({topic: group for topic in kinds})

    def _advance(self, topic: str, data: bytes) -> None:
        """Note a per-tick message's time; every RECORDER_PROGRESS_EVERY-th, report the robot's progress."""
        progress, pub = self.progress[topic]
        try:
            progress.update(topic, data)
        except ProgressError as exc:
            del self.progress[topic], progress.kinds[topic]
            self.warn(f"{topic}: {exc}; the plant's back-pressure no longer counts it")
            return
        if self.counts[topic] % sil_topics.RECORDER_PROGRESS_EVERY == 0:
            reached = progress.reached_ns
            if reached is not None and reached > progress.reported_ns:    # once per step, not once per topic
                progress.reported_ns = reached
                pub.publish(UInt64(data=reached))

    # -- recording ----------------------------------------------------------------------
    def _per_tick(self, topic: str) -> bool:
        """A SIL topic with one message per lockstep tick."""
        return topic in self.sil_topics and TOPICS[self.sil_topics[topic]][2]

    def _shared(self, topic: str) -> bool:
        """A global topic every robot of the domain publishes on (/tf, /diagnostics): another
        run's traffic there says nothing about whether ours is done."""
        return self.sil_topics.get(topic) in sil_topics.SHARED_TOPICS

    def _recorder(self, topic: str) -> Callable[[bytes, dict], None]:
        per_tick = self.plan is not None and self._per_tick(topic)
        shared = self._shared(topic)

        def write(data: bytes, info: dict) -> bool:
            # log time = receive time, kept monotonic as rosbag2's writer does: topics are taken
            # one after another, so one received earlier can be written after a later one
            self._last_log_time = max(int(info["received_timestamp"]), self._last_log_time)
            try:
                if topic not in self._registered:
                    self._register(topic)
                self.writer.write(topic, data, self._last_log_time, int(info["source_timestamp"]))
            except (BagWriteError, OSError) as exc:
                self.fail(f"cannot write bag {getattr(exc, 'path', self.bag)}: {_reason(exc)}")
                return False
            self.counts[topic] += 1
            return True

        def record(data: bytes, info: dict) -> None:
            if self.failure is not None or not write(data, info):
                return
            if not shared:
                self._last_message = time.monotonic()
            if topic in self.progress:
                self._advance(topic, data)
            if per_tick and not self._complete and self.counts[topic] >= self.plan.n_ticks:
                self._complete = all(self.counts.get(t, 0) >= self.plan.n_ticks for t in self._subs
                                     if self._per_tick(t))
        return record

    def flush_idle(self) -> None:
        if self.failure is None and self.writer is not None and self.writer.pending:
            try:
                self.writer.flush()
            except BagWriteError as exc:
                self.fail(f"cannot write bag {exc.path}: {exc.reason}")

    def check_done(self) -> None:
        """Done when asked to stop (a signal) and what had arrived is written: a whole period
        with nothing new, or drain_timeout_s. Flying a scenario, also after the last tick once
        the publishers have left (they flush before leaving) or nothing came for drain_timeout_s,
        or, short of the last tick (real time skips ticks), once they have all left; the
        shared topics do not count there (another robot's plant keeps publishing /tf)."""
        if self.finished:
            return
        # after a stop signal everything still arriving counts; flying, only our own run's topics
        stopping = self._stop_requested is not None
        seen = sum(n for t, n in self.counts.items() if stopping or not self._shared(t))
        quiet = seen == self._seen_at_check
        self._seen_at_check = seen
        now = time.monotonic()
        if stopping:
            if quiet or now - self._stop_requested > self.drain_timeout:
                self.finished = True
        elif quiet and (self._complete or (self.plan is not None and seen)):
            # (not complete, but its publishers have left: a real-time run, whose late
            # nodes skip ticks, so a per-tick topic may not have every tick)
            gone = not any(self.remote_publishers(t) for t in self._subs if not self._shared(t))
            if gone or (self._complete and now - self._last_message > self.drain_timeout):
                self.finished = True

    def _on_stop_signal(self, signum: int, frame: Any) -> None:
        """SIGINT/SIGTERM: write what has arrived (check_done), then close; a second one: close now."""
        if self._stop_requested is not None:
            self.finished = True
            return
        self._stop_requested = time.monotonic()
        self.get_logger().info(f"{signal.Signals(signum).name}: writing what has arrived, then closing the bag")

    # -- reporting ------------------------------------------------------------------------
    def fail(self, message: str, listener_wait_s: float = 0.0) -> None:
        """Stop recording for good: say what and why everywhere, end with WRITE_FAILED."""
        self.failure = message
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        lost = self.writer.unwritten if self.writer is not None else 0
        in_file = sum(self.writer.counts.values()) if self.writer is not None else 0
        self.get_logger().error(f"{message}; recording stopped: {in_file} messages are "
                                f"in the file, {lost} received ones were lost with the failed write. "
                                "Free space or choose another bag folder")
        deadline = time.monotonic() + listener_wait_s
        while self.pub_diag.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        self.report(DiagnosticStatus.ERROR, message)
        common.flush(self.pub_diag, timeout_s=2.0)
        self.exit_code = WRITE_FAILED
        self.finished = True

    def warn(self, message: str) -> None:
        self.get_logger().warning(message)
        self.report(DiagnosticStatus.WARN, message)

    def report(self, level: int, message: str) -> None:
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(), hardware_id="flapping_sil",
                                  message=message)
        status.values = [KeyValue(key="bag", value=str(self.bag)),
                         KeyValue(key="messages", value=str(sum(self.counts.values())))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def summary(self) -> str:
        """Messages per topic in the bag (the writer's count: after a failed write, those in the file)."""
        return ", ".join(f"{t} {n}" for t, n in self.in_bag.items()) or "no messages"

    def close_outputs(self) -> None:
        """Finish the bag; run_node calls this before the (time-limited) middleware teardown,
        then report_outputs once that time limit is armed (the report goes out over /rosout)."""
        if self.writer is not None:
            with _signals_held():
                self._close()

    def report_outputs(self) -> None:
        """Log what close_outputs left in the bag, once."""
        if self._report is not None:
            level, text = self._report
            self._report = None
            self._final_log(level, text)

    def destroy_node(self) -> None:
        self.close_outputs()
        self.report_outputs()
        super().destroy_node()

    def _close(self) -> None:
        failure: BaseException | None = None
        try:
            for topic in self._subs:            # subscribed but silent: still listed, with 0 messages
                if topic not in self._registered:
                    self._register(topic)
            self.writer.close()
        except (BagWriteError, OSError) as exc:
            failure = exc
        self.in_bag = self.writer.counts
        if failure is None:
            self._report = ("INFO", f"bag {self.bag}: {self.summary()}")
        else:
            lost = self.writer.unwritten
            self._report = ("ERROR", f"bag {self.bag} left unfinished ({_reason(failure)}): "
                                     f"run 'flapping-sil recover {self.bag}'; in the file: {self.summary()}"
                                     + (f"; {lost} received messages lost with the failed write" if lost else ""))
            self.exit_code = WRITE_FAILED
        self.writer = None

    def _final_log(self, level: str, text: str) -> None:
        """Log, also after a signal has shut the context down (then /rosout is gone)."""
        if self.context.ok():
            (self.get_logger().error if level == "ERROR" else self.get_logger().info)(text)
        else:
            print(f"[{level}] [{self.get_name()}]: {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ignore SIGINT/SIGTERM while the bag is finished: a second Ctrl-C (or the graph's
    SIGTERM after its SIGINT) must not leave it half-written."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def main() -> None:
    sys.exit(common.run_node(LoggerNode))


if __name__ == "__main__":
    main()
