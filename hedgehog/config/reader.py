"""Reading one TOML table with types and ranges checked: every error names the dotted key.

:class:`Table` reads the keys of one table and rejects those left over; :func:`check_number`
checks one value against its bounds; :func:`config_error` moves an implementation's
:class:`~hedgehog.errors.ValidationError` under its config key.
"""

from __future__ import annotations

import math
from typing import Any

from hedgehog.errors import ConfigError, ValidationError

_REQUIRED = object()


def type_name(value: Any) -> str:
    """What ``value`` is called in an error message: "an integer", "a table", ..."""
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


class Table:
    """Reads one TOML table, checking types and ranges; :meth:`done` rejects the keys left over."""

    def __init__(self, data: Any, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(prefix, f"must be a table, got {type_name(data)}")
        self.data = data
        self.prefix = prefix
        self.known: list[str] = []

    def key(self, name: str) -> str:
        """The dotted config key of ``name`` in this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        """The value of ``name`` unchecked (``default`` when absent; without one, it is required)."""
        self.known.append(name)
        if name not in self.data:
            if default is _REQUIRED:
                raise ConfigError(self.key(name), "is required")
            return default
        return self.data[name]

    def number(self, name: str, default: Any = _REQUIRED, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None,
               integer: bool = False) -> Any:
        """A number (an integer if ``integer``) within the given bounds, or ``default`` when absent."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        return check_number(self.key(name), value, gt=gt, ge=ge, lt=lt, le=le, integer=integer)

    def string(self, name: str, default: Any = _REQUIRED, choices: tuple[str, ...] | None = None) -> Any:
        value = self.raw(name, default)
        if name not in self.data:
            return value
        if not isinstance(value, str):
            raise ConfigError(self.key(name), f"must be a string, got {type_name(value)}")
        if choices is not None and value not in choices:
            raise ConfigError(self.key(name), f"must be one of {list(choices)}, got {value!r}")
        return value

    def table(self, name: str) -> Table:
        return Table(self.raw(name, {}), self.key(name))

    def done(self, allowed_extra: tuple[str, ...] = ()) -> None:
        for name in self.data:
            if name not in self.known and name not in allowed_extra:
                allowed = sorted(set(self.known) | set(allowed_extra))
                raise ConfigError(self.key(name), f"unknown key; allowed here: {allowed}")


#: Integers of a config must fit in a signed 64-bit integer (numpy's index type).
MAX_INT = 2**63 - 1


def check_number(key: str, value: Any, *, gt: float | None = None, ge: float | None = None,
                 lt: float | None = None, le: float | None = None, integer: bool = False) -> Any:
    """``value`` as int/float, or :class:`ConfigError` naming ``key`` and the allowed range.

    Checked as a number: an integer too large for a float (or, with ``integer``, for a
    64-bit integer) is refused, not converted; ``-0.0`` is returned as ``0.0``.
    """
    kind = "an integer" if integer else "a number"
    bounds = [f"> {gt:g}" if gt is not None else "", f">= {ge:g}" if ge is not None else "",
              f"< {lt:g}" if lt is not None else "", f"<= {le:g}" if le is not None else ""]
    allowed = kind + (" " + " and ".join(b for b in bounds if b) if any(bounds) else "")
    wrong_type = isinstance(value, bool) or not isinstance(value, int | float)
    if wrong_type or (integer and not isinstance(value, int)):
        raise ConfigError(key, f"must be {allowed}, got {type_name(value)} {_short(value)}")
    if isinstance(value, int):
        if integer and abs(value) > MAX_INT:
            raise ConfigError(key, f"must be {allowed} (and fit in 64 bits), got an integer of "
                                   f"{len(str(abs(value)))} digits")
        if not integer:
            try:
                value = float(value)
            except OverflowError:
                raise ConfigError(key, f"must be finite ({allowed}), got an integer of "
                                       f"{len(str(abs(value)))} digits") from None
    if not math.isfinite(value):
        raise ConfigError(key, f"must be finite ({allowed}), got {value!r}")
    if ((gt is not None and not value > gt) or (ge is not None and not value >= ge)
            or (lt is not None and not value < lt) or (le is not None and not value <= le)):
        raise ConfigError(key, f"must be {allowed}, got {_short(value)}")
    return int(value) if integer else float(value) + 0.0


def _short(value: Any) -> str:
    """``repr(value)``, or its length for a very long one (a 400-digit integer)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def config_error(exc: ValidationError, prefix: str = "") -> ConfigError:
    """A ValidationError from an implementation as a ConfigError under the config key ``prefix``."""
    field = exc.field
    text = str(exc)
    message = text[len(field) + 2:] if text.startswith(f"{field}: ") else text
    if prefix and not field.startswith(prefix):
        tail = field.split(".", 1)[-1]
        field = f"{prefix}.{tail}"
    return ConfigError(field, message)
