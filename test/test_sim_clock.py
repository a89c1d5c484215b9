"""The one clock of a multi-robot simulation (no ROS)."""

from __future__ import annotations

import random

import pytest

from flapping_sil.engine.sim_clock import ClockArbiter, may_step, tick_ns

DT = 1 / 512


def test_the_clock_is_the_least_time_over_the_robots_still_flying():
    clock = ClockArbiter(["/a", "/b"])
    end_a, end_b = tick_ns(3, DT), tick_ns(5, DT)
    assert clock.report("/a", tick_ns(0, DT), end_a, 0.0) is None        # /b has not reported yet
    assert clock.missing == ["/b"] and clock.holding() == ["/b"]
    assert clock.report("/b", tick_ns(0, DT), end_b, 0.0) == 0           # both at tick 0: the clock runs
    assert clock.report("/a", tick_ns(1, DT), end_a, 0.1) is None        # /b still at 0
    assert clock.holding() == ["/b"]
    assert clock.report("/a", tick_ns(1, DT), end_a, 0.2) is None        # a duplicate changes nothing
    assert clock.report("/b", tick_ns(1, DT), end_b, 0.3) == tick_ns(1, DT)
    assert clock.holding() == ["/a", "/b"]
    for k in (2, 3):                                                     # /a flies to its end (tick 3)
        clock.report("/a", tick_ns(k, DT), end_a, 0.4)
    assert clock.holding() == ["/b"] and not clock.done
    # /a is done: the clock follows /b alone, past /a's end
    assert [clock.report("/b", tick_ns(k, DT), end_b, 0.5) for k in (2, 3, 4)] == [tick_ns(k, DT) for k in (2, 3, 4)]
    assert clock.report("/b", end_b, end_b, 0.6) is None and clock.done and clock.holding() == []
    assert clock.silent_for("/a", 1.0) == pytest.approx(0.6)


def test_robots_at_other_rates_share_the_clock_in_nanoseconds():
    clock = ClockArbiter(["/fast", "/slow"])
    clock.report("/fast", 0, tick_ns(1000, 1 / 1000), 0.0)
    clock.report("/slow", 0, tick_ns(500, 1 / 500), 0.0)
    clock.report("/fast", tick_ns(1, 1 / 1000), tick_ns(1000, 1 / 1000), 0.0)
    assert clock.report("/slow", tick_ns(1, 1 / 500), tick_ns(500, 1 / 500), 0.0) == 1_000_000
    assert not may_step(1, 1 / 500, 1_000_000) and may_step(1, 1 / 1000, 1_000_000)


def test_a_robot_list_is_checked():
    with pytest.raises(ValueError, match="at least one robot"):
        ClockArbiter([])
    with pytest.raises(ValueError, match="/a is listed twice"):
        ClockArbiter(["/a", "/b", "/a"])
    with pytest.raises(KeyError):
        ClockArbiter(["/a"]).report("/b", 0, 1, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_no_robot_runs_more_than_one_tick_ahead_and_none_deadlocks(seed):
    """Robots of different flight lengths, stepped in a random order by the rule the plants
    follow (step past tick k once the clock has reached t_k): at every moment each robot is
    at most one tick ahead of the clock, the clock never goes back, and all finish."""
    rng = random.Random(seed)
    ends = {"/a": 40, "/b": 25, "/c": 33}
    clock = ClockArbiter(list(ends))
    k = dict.fromkeys(ends, 0)
    now = 0.0
    published = -1
    for robot in ends:
        value = clock.report(robot, tick_ns(0, DT), tick_ns(ends[robot], DT), now)
        published = value if value is not None else published
    while not clock.done:
        ready = [r for r in ends if k[r] < ends[r] and may_step(k[r], DT, published)]
        assert ready, "deadlock: nobody may step"
        robot = rng.choice(ready)
        k[robot] += 1
        now += 1.0
        value = clock.report(robot, tick_ns(k[robot], DT), tick_ns(ends[robot], DT), now)
        if value is not None:
            assert value > published
            published = value
        for r in ends:
            if k[r] < ends[r]:
                assert tick_ns(k[r], DT) <= published + tick_ns(1, DT) + 1, (r, k, published)
    assert k == ends
