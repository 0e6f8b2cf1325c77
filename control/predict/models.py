"""Predictor model files (.npz): their arrays, and the hyper-parameter dataclasses stored in them
one 0-d array per field. The bytes of a file depend only on its arrays (uncompressed, no pickles),
so that a model is reproduced bit for bit by the command that made it."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

__all__ = ["hyper_arrays", "hyper_from_arrays", "save_arrays"]

_H = TypeVar("_H")


def hyper_arrays(hyper: Any) -> dict[str, np.ndarray]:
    """A hyper-parameter dataclass as model-file arrays, one `hyper_<field>` 0-d array per field."""
    return {f"hyper_{f.name}": np.array(getattr(hyper, f.name)) for f in fields(hyper)}


def hyper_from_arrays(cls: type[_H], a: dict[str, np.ndarray]) -> _H:
    """The inverse of hyper_arrays: each field cast to the type of its default. KeyError if one is missing."""
    default = cls()
    return cls(**{f.name: type(getattr(default, f.name))(a[f"hyper_{f.name}"].item())
                  for f in fields(default)})  # type: ignore[arg-type]


def save_arrays(path: Path | str, arrays: dict[str, np.ndarray]) -> None:
    """Write a model file (.npz, uncompressed and without pickles: the bytes depend only on the arrays)."""
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
