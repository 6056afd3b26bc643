"""Argument checks shared by the modules: one clear ValueError naming the argument."""

from __future__ import annotations

import numpy as np


def check_int(name: str, value, minimum: int = 1) -> int:
    """``value`` as an int if it is an integer (not a bool) >= ``minimum``, else ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or value < minimum:
        what = "a non-negative integer" if minimum == 0 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return int(value)


def check_number(name: str, value, low: float | None = None, high: float | None = None,
                 low_open: bool = False) -> float:
    """``value`` if it is a finite real number (not a bool) in [low, high] (``low_open``:
    (low, high]), else ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)) \
            or not np.isfinite(value) or (low is not None and (
                value <= low if low_open else value < low)) \
            or (high is not None and value > high):
        where = "" if low is None and high is None else (
            f" in {'(' if low_open else '['}{low}, {high}]" if high is not None
            else f" {'>' if low_open else '>='} {low}")
        raise ValueError(f"{name} must be a finite number{where}, got {value!r}")
    return value


def check_pairs(name: str, value, n: int, integer: bool = False) -> tuple:
    """``value`` if it is ``n`` pairs (low, high) of numbers with low < high (``integer``:
    instead ``n`` integers >= 1), else ValueError."""
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if len(items) != n or isinstance(value, (str, dict)):
        ok = False
    elif integer:
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1
                 for v in items)
    else:
        ok = all(isinstance(p, (tuple, list)) and len(p) == 2 and all(
            isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and np.isfinite(v) for v in p) and p[0] < p[1] for p in items)
    if not ok:
        what = f"{n} integers >= 1" if integer else f"{n} ranges [low, high] with low < high"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return value


def check_choice(name: str, value, choices: tuple) -> str:
    """``value`` if it is one of ``choices``, else ValueError listing them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def shown(path) -> str:
    """A path as an error message shows it: as is, or quoted when it holds characters that
    would break the message's one line (a newline, a control character)."""
    text = str(path)
    return text if text.isprintable() else repr(text)
