"""Pilot set points recorded in a bag, as a scenario's set-point profile.

What Kajak et al. (2019) did to validate the model: every recorded trial was simulated
with its on-board set point as the input. A scenario's ``pilot`` section may name a bag
instead of segments::

    pilot: {from_bag: flights/trial_3, topic: /pilot/setpoint, start_s: 2.0}

The topic carries ``flapping_sil/msg/PilotSetpoint`` (mode, pitch, dihedral, frequency;
the header stamp is when it takes effect). Run time t = 0 is ``start_s`` seconds after
the topic's first stamp, and at each control tick the set point in force is the latest
one stamped at or before it (zero-order hold). Before run time 0 (a repeat's timing
variation shifts the profile by a few tens of ms) the set point in force at ``start_s``
holds, as a segment profile holds its initial values; the recording before ``start_s``
is never flown. Repeats vary the set-point timing as for any profile
(``repeats.setpoint_delay_std_s``; 0 flies the recording's timing exactly). Optional
``frequency_hz`` replaces the recorded flapping frequency: a number [Hz], or ``hover``
for the plant's trim (converted flight logs carry the measured frequency, NaN where it
was not logged).

The recording must cover the scenario: a set point counts as in force for one
recording period (the median stamp spacing) after its stamp, and a scenario lasting
longer than that is refused rather than extended with a guess. Within the flown window,
non-finite values, unknown modes and frequencies outside the robot's range are refused
too; outside it the recording may hold anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from flapping_sil.bags.reader import BagError, iter_decoded, stamp_ns
from flapping_sil.bags.replay import read_summary
from flapping_sil.config import ConfigError
from flapping_sil.engine.setpoints import MODE_CLOSED_LOOP, MODE_OPEN_LOOP

SETPOINT_TYPE = "flapping_sil/msg/PilotSetpoint"
DEFAULT_TOPIC = "/pilot/setpoint"
KEYS = ("from_bag", "topic", "start_s", "frequency_hz")


@dataclass(frozen=True)
class BagSetpoints:
    """Recorded set points (absolute stamps [ns]) played from ``start_ns``."""

    source: str                 # "<bag> <topic>", for messages
    stamps_ns: np.ndarray       # int64, non-decreasing
    pitch: np.ndarray           # rad
    dihedral: np.ndarray        # rad
    frequency: np.ndarray       # Hz
    mode: np.ndarray            # MODE_CLOSED_LOOP | MODE_OPEN_LOOP
    start_ns: int               # stamp at run time 0
    frequency_hz: float | str | None = None   # None: recorded; "hover": trim; else fixed [Hz]

    @property
    def period_ns(self) -> int:
        """Median spacing of the recorded stamps (0 for a single set point)."""
        gaps = np.diff(np.unique(self.stamps_ns))
        return int(np.median(gaps)) if len(gaps) else 0

    @property
    def duration(self) -> float:
        """Run time [s] the recording covers from ``start_ns``."""
        return (int(self.stamps_ns[-1]) + self.period_ns - self.start_ns) * 1e-9

    def events(self) -> list[tuple[float, float, float]]:
        """Recorded set points have no event-terminated segments."""
        return []

    def sample(self, t: np.ndarray, hover_frequency: float) -> dict[str, np.ndarray]:
        """Set points in force at run times ``t`` [s] (zero-order hold), as
        :meth:`SetpointProfile.sample <flapping_sil.engine.setpoints.SetpointProfile.sample>`."""
        query = self.start_ns + np.maximum(np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64), 0)
        idx = np.maximum(np.searchsorted(self.stamps_ns, query, side="right") - 1, 0)
        if self.frequency_hz is None:
            freq = self.frequency[idx]
        else:
            fixed = hover_frequency if self.frequency_hz == "hover" else float(self.frequency_hz)
            freq = np.full(idx.shape, fixed)
        return {"pitch_sp": self.pitch[idx], "dihedral_sp": self.dihedral[idx], "freq_sp": freq,
                "mode": self.mode[idx]}


def load_bag_setpoints(bag: str | Path, topic: str = DEFAULT_TOPIC, start_s: float = 0.0,
                       frequency_hz: float | str | None = None, flown_s: float | None = None,
                       freq_max: float = math.inf) -> BagSetpoints:
    """Read ``topic`` of ``bag``; raises :class:`BagError` saying what is wrong with it.

    The set points in force from run time 0 to ``flown_s`` (default: to the end) must be
    finite, with a known mode and a frequency in [0, ``freq_max``] (unless
    ``frequency_hz`` replaces it); outside that window the recording may hold anything.
    """
    summary = read_summary(bag)          # refuses a damaged bag (CRCs checked)
    where = f"{bag} {topic}"
    if topic not in summary.topics:
        raise BagError(f"{bag}: no topic {topic} (topics: {', '.join(sorted(summary.topics))}); "
                       f"set pilot.topic to the one carrying {SETPOINT_TYPE}")
    if summary.topics[topic].type != SETPOINT_TYPE:
        raise BagError(f"{where}: has type {summary.topics[topic].type}, not {SETPOINT_TYPE}")
    rows = [(stamp_ns(msg), float(msg.pitch), float(msg.dihedral), float(msg.frequency), int(msg.mode))
            for _, msg in iter_decoded(bag, [topic], check_crc=False)]
    if not rows:
        raise BagError(f"{where}: the topic has no messages")
    rows.sort(key=lambda r: r[0])    # stable: of equal stamps the later recorded wins (hold picks the last)
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    values = {name: np.array([r[i] for r in rows]) for i, name in enumerate(("pitch", "dihedral", "frequency"), 1)}
    modes = np.array([r[4] for r in rows])
    if not (math.isfinite(start_s) and start_s >= 0):
        raise BagError(f"{where}: start_s {start_s!r} must be a number of seconds >= 0")
    start_ns = int(stamps[0]) + round(start_s * 1e9)
    if start_ns > stamps[-1]:
        raise BagError(f"{where}: start_s {start_s} s is past the last set point "
                       f"({(stamps[-1] - stamps[0]) * 1e-9:.3f} s after the first)")
    first = max(int(np.searchsorted(stamps, start_ns, side="right")) - 1, 0)
    last = len(stamps) if flown_s is None else int(np.searchsorted(stamps, start_ns + round(flown_s * 1e9), "right"))

    def at(k: int) -> str:
        return f"at stamp {(stamps[k] - stamps[0]) * 1e-9:.6f} s (set point {k})"

    checked = ("pitch", "dihedral") if frequency_hz is not None else ("pitch", "dihedral", "frequency")
    for name in checked:
        bad = first + np.flatnonzero(~np.isfinite(values[name][first:last]))
        if len(bad):
            hint = "; set pilot.frequency_hz (a number or 'hover') to replace it" if name == "frequency" else ""
            raise BagError(f"{where}: {name} is {values[name][bad[0]]} {at(int(bad[0]))}, {len(bad)} non-finite "
                           f"in the flown window; fix or cut the recording, or fly another window (start_s){hint}")
    odd = first + np.flatnonzero((modes[first:last] != int(MODE_CLOSED_LOOP)) & (modes[first:last] != int(MODE_OPEN_LOOP)))
    if len(odd):
        raise BagError(f"{where}: mode {modes[odd[0]]} {at(int(odd[0]))} is neither {int(MODE_CLOSED_LOOP)} "
                       f"(closed loop) nor {int(MODE_OPEN_LOOP)} (open loop)")
    if frequency_hz is None:
        freq = values["frequency"][first:last]
        high = first + np.flatnonzero((freq < 0) | (freq > freq_max))
        if len(high):
            raise BagError(f"{where}: frequency {values['frequency'][high[0]]} Hz {at(int(high[0]))} is outside "
                           f"the robot's [0, {freq_max:g}] Hz; set pilot.frequency_hz (a number or 'hover') "
                           f"to replace it")
    return BagSetpoints(where, stamps, values["pitch"], values["dihedral"], values["frequency"],
                        modes.astype(float), start_ns, frequency_hz)


def parse_bag_pilot(data: Mapping[str, Any], source: str, here: Path, duration_s: float,
                    control_rate_hz: float, freq_max: float, prefix: str = "pilot.") -> BagSetpoints:
    """The ``pilot: {from_bag: ...}`` section of a scenario (bag path relative to the
    scenario file), checked to cover ``duration_s`` at ``control_rate_hz``."""
    unknown = set(data) - set(KEYS)
    if unknown:
        raise ConfigError(source, prefix + sorted(unknown)[0], f"unknown key (known keys: {', '.join(KEYS)})")
    bag = data["from_bag"]
    if not isinstance(bag, str) or not bag:
        raise ConfigError(source, prefix + "from_bag", f"expected a bag folder path, got {bag!r}")
    topic = data.get("topic", DEFAULT_TOPIC)
    if not isinstance(topic, str) or not topic.startswith("/"):
        raise ConfigError(source, prefix + "topic", f"expected an absolute topic name, got {topic!r}")
    start = data.get("start_s", 0.0)
    if isinstance(start, bool) or not isinstance(start, (int, float)) or not math.isfinite(start) or start < 0:
        raise ConfigError(source, prefix + "start_s", f"expected seconds >= 0, got {start!r}")
    freq = data.get("frequency_hz")
    if freq is not None and freq != "hover":
        if isinstance(freq, bool) or not isinstance(freq, (int, float)) or not 0 <= freq <= freq_max:
            raise ConfigError(source, prefix + "frequency_hz",
                              f"expected 'hover' or a frequency in [0, {freq_max:g}] Hz, got {freq!r}")
        freq = float(freq)
    path = Path(bag) if Path(bag).is_absolute() else here / bag
    last_tick_s = (round(duration_s * control_rate_hz) - 1) / control_rate_hz
    try:
        setpoints = load_bag_setpoints(path, topic, float(start), freq, last_tick_s, freq_max)
    except BagError as exc:
        raise ConfigError(source, prefix + "from_bag", str(exc)) from None
    if setpoints.start_ns + round(last_tick_s * 1e9) >= int(setpoints.stamps_ns[-1]) + setpoints.period_ns:
        raise ConfigError(source, prefix + "from_bag",
                          f"{setpoints.source} covers {setpoints.duration:.3f} s from start_s {start} s, less than "
                          f"the scenario's duration_s {duration_s} s; shorten duration_s or lower start_s")
    return setpoints
