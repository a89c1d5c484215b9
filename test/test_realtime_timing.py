"""The real-time plant's timing (engine/realtime.py): which command each step flies and
what the run reports. The graph test is test_graph.py's real-time timing contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flapping_sil.engine.realtime import LATENCY_EDGES_MS, CommandTimeline, TimingReport

DT_NS = 1_953_125          # 512 Hz
HELD = np.array([0.1, 16.0, 16.0])


def due(k: int) -> int:
    """When the step k -> k+1 is due (tick 0 at 0)."""
    return (k + 1) * DT_NS


def cmd(tick: int) -> list[float]:
    return [0.01 * tick, 16.0, 16.0]


def test_each_step_flies_its_own_ticks_command_when_it_came_in_time():
    line = CommandTimeline(HELD, delay=0)
    for k in range(5):
        assert line.add(k, cmd(k), k * DT_NS + 400_000)          # 0.4 ms after its tick
        values, late = line.select(k, due(k))
        assert late == 0 and values.tolist() == cmd(k)


def test_with_the_one_tick_delay_a_step_flies_the_previous_ticks_command():
    line = CommandTimeline(HELD, delay=1)
    line.add(0, cmd(0), 400_000)
    values, late = line.select(0, due(0))
    assert late == 0 and values is line.held and values.tolist() == HELD.tolist()   # tick -1: the held command
    line.add(1, cmd(1), DT_NS + 400_000)
    values, late = line.select(1, due(1))
    assert late == 0 and values.tolist() == cmd(0)                # command 1 waits for the next step
    values, late = line.select(2, due(2))
    assert late == 0 and values.tolist() == cmd(1)


def test_a_command_that_came_after_its_step_was_due_does_not_fly_it():
    line = CommandTimeline(HELD, delay=0)
    line.add(0, cmd(0), 400_000)
    line.select(0, due(0))
    line.add(1, cmd(1), due(1) + 1)                                # 1 ns too late for step 1 -> 2
    values, late = line.select(1, due(1))
    assert late == 1 and values.tolist() == cmd(0)                 # the newest on time: tick 0's
    # a plant that runs late does not turn a late command into an on-time one: the step is
    # judged at its due time, not when it is computed
    line.add(2, cmd(2), due(2) - 10)
    values, late = line.select(2, due(2))
    assert late == 0 and values.tolist() == cmd(2)
    assert not line.add(1, cmd(1), due(2))                          # a tick already gone past is refused


def test_nothing_in_time_flies_the_held_command_and_counts_how_late():
    line = CommandTimeline(HELD, delay=0)
    values, late = line.select(3, due(3))
    assert late == 4 and values.tolist() == HELD.tolist()           # ticks 0..3 all missing


def test_the_report_counts_late_commands_late_steps_and_latency():
    report = TimingReport()
    for ms in (0.2, 0.7, 0.7, 3.0, 300.0):
        report.command_latency(ms)
    assert sum(report.latency_counts) == 5 and report.latency_counts[0] == 1 and report.latency_counts[1] == 2
    assert report.latency_counts[-1] == 1 and report.latency_max_ms == 300.0
    assert report.latency_percentile(50) == 1.0 and report.latency_percentile(100) == math.inf
    dt = DT_NS * 1e-9
    report.step(0, 0.0001, dt)
    report.step(2, 0.0001, dt)
    report.step(5, 3 * dt, dt)
    assert (report.steps, report.late_command_ticks, report.most_ticks_late, report.late_steps) == (3, 2, 5, 1)
    assert report.violated(1) and not report.violated(2)
    text = report.summary()
    assert "2 of 3 ticks flew a late command (up to 5 ticks late), 1 late plant steps" in text
    assert "0.5-1 ms: 2" in text and ">256 ms: 1" in text
    values = report.values()
    assert values["late_command_ticks"] == "2" and values["latency_ms_from_0.5"] == "2"
    assert len([k for k in values if k.startswith("latency_ms_from_")]) == len(LATENCY_EDGES_MS) + 1


def test_an_empty_report():
    report = TimingReport()
    assert math.isnan(report.latency_percentile(50))
    assert "no commands" in report.summary() and not report.violated(0)


@pytest.mark.parametrize("ms, bin_index", [(0.0, 0), (0.5, 0), (0.50001, 1), (256.0, 9), (256.1, 10)])
def test_latency_bins_hold_their_upper_edge(ms, bin_index):
    report = TimingReport()
    report.command_latency(ms)
    assert report.latency_counts[bin_index] == 1
