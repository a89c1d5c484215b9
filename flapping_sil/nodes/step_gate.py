"""Conditions a lockstep plant's step waits for: the shared clock of a multi-robot
simulation (nodes/clock_node.py ``ArbitratedClock``) and the recorder's back-pressure
(``RecorderGate``). Each holds the step past tick k until it allows it; what arrives
meanwhile (with the one-tick delay, the next command) is deferred and handled after it.
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64

from flapping_sil import topics
from flapping_sil.engine.sim_clock import tick_ns

#: The recorder's progress: only the newest value matters (it only grows), so one is kept;
#: reliable, so the last one is never lost; transient local, so a plant that matches late
#: still gets it.
PROGRESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class StepGate:
    """Holds a step past tick k while ``allows(k)`` is false; ``release`` runs it once it is true."""

    def __init__(self) -> None:
        self._held: tuple[int, Callable[[], None]] | None = None
        self._held_since = 0.0
        self._deferred: list[Callable[[], None]] = []

    def allows(self, k: int) -> bool:
        raise NotImplementedError

    def awaited(self) -> str:
        """What the held step waits for, for a report."""
        raise NotImplementedError

    def hold(self, k: int, step: Callable[[], None]) -> bool:
        """True when stepping past tick k must wait; ``step`` then runs once it may."""
        if self.allows(k):
            return False
        self._held = (k, step)
        self._held_since = time.perf_counter()
        return True

    def defer(self, call: Callable[[], None]) -> None:
        """Run ``call`` after the held step."""
        self._deferred.append(call)

    @property
    def holding(self) -> bool:
        return self._held is not None

    @property
    def held_tick(self) -> int:
        return self._held[0] if self._held is not None else -1

    def waited(self) -> float:
        return time.perf_counter() - self._held_since

    def release(self) -> None:
        """Run the held step (and what was deferred meanwhile) if it is allowed now."""
        if self._held is not None and self.allows(self._held[0]):
            _, step = self._held
            self._held = None
            deferred, self._deferred = self._deferred, []
            step()
            for call in deferred:                # each may hold again, deferring the rest anew
                call()


#: With no recorder in the graph, how often to look for one [s].
NO_RECORDER_RECHECK_S = 0.5


class RecorderGate(StepGate):
    """A lockstep plant's side of the recorder's back-pressure: the step past tick k (which
    publishes tick k+1) waits until every recorder on ``recorder/progress`` has received tick
    k + 1 - ``lag`` of every per-tick topic. Without a recorder it never holds; a recorder
    that leaves the graph no longer counts."""

    def __init__(self, node: Node, dt: float, lag: int = topics.RECORDER_LAG_TICKS) -> None:
        super().__init__()
        self.node = node
        self.dt = dt
        self.lag = lag
        self.reached: dict[bytes, int] = {}          # recorder's progress writer (gid) -> sim time [ns]
        self.writers: set[bytes] = set()             # the recorders, as the graph last showed them
        self.floor = -1                              # the least progress over them, -1 if one has none
        self.asked = -float("inf")                   # when the graph was last asked [s, steady clock]
        self.sub = node.create_subscription(UInt64, topics.TOPIC_RECORDER_PROGRESS.lstrip("/"), self.on_progress,
                                            PROGRESS_QOS)
        self.topic = self.sub.topic_name

    def due_ns(self, k: int) -> int | None:
        """The sim time [ns] the recorder must have reached before the step past tick k;
        None: nothing is due yet."""
        due = k + 1 - self.lag
        return None if due < 0 else tick_ns(due, self.dt)

    def allows(self, k: int) -> bool:
        due = self.due_ns(k)
        if due is None or self.floor >= due:
            return True
        # behind, as far as we know: ask the graph who records (a recorder that left holds
        # nobody back); with none, ask again only now and then (a graph query costs a message's time)
        now = time.monotonic()
        if not self.writers and now - self.asked < NO_RECORDER_RECHECK_S:
            return True
        self.asked = now
        self.writers = self._recorders()
        self._update_floor()
        return not self.writers or self.floor >= due

    def _recorders(self) -> set[bytes]:
        return {bytes(i.endpoint_gid) for i in self.node.get_publishers_info_by_topic(self.topic)}

    def _update_floor(self) -> None:
        self.floor = min((self.reached.get(w, -1) for w in self.writers), default=-1)

    def awaited(self) -> str:
        behind = max(self.floor, 0) * 1e-9
        return (f"the recorder (progress on {self.topic}) to reach tick {self.held_tick + 1 - self.lag}; "
                f"it has recorded up to {behind:.3f} s (is it running?)")

    def on_progress(self, msg: UInt64, info: dict) -> None:
        gid = bytes(info["publisher_gid"]["data"]) if info.get("publisher_gid") else b""
        self.reached[gid] = max(self.reached.get(gid, 0), int(msg.data))
        if gid not in self.writers:                  # a recorder new to us: who else records?
            self.writers = self._recorders()
            self.writers.add(gid)                    # (discovery may name it after its first report)
        self._update_floor()
        self.release()
