"""replay: publishes a recorded bag's topics with their original timing.

The schedule (which message when, rate, start offset, loop, topic selection, remapping,
/clock ticks, QoS) is :mod:`flapping_sil.bags.replay`; this node creates one publisher
per topic and sends the stored CDR bytes unchanged, from a playback thread that sleeps
until each message is due (the executor has nothing to serve). Ends after the last
message (never, with ``loop``), once reliable readers have acknowledged everything.
"""

from __future__ import annotations

import sys
import threading
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from flapping_sil.bags import replay
from flapping_sil.bags.qos import QosSpec
from flapping_sil.bags.reader import BagError
from flapping_sil.nodes import common



def qos_of(spec: QosSpec) -> QoSProfile:
    """rclpy's profile for a replay QoS (policy names are the enums' names in lower case)."""
    profile = QoSProfile(history=HistoryPolicy[spec.history.upper()], depth=spec.depth,
                         reliability=ReliabilityPolicy[spec.reliability.upper()],
                         durability=DurabilityPolicy[spec.durability.upper()],
                         liveliness=LivelinessPolicy[spec.liveliness.upper()])
    for name, ns in (("deadline", spec.deadline_ns), ("lifespan", spec.lifespan_ns),
                     ("liveliness_lease_duration", spec.liveliness_lease_ns)):
        if ns is not None:
            setattr(profile, name, Duration(nanoseconds=ns))
    return profile


def _ranged(description: str, lo: float, hi: float) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, floating_point_range=[
        FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


class ReplayNode(Node):
    def __init__(self) -> None:
        super().__init__("replay")
        strings = Parameter.Type.STRING_ARRAY   # typed, no default: unset means "none"
        declared = {name: self.declare_parameter(name, default, descriptor).value for name, default, descriptor in (
            ("bag", "", ParameterDescriptor(description="rosbag2 folder (or .mcap file) to replay")),
            ("rate", 1.0, _ranged("playback speed factor (2.0 = twice as fast)", 1e-3, 1e3)),
            ("start_offset_s", 0.0, _ranged("skip the bag's first seconds", 0.0, 1e9)),
            ("loop", False, ParameterDescriptor(description="start over after the last message")),
            ("topics", strings, ParameterDescriptor(description="replay only these topics")),
            ("topics_regex", "", ParameterDescriptor(
                description="also replay topics whose whole name matches this regular expression")),
            ("exclude", strings, ParameterDescriptor(description="topics to leave out")),
            ("remap", strings, ParameterDescriptor(description="OLD:=NEW: publish the bag's topic OLD on NEW")),
            ("clock_hz", 0.0, _ranged("publish /clock with the bag time at this rate (0: no clock)", 0.0, 1e4)),
            ("wait_for_subscribers_s", 0.0, _ranged(
                "before playing, wait up to this long for every topic to have a subscriber", 0.0, 3600.0)),
            ("check_crc", True, ParameterDescriptor(
                description="refuse a bag whose chunk or data CRCs show damage (false: skip the check)")))}
        bag = declared["bag"]
        if not bag:
            raise common.ConfigError(self.get_name(), "bag", "parameter not set: -p bag:=path/to/bag")
        try:
            options = replay.ReplayOptions(
                rate=declared["rate"], start_offset_s=declared["start_offset_s"], loop=declared["loop"],
                topics=tuple(declared["topics"] or ()), regex=declared["topics_regex"],
                exclude=tuple(declared["exclude"] or ()), remap=replay.parse_remap(declared["remap"] or ()),
                clock_hz=declared["clock_hz"], check_crc=declared["check_crc"])
            self.plan = replay.plan_replay(bag, options)
            classes = {t.out_name: (replay.message_class(t), t.qos) for t in self.plan.topics.values()}
        except BagError as exc:
            raise common.ConfigError(self.get_name(), "bag", str(exc)) from None
        self.pubs = {topic: self.create_publisher(cls, topic, qos_of(qos)) for topic, (cls, qos) in classes.items()}
        if options.clock_hz > 0:
            self.pubs[replay.CLOCK_TOPIC] = self.create_publisher(Clock, replay.CLOCK_TOPIC, common.CLOCK_QOS)
        self.wait_s = declared["wait_for_subscribers_s"]
        self.finished = False
        self.exit_code = 0
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name="replay", daemon=True)
        self._thread.start()

    def _play(self) -> None:
        try:
            self._wait_for_subscribers()
            loop = " (looping)" if self.plan.options.loop else ""
            self.get_logger().info(
                f"replaying {len(self.plan.topics)} topics ({self.plan.message_count} messages in the bag) from "
                f"{self.plan.summary.path}, from {self.plan.options.start_offset_s} s at "
                f"{self.plan.options.rate}x{loop}")
            start = time.monotonic()
            for event in self.plan.events():
                delay = start + event.due_s - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return
                if self._stop.is_set():
                    return
                if event.data is None:
                    msg = Clock()
                    msg.clock.sec, msg.clock.nanosec = divmod(event.bag_time_ns, 1_000_000_000)
                    self.pubs[event.topic].publish(msg)
                else:
                    self.pubs[event.topic].publish(event.data)
                    self.published += 1
            common.flush(*self.pubs.values())
            self.get_logger().info(f"replay done: {self.published} messages in {time.monotonic() - start:.3f} s")
        except BagError as exc:
            self.get_logger().error(str(exc))
            self.exit_code = 1
        except Exception:
            if not self.context.ok():
                return        # stopped (Ctrl-C) while publishing: the context went away under us
            self.exit_code = 1
            raise
        finally:
            self.finished = True

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_s
        while time.monotonic() < deadline and not self._stop.is_set():
            waiting = [t for t, pub in self.pubs.items()
                       if t != replay.CLOCK_TOPIC and pub.get_subscription_count() == 0]
            if not waiting:
                return
            self._stop.wait(0.05)

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join()
        super().destroy_node()


def main() -> None:
    sys.exit(common.run_node(ReplayNode))


if __name__ == "__main__":
    main()
