"""One fresh implementation per check, from an instance (deep-copied) or a factory."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def fresh(spec: T | Callable[[], T], base: type[T]) -> T:
    """A deep copy of ``spec`` if it is an instance of ``base``, else ``spec()`` (checked to be one)."""
    if isinstance(spec, base):
        return copy.deepcopy(spec)
    made: Any = spec()  # type: ignore[operator]
    if not isinstance(made, base):
        raise AssertionError(f"the factory returned {made!r}, not a {base.__qualname__} ({base.__module__})")
    return made
