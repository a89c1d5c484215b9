"""Spinning a message-driven node: its subscriptions straight from a wait set of its own.

rclpy's ``SingleThreadedExecutor.spin_once`` rebuilds a wait set over every entity of
the node (subscriptions, the six parameter services, timers, QoS event handlers, guard
conditions) and runs one callback per call: in the lockstep graph, where each node
handles a few messages per tick, that bookkeeping cost more CPU than the messages
(profiled: ~5 spin_once calls per tick in the autopilot, each walking ~40 entities).

:func:`spin_until_finished` waits on the node's subscriptions only, with a wait set kept
between calls, and takes every queued message of each ready subscription in one go
(order within a topic is kept; the nodes key their data by tick, not by arrival across
topics). Everything else — timers, parameter services, QoS events — still goes through
the executor, given a turn every ``turn_period_s``, so ``ros2 param set``, the watchdog
and start-up timers work as before, with up to that much extra latency. A node with a
schedule of its own (the real-time plant) has ``due_in()`` (seconds to its next
scheduled work, None: none) and ``on_due()``: the wait ends when that work is due, and
it is done once what has arrived is taken (a late plant still knows which commands came
in time), on time to within the wait's wake-up latency, without an rclpy timer's overhead. A node with ``after_take()`` gets it after
each wake-up's messages are all taken (the autopilot computes its ticks there, so a
backlog is all in before it is worked through). Replay keeps the plain executor loop.
"""

from __future__ import annotations

import time
from contextlib import ExitStack

import rclpy
from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

TURN_PERIOD_S = 0.02


def spin_until_finished(node: Node, executor: Executor, turn_period_s: float = TURN_PERIOD_S) -> None:
    """Spin ``node`` (added to ``executor``) until ``node.finished`` or shutdown."""
    context = node.context
    subs: list[Subscription] = []
    sub_handles: list = []
    wait_set = None
    next_turn = 0.0
    scheduled = hasattr(node, "due_in")
    after_take = getattr(node, "after_take", None)
    with ExitStack() as entered:
        entered.enter_context(context.handle)
        while rclpy.ok(context=context) and not getattr(node, "finished", False):
            now = time.monotonic()
            if now >= next_turn:
                executor.spin_once(timeout_sec=0)      # (its callbacks may take messages too)
                if after_take is not None:
                    after_take()
                next_turn = time.monotonic() + turn_period_s
                current = list(node.subscriptions)      # callbacks may subscribe (the logger's discovery)
                if current != subs:
                    for sub in current:
                        if sub not in subs:
                            entered.enter_context(sub.handle)
                    subs = current
                    sub_handles = [sub.handle for sub in subs]
                    wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, context.handle)
                continue
            if not subs:                                # nothing to take yet: the executor waits
                executor.spin_once(timeout_sec=turn_period_s)
                next_turn = 0.0
                continue
            wait_s = next_turn - now
            if scheduled:
                due = node.due_in()
                if due is not None:
                    wait_s = max(0.0, min(wait_s, due))
            wait_set.clear_entities()
            for handle in sub_handles:
                wait_set.add_subscription(handle)
            wait_set.wait(int(wait_s * 1e9))
            ready = wait_set.get_ready_entities("subscription")
            # what has come is taken before scheduled work, which judges it by its arrival
            for sub, handle in zip(subs, sub_handles):
                if handle.pointer in ready:
                    _take_all(sub, handle, context)
                    if getattr(node, "finished", False):
                        return
            if ready and after_take is not None:
                after_take()
            if scheduled:
                due = node.due_in()
                if due is not None and due <= 0:
                    node.on_due()


def _take_all(sub: Subscription, handle, context) -> None:
    with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo
    while True:
        try:
            taken = handle.take_message(sub.msg_type, sub.raw)
        except RuntimeError:
            if rclpy.ok(context=context):
                raise
            return                  # a stop signal shut the context down between wait and take
        if taken is None:
            return
        if with_info:
            sub.callback(*taken)
        else:
            sub.callback(taken[0])
