"""Validation of control configuration values, in one place: one error type, whose message names
the field, the value and what is allowed, and the checks every config constructor uses. A bool is
never a number here (True is not a gain of 1)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["ControlConfigError", "check_number", "check_int", "check_vec3"]


class ControlConfigError(ValueError):
    """A control configuration value is out of its allowed range.

    Attributes:
        field: dotted name of the offending field; value: the value given; allowed: what is allowed.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r}: {allowed}")


def check_number(name: str, v: Any, lo: float, hi: float) -> None:
    """ControlConfigError naming `name` unless v is a finite number (not a bool) in [lo, hi]."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise ControlConfigError(name, v, f"must be a finite number in [{lo:g}, {hi:g}]")


def check_int(name: str, v: Any, lo: int, hi: int) -> None:
    """ControlConfigError naming `name` unless v is an integer (not a bool) in [lo, hi]."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ControlConfigError(name, v, f"must be an integer in [{lo}, {hi}]")


def check_vec3(name: str, v: Any, lo: float = -20.0, hi: float = 20.0) -> None:
    """ControlConfigError naming `name` unless v is a list or tuple of 3 numbers, each in [lo, hi] [m]."""
    if not isinstance(v, (tuple, list)) or len(v) != 3:
        raise ControlConfigError(name, v, "must be a list of 3 numbers [m]")
    for i, x in enumerate(v):
        check_number(f"{name}[{i}]", x, lo, hi)
