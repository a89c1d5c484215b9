"""CDR (de)serialization of ROS 2 messages without rclpy, for code that writes bags offline
(the batch-engine exporter, the published-data converter).

Types come from the ``rosbags`` Kilted typestore plus this project's interfaces, which are
registered from the same installed ``.msg`` files the bags' schemas are made of, so the
bytes are what an rclpy publisher of the same message would send.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

from flapping_sil.bags.schemas import UnknownType, definition_file

PROJECT_TYPES = ("flapping_sil/msg/ActuatorCommand", "flapping_sil/msg/ActuatorControls", "flapping_sil/msg/AutopilotStatus",
                 "flapping_sil/msg/FaultEvent", "flapping_sil/msg/PilotSetpoint")
_PRIMITIVE_DEFAULTS = {"string": "", "wstring": "", "bool": False, "float32": 0.0, "float64": 0.0}


@lru_cache(maxsize=None)
def typestore() -> Typestore:
    """The Kilted types plus this project's messages."""
    store = get_typestore(Stores.ROS2_KILTED)
    for name in PROJECT_TYPES:
        store.register(get_types_from_msg(definition_file(name, ".msg").read_text(), name))
    return store


def _check(type_name: str) -> None:
    if type_name not in typestore().fielddefs:
        raise UnknownType(f"{type_name}: not a known message type (Kilted standard types and "
                          f"{', '.join(PROJECT_TYPES)})")


def _default(node: tuple[Any, Any]) -> Any:
    kind, spec = node
    kind = int(kind)
    if kind == 1:                                   # BASE
        name = spec[0]
        return _PRIMITIVE_DEFAULTS.get(name, 0)
    if kind == 2:                                   # NAME (nested message)
        return new(spec)
    sub, length = spec                              # ARRAY (3) / SEQUENCE (4)
    if kind == 3:
        if int(sub[0]) == 1 and sub[1][0] not in ("string", "wstring"):
            dtype = np.float64 if sub[1][0].startswith("float") else np.int64
            return np.zeros(length, dtype=_NUMPY.get(sub[1][0], dtype))
        return [_default(sub) for _ in range(length)]
    if int(sub[0]) == 1 and sub[1][0] in _NUMPY:
        return np.zeros(0, dtype=_NUMPY[sub[1][0]])
    return []


_NUMPY = {"float64": np.float64, "float32": np.float32, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
          "int64": np.int64, "uint64": np.uint64, "byte": np.uint8, "char": np.uint8}


def new(type_name: str, **fields: Any) -> Any:
    """A message of ``type_name`` with every field zero/empty except those given."""
    _check(type_name)
    store = typestore()
    _, defs = store.fielddefs[type_name]
    names = {name for name, _ in defs}
    unknown = set(fields) - names
    if unknown:
        raise TypeError(f"{type_name} has no field(s) {', '.join(sorted(unknown))}; fields: {', '.join(n for n, _ in defs)}")
    # rosbags serializes numpy arrays from their buffer: slices must be made contiguous
    values = {name: (np.ascontiguousarray(fields[name]) if isinstance(fields.get(name), np.ndarray) else fields[name])
              if name in fields else _default(node) for name, node in defs}
    return store.types[type_name](**values)


def serialize(msg: Any) -> bytes:
    """CDR bytes of a message made by :func:`new`, padded as rclpy's (Fast CDR) to a whole
    number of 4-byte words: a message ending in a string or byte field otherwise comes out
    up to 3 bytes shorter than the same message published by a node."""
    data = bytes(typestore().serialize_cdr(msg, msg.__msgtype__))
    return data + bytes(-len(data) % 4)


def deserialize(data: bytes, type_name: str) -> Any:
    _check(type_name)
    return typestore().deserialize_cdr(data, type_name)


def stamp(t_ns: int) -> Any:
    """builtin_interfaces/Time of a time in ns."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)
