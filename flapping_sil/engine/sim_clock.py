"""One sim time for several lockstep robots: the rule the clock node and arbitrated plants follow.

Each robot of a multi-robot simulation runs its own lockstep graph. Its plant reports the
time its state has reached (the stamp of the tick it has just published) and the time its
flight ends; the clock node publishes the global ``/clock`` as the least time over the robots
still flying; a plant steps past tick k only once ``/clock`` has reached t_k. So every
robot's nodes see one sim time, and no robot is more than one tick ahead of the slowest:
the slowest robot may always step (the clock is its own time), so nothing deadlocks, and no
robot's numbers depend on another's (the rule only delays steps, it never changes them).

Times are integer nanoseconds, rounded as the message stamps are (``nodes.common.stamp_of_tick``),
so robots with different control rates share the clock too. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence


def tick_ns(k: int, dt: float) -> int:
    """The stamp of tick k in nanoseconds, as ``stamp_of_tick`` rounds it."""
    return round(k * dt * 1e9)


def may_step(k: int, dt: float, clock_ns: int) -> bool:
    """May a robot at tick k integrate to k+1, with the global clock at ``clock_ns``?"""
    return clock_ns >= tick_ns(k, dt)


@dataclass
class RobotTime:
    """What the clock knows of one robot: the time it has reached, its flight's end, when it last reported."""

    time_ns: int
    end_ns: int
    reported_at: float

    @property
    def done(self) -> bool:
        return self.time_ns >= self.end_ns


class ClockArbiter:
    """The global clock as the least time over the robots still flying.

    ``report`` takes a robot's report and returns the new clock value when the clock
    advances (nothing before every robot has reported once; nothing once all are done)."""

    def __init__(self, robots: Sequence[str]) -> None:
        robots = tuple(robots)
        if not robots:
            raise ValueError("a simulation needs at least one robot")
        twice = [r for i, r in enumerate(robots) if r in robots[:i]]
        if twice:
            raise ValueError(f"robot {twice[0]} is listed twice")
        self.robots = tuple(robots)
        self.times: dict[str, RobotTime] = {}
        self.clock_ns = -1                      # nothing published yet

    def report(self, robot: str, time_ns: int, end_ns: int, now: float) -> int | None:
        if robot not in self.robots:
            raise KeyError(robot)
        known = self.times.get(robot)
        if known is not None and time_ns <= known.time_ns:
            return None                          # a duplicate or a late copy: time only grows
        self.times[robot] = RobotTime(time_ns, end_ns, now)
        if self.missing:
            return None
        flying = [t.time_ns for t in self.times.values() if not t.done]
        if not flying:
            return None
        clock = min(flying)
        if clock <= self.clock_ns:
            return None
        self.clock_ns = clock
        return clock

    @property
    def missing(self) -> list[str]:
        """Robots that have not reported yet."""
        return [r for r in self.robots if r not in self.times]

    @property
    def done(self) -> bool:
        return not self.missing and all(t.done for t in self.times.values())

    def holding(self) -> list[str]:
        """The robots the clock waits for: those still flying at the least time."""
        if self.missing:
            return self.missing
        flying = {r: t for r, t in self.times.items() if not t.done}
        if not flying:
            return []
        least = min(t.time_ns for t in flying.values())
        return [r for r in self.robots if r in flying and flying[r].time_ns == least]

    def silent_for(self, robot: str, now: float) -> float:
        return now - self.times[robot].reported_at
