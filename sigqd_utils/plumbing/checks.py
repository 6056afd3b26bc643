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


def _number(v) -> bool:
    """Whether ``v`` is a finite real number (not a bool)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and \
        not isinstance(v, (bool, np.bool_)) and bool(np.isfinite(v))


def check_number(name: str, value, low: float | None = None, high: float | None = None,
                 low_open: bool = False) -> float:
    """``value`` if it is a finite real number (not a bool) in [low, high] (``low_open``:
    (low, high]), else ValueError."""
    if not _number(value) or (low is not None and (value <= low if low_open else value < low)) \
            or (high is not None and value > high):
        where = "" if low is None and high is None else (
            f" in {'(' if low_open else '['}{low}, {high}]" if high is not None
            else f" {'>' if low_open else '>='} {low}")
        raise ValueError(f"{name} must be a finite number{where}, got {value!r}")
    return value


def _items(value) -> tuple | None:
    """``value`` as a tuple if it is a sequence (not a string or a mapping), else None."""
    if isinstance(value, (str, dict)):
        return None
    try:
        return tuple(value)
    except TypeError:
        return None


def check_ranges(name: str, value, n: int) -> tuple:
    """``value`` if it is ``n`` ranges (low, high) of finite numbers with low < high, else
    ValueError."""
    items = _items(value)
    if items is None or len(items) != n or not all(
            _items(p) is not None and len(p) == 2 and all(map(_number, p)) and p[0] < p[1]
            for p in items):
        raise ValueError(f"{name} must be {n} ranges [low, high] with low < high, "
                         f"got {value!r}")
    return value


def check_counts(name: str, value, n: int | None = None) -> tuple:
    """``value`` if it is ``n`` integers >= 1 (None: any number of them but none), else
    ValueError."""
    items = _items(value)
    if items is None or not items or (n is not None and len(items) != n) or not all(
            isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 1
            for v in items):
        what = "integers >= 1" if n is None else f"{n} integers >= 1"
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
