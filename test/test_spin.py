"""The message-driven spin loop: every message in order, and timers, services and late
subscriptions still served through the executor."""

from __future__ import annotations

import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from std_msgs.msg import UInt64  # noqa: E402

from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from flapping_sil.nodes.spin import spin_until_finished  # noqa: E402

N = 2000
#: Reliable and deep enough to hold every message of the test, however slowly it is spun
#: (the lockstep history is shallower: the recorder's back-pressure keeps it enough there).
LOCKSTEP_QOS = QoSProfile(depth=4 * N, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Listener(rclpy.node.Node):
    """Counts two topics, subscribing to the second only from a timer (as the logger's discovery does)."""

    def __init__(self, context) -> None:
        super().__init__("spin_test_listener", context=context)
        self.declare_parameter("gain", 1.0)
        self.first: list[int] = []
        self.second: list[int] = []
        self.timer_calls = 0
        self.finished = False
        self.create_subscription(UInt64, "/spin_test/first", self.on_first, LOCKSTEP_QOS)
        self.create_timer(0.05, self.on_timer)

    def on_timer(self) -> None:
        self.timer_calls += 1
        if self.timer_calls == 2:
            self.create_subscription(UInt64, "/spin_test/second", self.on_second, LOCKSTEP_QOS)

    def on_first(self, msg: UInt64) -> None:
        self.first.append(msg.data)
        self.finished = len(self.first) == len(self.second) == N

    def on_second(self, msg: UInt64, info: dict) -> None:          # the with-info callback form
        assert info["source_timestamp"] > 0
        self.second.append(msg.data)
        self.finished = len(self.first) == len(self.second) == N


def test_spin_delivers_everything_in_order_and_still_serves_timers_and_parameters():
    listen_ctx, talk_ctx = rclpy.Context(), rclpy.Context()
    rclpy.init(context=listen_ctx)
    rclpy.init(context=talk_ctx)
    listener = Listener(listen_ctx)
    executor = SingleThreadedExecutor(context=listen_ctx)
    executor.add_node(listener)
    spinner = threading.Thread(target=spin_until_finished, args=(listener, executor))
    talker = rclpy.create_node("spin_test_talker", context=talk_ctx)
    talker_executor = SingleThreadedExecutor(context=talk_ctx)
    talker_executor.add_node(talker)
    try:
        spinner.start()
        first = talker.create_publisher(UInt64, "/spin_test/first", LOCKSTEP_QOS)
        second = talker.create_publisher(UInt64, "/spin_test/second", LOCKSTEP_QOS)
        client = AsyncParameterClient(talker, "spin_test_listener")
        assert client.wait_for_services(timeout_sec=30)
        future = client.set_parameters([Parameter("gain", value=2.5)])
        deadline = time.monotonic() + 30
        while not future.done() and time.monotonic() < deadline:
            talker_executor.spin_once(timeout_sec=0.05)
        assert future.done() and future.result().results[0].successful
        while second.get_subscription_count() < 1 or first.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the late subscription never matched"
            time.sleep(0.02)
        for k in range(N):
            first.publish(UInt64(data=k))
            second.publish(UInt64(data=k))
        spinner.join(timeout=60)
        assert not spinner.is_alive(), (len(listener.first), len(listener.second))
    finally:
        listener.finished = True
        spinner.join(timeout=10)
        executor.shutdown()
        talker_executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
        rclpy.shutdown(context=talk_ctx)
        rclpy.shutdown(context=listen_ctx)
    assert listener.first == list(range(N)) and listener.second == list(range(N))
    assert listener.get_parameter("gain").value == 2.5
    assert listener.timer_calls >= 2


class Scheduled(rclpy.node.Node):
    """A node with a schedule (due_in/on_due) and a batch hook (after_take), as the real-time plant and the autopilot."""

    def __init__(self, context) -> None:
        super().__init__("spin_test_scheduled", context=context)
        self.got: list[int] = []
        self.seen_when_due: list[int] = []
        self.batches: list[int] = []
        self.due_at = time.monotonic() + 3600.0
        self.finished = False
        self.create_subscription(UInt64, "/spin_test/late", lambda m: self.got.append(m.data), LOCKSTEP_QOS)

    def due_in(self) -> float | None:
        return self.due_at - time.monotonic()

    def on_due(self) -> None:
        self.seen_when_due.append(len(self.got))
        self.finished = True

    def after_take(self) -> None:
        self.batches.append(len(self.got))


def test_scheduled_work_comes_after_what_has_arrived_and_on_time():
    """A late node (its work long due when it wakes) first takes what has come, so the
    real-time plant judges each command by its arrival, not by its own lateness; the work
    runs once it is due, not a turn later; after_take comes once a wake-up's messages are in."""
    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        node = Scheduled(context)
        pub = node.create_publisher(UInt64, "/spin_test/late", LOCKSTEP_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        for k in range(5):
            pub.publish(UInt64(data=k))
        time.sleep(0.2)                       # arrived; the work became due meanwhile
        node.due_at = time.monotonic() - 1.0
        spin_until_finished(node, executor)
        assert node.seen_when_due == [5]
        assert node.batches and node.batches[-1] == 5    # (the executor's first turn may take one)

        node.finished, node.seen_when_due = False, []
        node.due_at = time.monotonic() + 0.05
        start = time.monotonic()
        spin_until_finished(node, executor, turn_period_s=5.0)   # no executor turn to rely on
        assert node.seen_when_due and time.monotonic() - start < 1.0
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
