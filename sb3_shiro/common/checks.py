"""Checks of option values that name the option: a bool or non-number refused, a fractional count or a NaN not
truncated or passed on (used by the model, its levels, the callbacks and the envs)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: The largest seed there is: SB3 seeds numpy's global generator with it, which takes 32-bit seeds.
MAX_SEED = 2**32 - 1


def is_number(value: Any) -> bool:
    """A real number, numpy's included, and not a bool (``True`` is an int to Python, never a setting here)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_int(name: str, value: Any, minimum: int = 1, why: str = "") -> int:
    """``value`` as an int, refused naming ``name``: a bool, a non-number, a float that is not whole (a whole one,
    e.g. YAML's ``!!float 1e6``, is taken: nothing is lost) or a value below ``minimum`` (``why`` says why)."""
    if not is_number(value):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    if not float(value).is_integer():
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}{why}, got {int(value)}")
    return int(value)


def check_float(
    name: str, value: Any, low: float | None = None, high: float | None = None, *, low_open: bool = False
) -> float:
    """``value`` as a float, refused naming ``name``: a bool, a non-number, NaN or inf, or a value outside
    ``[low, high]`` (``(low, high]`` with ``low_open``; None: unbounded on that side)."""
    if not is_number(value):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    number = float(value)
    too_low = low is not None and (number <= low if low_open else number < low)
    if math.isfinite(number) and not too_low and (high is None or number <= high):
        return number
    if low is not None and high is not None:
        bounds = f" in {'(' if low_open else '['}{low:g}, {high:g}]"
    elif low is not None:
        bounds = f" {'>' if low_open else '>='} {low:g}"
    else:
        bounds = "" if high is None else f" <= {high:g}"
    raise ValueError(f"{name} must be a finite number{bounds}, got {value!r}")


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool, refused naming ``name`` unless it is one (numpy's included): ``bool("no")`` is True."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")
    return bool(value)
