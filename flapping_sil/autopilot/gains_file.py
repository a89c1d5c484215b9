"""Gain records saved as ``.npz`` files: a design computed once, loaded by a node."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TypeVar

import numpy as np

__all__ = ["NpzRecord"]

T = TypeVar("T", bound="NpzRecord")


class NpzRecord:
    """Mixin for frozen dataclasses of arrays and floats: one ``.npz`` entry per field
    (floats come back as floats, arrays bit for bit)."""

    def save(self, path: str | Path) -> None:
        np.savez(path, **{f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)})

    @classmethod
    def load(cls: type[T], path: str | Path) -> T:
        names = [f.name for f in dataclasses.fields(cls)]
        with np.load(path) as data:
            missing = [n for n in names if n not in data.files]
            if missing:
                raise ValueError(f"{path}: not a {cls.__name__} file (missing {', '.join(missing)})")
            values = {n: (float(data[n]) if data[n].ndim == 0 else data[n]) for n in names}
        return cls(**values)
