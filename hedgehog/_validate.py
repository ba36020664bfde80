"""Small reusable checks that raise :class:`ValidationError` naming the field and range.

Numbers are checked as numbers: a string (``"0.1"``), a boolean or ``None`` where a number
is meant is refused, never converted, and so is an integer too large for a float.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

from hedgehog.errors import ValidationError


def _describe(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def numeric_array(field: str, value: Any) -> np.ndarray:
    """``value`` (a number or nested sequence of numbers) as a float array; strings, booleans refused."""
    if isinstance(value, str | bytes) or value is None or isinstance(value, bool | np.bool_):
        raise ValidationError(field, f"must be a number or numbers, got {_describe(value)}")
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError, OverflowError):
        raise ValidationError(field, f"must be a number or numbers, got {_describe(value)}") from None
    if arr.dtype.kind in "iuf":
        return arr.astype(float, copy=False)
    if arr.dtype.kind == "O":
        try:
            flat = [x for x in arr.ravel()]
            if any(isinstance(x, str | bytes | bool | np.bool_) or x is None for x in flat):
                raise TypeError
            return np.array([float(x) for x in flat], dtype=float).reshape(arr.shape)
        except OverflowError:
            raise ValidationError(field, "must be finite numbers, got an integer too large for a "
                                         "float") from None
        except (TypeError, ValueError):
            pass
    raise ValidationError(field, f"must be a number or numbers, got {_describe(value)}")


def number(field: str, value: Any, *, integer: bool = False) -> Any:
    """One number (an int with ``integer``): strings, booleans, None and arrays refused; float or int."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        kind = "an integer" if integer else "a number"
        raise ValidationError(field, f"must be {kind}, got {_describe(value)}")
    if integer:
        if not isinstance(value, numbers.Integral):
            raise ValidationError(field, f"must be an integer, got {_describe(value)}")
        return int(value)
    try:
        return float(value) + 0.0
    except OverflowError:
        raise ValidationError(field, "must be a finite number, got an integer too large for a "
                                     "float") from None


def integer_at_least(field: str, value: Any, low: int) -> int:
    """An integer >= ``low`` (a bool or a float is refused)."""
    n = number(field, value, integer=True)
    if n < low:
        raise ValidationError(field, f"must be an integer >= {low}, got {n}")
    return n


def positive_finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is a finite number > 0."""
    arr = numeric_array(field, value)
    bad = ~(np.isfinite(arr) & (arr > 0))
    if np.any(bad):
        where = "" if arr.ndim == 0 else f" at index {int(np.flatnonzero(bad.ravel())[0])}"
        first = arr.ravel()[np.flatnonzero(bad.ravel())[0]] if arr.ndim else arr
        raise ValidationError(field, f"must be finite and > 0, got {float(first)!r}{where}")


def nonnegative_finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is a finite number >= 0."""
    arr = numeric_array(field, value)
    bad = ~(np.isfinite(arr) & (arr >= 0))
    if np.any(bad):
        idx = int(np.flatnonzero(bad.ravel())[0])
        raise ValidationError(field, f"must be finite and >= 0, got {float(arr.ravel()[idx])!r}")


def finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is a finite number."""
    arr = numeric_array(field, value)
    if not np.all(np.isfinite(arr)):
        idx = int(np.flatnonzero(~np.isfinite(arr).ravel())[0])
        raise ValidationError(field, f"must be finite, got {float(arr.ravel()[idx])!r}")


def param_array(value: Any, field: str = "parameter") -> float | np.ndarray:
    """Converter for law parameters: a Python float, or a 1-D float array (one per spike).

    Strings and booleans are refused (``Prandtl(E="100")``), naming the parameter.
    """
    if isinstance(value, np.ndarray | list | tuple):
        arr = numeric_array(field, value)
        if arr.ndim >= 1:
            return np.ascontiguousarray(arr, dtype=float)
        return float(arr)
    if isinstance(value, np.generic) and not isinstance(value, np.bool_):
        value = value.item()
    return number(field, value)


def vector(field: str, value: Any, size: int | None = None) -> np.ndarray:
    """A 1-D float array (of ``size`` entries when given); strings refused."""
    arr = numeric_array(field, value).reshape(-1)
    if size is not None and arr.shape != (size,):
        raise ValidationError(field, f"must be {size} numbers, got {arr.size}")
    return arr.copy()


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is a real number (not a bool) that is finite (and fits a float)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def int_arg(lo: int) -> Callable[[str], int]:
    """An argparse ``type`` for a command-line integer ``>= lo``: a clear message otherwise."""
    import argparse

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {text!r}") from None
        if n < lo:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {n}")
        return n

    return parse


def one_of(field: str, *choices: str) -> Callable[[object, Any, Any], None]:
    """An attrs validator: ``value`` must be one of ``choices``; the error names ``field`` and them."""
    allowed = " or ".join(repr(c) for c in choices)

    def check(instance: object, attribute: Any, value: Any) -> None:
        if value not in choices:
            raise ValidationError(field, f"must be {allowed}, got {value!r}")
    return check
