"""Recorded QoS profiles (rosbag2's ``offered_qos_profiles``) and the QoS a replay offers.

rosbag2 stores, per topic, the profiles its publishers offered: in metadata.yaml a YAML
list, in the MCAP channel metadata the same list as a YAML string. Each profile has
``history``, ``depth``, ``reliability``, ``durability``, ``deadline``, ``lifespan``,
``liveliness``, ``liveliness_lease_duration`` and ``avoid_ros_namespace_conventions``.
Jazzy and Kilted write the policies by name (``keep_last``, ``reliable``, …, and
``system_default`` / ``unknown`` / ``best_available`` — discovery cannot see a remote
writer's history, so a recorder stores ``history: unknown, depth: 0``); older versions
wrote rmw's enum integers. Durations are ``{sec, nsec}``; "infinite" is rmw's
(9223372036 s 854775807 ns) or the 32-bit form (2147483647 s 4294967295 ns).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import yaml

from flapping_sil.bags.reader import BagError
from flapping_sil.bags.writer import INFINITE

# rmw enum integers (rmw/types.h) and names, to names; "default" = rmw's SYSTEM_DEFAULT.
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic", 4: "unknown",
               5: "best_available"}
_POLICIES = {"history": _HISTORY, "reliability": _RELIABILITY, "durability": _DURABILITY,
             "liveliness": _LIVELINESS}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_INFINITE = {(INFINITE["sec"], INFINITE["nsec"]), (2147483647, 4294967295)}   # rmw's, and the 32-bit form
DEFAULT_DEPTH = 10          # rmw_qos_profile_default's, for a history whose depth was not seen


@dataclass(frozen=True)
class QosSpec:
    """The QoS a replay publisher offers (policy names as rosbag2 spells them; durations in
    ns, None = infinite / not set). ``system_default`` leaves that policy to the middleware."""

    history: str = "keep_last"
    depth: int = DEFAULT_DEPTH
    reliability: str = "reliable"
    durability: str = "volatile"
    liveliness: str = "automatic"
    deadline_ns: int | None = None
    lifespan_ns: int | None = None
    liveliness_lease_ns: int | None = None


def parse_profiles(stored: str | Sequence[Any] | None, where: str) -> list[Mapping[str, Any]]:
    """Offered profiles as stored: a YAML string (channel metadata, old metadata.yaml), a list, or nothing."""
    if isinstance(stored, str):
        try:
            stored = yaml.safe_load(stored)
        except yaml.YAMLError as exc:
            raise BagError(f"{where}: offered_qos_profiles is not valid YAML ({exc})") from None
    if not stored:
        return []
    if not isinstance(stored, Sequence) or not all(isinstance(p, Mapping) for p in stored):
        raise BagError(f"{where}: offered_qos_profiles is not a list of QoS mappings")
    return list(stored)


def _policy(profile: Mapping[str, Any], key: str, where: str) -> str:
    table = _POLICIES[key]
    value = profile.get(key, "unknown")      # not stored: not said
    name = table.get(value) if isinstance(value, int) and not isinstance(value, bool) else value
    if name not in table.values():
        raise BagError(f"{where}: offered QoS {key} {value!r} is unknown "
                       f"(expected one of {', '.join(table.values())}, or their rmw numbers)")
    return str(name)


def _duration_ns(profile: Mapping[str, Any], key: str, where: str) -> int | None:
    value = profile.get(key)
    if value is None:
        return None
    if not isinstance(value, Mapping) or not all(
            isinstance(value.get(k), int) and not isinstance(value.get(k), bool) and value.get(k) >= 0
            for k in ("sec", "nsec")):
        raise BagError(f"{where}: offered QoS {key} {value!r} is not a duration {{sec: N, nsec: N}}")
    sec, nsec = value["sec"], value["nsec"]
    if (sec, nsec) in _INFINITE or sec == nsec == 0:      # 0 is rmw's "default": infinite too
        return None
    return sec * 1_000_000_000 + nsec


def _common(values: list[Any], default: Any) -> Any:
    """The value every profile agrees on, else ``default``."""
    return values[0] if values and all(v == values[0] for v in values) else default


def playback_qos(profiles: Sequence[Mapping[str, Any]] | None, where: str = "") -> QosSpec:
    """The QoS to replay with, from the recorded publishers' offered profiles: reliable /
    transient local only if every publisher that said offered it (so every original reader
    still matches), keep-all if any kept all, the largest depth seen; a policy that every
    profile leaves to the system stays ``system_default``, ``unknown`` ones count as not
    said. Deadline, lifespan and liveliness are kept where every profile agrees."""
    if not profiles:
        return QosSpec()
    if not isinstance(profiles, Sequence) or not all(isinstance(p, Mapping) for p in profiles):
        raise BagError(f"{where}: offered_qos_profiles is not a list of QoS mappings")
    said = {key: [_policy(p, key, where) for p in profiles] for key in _POLICIES}
    depths = []
    for p in profiles:
        d = p.get("depth", 0)
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise BagError(f"{where}: offered QoS depth {d!r} is not a non-negative integer")
        depths.append(d)
    durations = {key: [_duration_ns(p, key, where) for p in profiles] for key in _DURATIONS}

    def known(key: str) -> list[str]:
        return [v for v in said[key] if v not in ("unknown", "system_default")]

    def resolve(key: str, strong: str, weak: str, default: str) -> str:
        if all(v == "system_default" for v in said[key]):
            return "system_default"
        values = [strong if v == "best_available" else v for v in known(key)]
        if not values:
            return default
        return strong if all(v == strong for v in values) else weak

    history = known("history")
    liveliness = "system_default" if all(v == "system_default" for v in said["liveliness"]) \
        else _common(known("liveliness"), "automatic")
    return QosSpec(
        history="system_default" if all(v == "system_default" for v in said["history"])
        else "keep_all" if "keep_all" in history else "keep_last",
        depth=max(depths) or DEFAULT_DEPTH,
        reliability=resolve("reliability", "reliable", "best_effort", "reliable"),
        durability=resolve("durability", "transient_local", "volatile", "volatile"),
        # a replay publisher asserts liveliness by publishing: by-node is no longer in rmw
        liveliness={"best_available": "automatic", "manual_by_node": "manual_by_topic"}.get(liveliness, liveliness),
        deadline_ns=_common(durations["deadline"], None),
        lifespan_ns=_common(durations["lifespan"], None),
        liveliness_lease_ns=_common(durations["liveliness_lease_duration"], None))
