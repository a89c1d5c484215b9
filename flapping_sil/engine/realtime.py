"""The real-time plant's timing: which command each step flies, and the run's timing report.

In real time the plant steps on its own fixed schedule: tick k is due at ``k * dt`` after
the first command's arrival (the schedule starts once the controller has answered tick 0),
and the step k -> k+1 always integrates one ``dt``; a plant that runs late catches up,
step by step, never with a longer one. The step k -> k+1 flies the command of tick
``k - delay`` (``engine.command_delay_ticks``: 0 = the tick's own command, as in
lockstep) if it arrived (DDS receive time) before the step was due; otherwise the newest
older command that had (a *late* command: the timing contract is broken at that tick and
the flight departs from the lockstep one), or the held initial command. So a run with no
late commands flies exactly what lockstep flies, however late the plant itself ran.

The report: the latency of each command (arrival minus its tick's publication, in ms) as
a histogram, the late commands (how many ticks, and by how many ticks at most), and the
plant's own late steps (executed more than one period after they were due: harmless to
the physics, but their outputs reached the controller late).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

#: Upper edges of the latency histogram's bins [ms] (the last bin is everything above).
LATENCY_EDGES_MS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0)


@dataclasses.dataclass
class Command:
    tick: int
    values: np.ndarray
    arrived_ns: int          # receive time (the node's wall clock, ns)


class CommandTimeline:
    """The commands that have arrived, by tick; each step takes the one it may fly."""

    def __init__(self, held: np.ndarray, delay: int) -> None:
        self.held = np.array(held, dtype=float)
        self.delay = delay
        self.commands: dict[int, Command] = {}
        self.last_flown = -1                 # tick of the newest command flown so far

    def add(self, tick: int, values: Sequence[float], arrived_ns: int) -> bool:
        """Keep a command (False: its tick is one a step has already gone past)."""
        if tick <= self.last_flown or tick in self.commands:
            return False
        self.commands[tick] = Command(tick, np.array(values, dtype=float), arrived_ns)
        return True

    def select(self, k: int, due_ns: int) -> tuple[np.ndarray, int]:
        """The command the step k -> k+1 (due at ``due_ns``) flies, and by how many ticks it
        is late (0: the one it should fly). Commands older than the flown one are dropped."""
        wanted = k - self.delay
        if wanted < 0:
            return self.held, 0
        on_time = [c for c in self.commands.values() if c.tick <= wanted and c.arrived_ns <= due_ns]
        if on_time:
            chosen = max(on_time, key=lambda c: c.tick)
            self.held = chosen.values
            self.last_flown = chosen.tick
        for tick in [t for t in self.commands if t <= self.last_flown]:
            del self.commands[tick]
        return self.held, wanted - self.last_flown if self.last_flown >= 0 else wanted + 1


@dataclasses.dataclass
class TimingReport:
    """What a real-time run's timing was, counted as it flies."""

    latency_counts: list[int] = dataclasses.field(default_factory=lambda: [0] * (len(LATENCY_EDGES_MS) + 1))
    latency_max_ms: float = 0.0
    steps: int = 0
    late_command_ticks: int = 0          # steps that flew an older command than they should
    most_ticks_late: int = 0
    late_steps: int = 0                  # steps the plant executed more than a period after due

    def command_latency(self, ms: float) -> None:
        self.latency_counts[int(np.searchsorted(LATENCY_EDGES_MS, ms, side="left"))] += 1
        self.latency_max_ms = max(self.latency_max_ms, ms)

    def step(self, ticks_late: int, executed_late_s: float, dt: float) -> None:
        self.steps += 1
        if ticks_late > 0:
            self.late_command_ticks += 1
            self.most_ticks_late = max(self.most_ticks_late, ticks_late)
        if executed_late_s > dt:
            self.late_steps += 1

    def latency_percentile(self, q: float) -> float:
        """Upper edge [ms] of the bin holding the q-th percentile (inf: above the last edge)."""
        total = sum(self.latency_counts)
        if not total:
            return math.nan
        rank = q / 100.0 * total
        for edge, cum in zip((*LATENCY_EDGES_MS, math.inf), np.cumsum(self.latency_counts)):
            if cum >= rank:
                return edge
        return math.inf

    def histogram_text(self) -> str:
        """One line: '<0.5 ms: n, 0.5-1: n, ...' (empty bins left out)."""
        lows = (0.0, *LATENCY_EDGES_MS)
        highs = (*LATENCY_EDGES_MS, math.inf)
        parts = [f"{lo:g}-{hi:g} ms: {n}" if math.isfinite(hi) else f">{lo:g} ms: {n}"
                 for lo, hi, n in zip(lows, highs, self.latency_counts) if n]
        return ", ".join(parts) or "no commands"

    def violated(self, allowed: int) -> bool:
        """The timing contract: at most ``allowed`` ticks flew a late command."""
        return self.late_command_ticks > allowed

    def summary(self) -> str:
        return (f"{self.late_command_ticks} of {self.steps} ticks flew a late command"
                + (f" (up to {self.most_ticks_late} ticks late)" if self.late_command_ticks else "")
                + f", {self.late_steps} late plant steps; command latency {self.histogram_text()}"
                + f" (max {self.latency_max_ms:.2f} ms)")

    def values(self) -> dict[str, str]:
        """Key-value pairs for /diagnostics."""
        lows = (0.0, *LATENCY_EDGES_MS)
        hist = {f"latency_ms_from_{lo:g}": str(n) for lo, n in zip(lows, self.latency_counts)}
        return {"late_command_ticks": str(self.late_command_ticks), "most_ticks_late": str(self.most_ticks_late),
                "late_steps": str(self.late_steps), "latency_max_ms": f"{self.latency_max_ms:.3f}", **hist}
