"""Small reusable checks that raise :class:`ValidationError` naming the field and range."""

from __future__ import annotations

from typing import Any

import numpy as np

from hedgehog.errors import ValidationError


def positive_finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is finite and > 0."""
    arr = np.asarray(value, dtype=float)
    bad = ~(np.isfinite(arr) & (arr > 0))
    if np.any(bad):
        where = "" if arr.ndim == 0 else f" at index {int(np.flatnonzero(bad.ravel())[0])}"
        first = arr.ravel()[np.flatnonzero(bad.ravel())[0]] if arr.ndim else arr
        raise ValidationError(field, f"must be finite and > 0, got {float(first)!r}{where}")


def nonnegative_finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is finite and >= 0."""
    arr = np.asarray(value, dtype=float)
    bad = ~(np.isfinite(arr) & (arr >= 0))
    if np.any(bad):
        idx = int(np.flatnonzero(bad.ravel())[0])
        raise ValidationError(field, f"must be finite and >= 0, got {float(arr.ravel()[idx])!r}")


def finite(field: str, value: Any) -> None:
    """Raise unless every element of ``value`` is finite."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        idx = int(np.flatnonzero(~np.isfinite(arr).ravel())[0])
        raise ValidationError(field, f"must be finite, got {float(arr.ravel()[idx])!r}")


def param_array(value: Any) -> float | np.ndarray:
    """Converter for law parameters: a Python float, or a 1-D float array (one per spike)."""
    if isinstance(value, np.ndarray) and value.ndim >= 1:
        return np.ascontiguousarray(value, dtype=float)
    if isinstance(value, list | tuple):
        return np.ascontiguousarray(value, dtype=float)
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError("parameter", f"must be a number or an array of numbers, got {value!r}") from exc
