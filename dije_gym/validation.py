"""Argument checks shared by the estimator, the envs and the controllers: a bad value raises
ValueError naming the argument, its unit and what is valid."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def is_int(value: Any) -> bool:
    """A real integer (numpy's too), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_number(name: str, value: Any, unit: str, low: float = 0.0, allow_low: bool = False) -> float:
    """A finite real number above ``low`` (or equal to it with ``allow_low``), as float."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok:
        value = float(value)
        ok = math.isfinite(value) and (value > low or (allow_low and value == low))
    if not ok:
        bound = f">= {low}" if allow_low else f"> {low}"
        raise ValueError(f"{name} must be a finite number {bound} ({unit}), got {value!r}")
    return value


def check_count(name: str, value: Any, what: str, optional: bool = False) -> int | None:
    """A positive int (or None when ``optional``)."""
    if value is None and optional:
        return None
    if not is_int(value) or value < 1:
        none = "None or " if optional else ""
        raise ValueError(f"{name} must be {none}a positive int number of {what}, got {value!r}")
    return int(value)


def check_seed(name: str, value: Any) -> int:
    """A non-negative int seed."""
    if not is_int(value) or value < 0:
        raise ValueError(f"{name} must be a non-negative int seed, got {value!r}")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """A bool (numpy's too): a truthy string such as "no" is an error, not True."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)
