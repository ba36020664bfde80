"""Names of implementations in a config, resolved through :mod:`hedgehog.registry`.

:func:`check_params` resolves a name and checks the parameters a config gives it against
the class's constructor; :func:`instantiate` builds it once, so that its own range checks
run before any work starts. Both raise :class:`~hedgehog.errors.ConfigError` under the
config key.
"""

from __future__ import annotations

from typing import Any

import attrs

from hedgehog import registry
from hedgehog.config.reader import check_number, config_error, type_name
from hedgehog.errors import ConfigError, PluginError, ValidationError


def check_params(kind: str, name: str, params: dict[str, Any], prefix: str, *,
                 provided: tuple[str, ...] = ()) -> type:
    """Resolve ``name`` and check ``params`` against the class' constructor; returns the class."""
    try:
        cls = registry.load_class(kind, name)
    except PluginError as exc:
        raise ConfigError(f"{prefix}.{'law' if kind == 'spike_law' else 'name'}", str(exc)) from None
    allowed, required = registry.parameter_names(cls)
    names = {k: k in required for k in allowed}
    units = getattr(cls, "units", {}) or {}

    def describe() -> str:
        return ", ".join(f"{k} ({units[k]})" if units.get(k) else k for k in names) or "none"

    for key, value in params.items():
        if key not in names:
            raise ConfigError(f"{prefix}.{key}", f"unknown parameter of {kind} {name!r}; "
                                                 f"parameters: {describe()}")
        numeric = key in getattr(cls, "parameters", ())
        if numeric and (isinstance(value, bool) or not isinstance(value, int | float)):
            unit = f" ({units[key]})" if units.get(key) else ""
            raise ConfigError(f"{prefix}.{key}", f"must be a number{unit}, got {type_name(value)} {value!r}")
        if not isinstance(value, int | float | str | bool):
            raise ConfigError(f"{prefix}.{key}", f"must be a number, string or boolean, got "
                                                 f"{type_name(value)}")
        _check_typed(cls, key, value, f"{prefix}.{key}")
    for key, required in names.items():  # type: ignore[assignment]
        if required and key not in params and key not in provided:
            raise ConfigError(f"{prefix}.{key}", f"is required by {kind} {name!r}; parameters: {describe()}")
    return cls


def _field_type(cls: type, key: str) -> str:
    """The annotation of the attrs field ``key`` of ``cls`` as text ("" when unknown)."""
    if not attrs.has(cls):
        return ""
    for f in attrs.fields(cls):
        if f.alias == key or f.name == key:
            t = f.type
            return t if isinstance(t, str) else getattr(t, "__name__", str(t))
    return ""


def _check_typed(cls: type, key: str, value: Any, where: str) -> None:
    """A config value checked as what the field declares: numbers finite, integers whole and 64-bit."""
    declared = _field_type(cls, key).replace(" ", "")
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    if declared == "int":
        check_number(where, value, integer=True)
    elif numeric or declared == "float":
        check_number(where, value)
    elif declared == "bool" and not isinstance(value, bool):
        raise ConfigError(where, f"must be a boolean (true or false), got {type_name(value)} {value!r}")
    elif declared == "str" and not isinstance(value, str):
        raise ConfigError(where, f"must be a string, got {type_name(value)} {value!r}")


def instantiate(kind: str, name: str, params: dict[str, Any], prefix: str) -> Any:
    """An instance of ``name`` with ``params`` (its own range checks run), errors under ``prefix``."""
    try:
        obj = registry.create(kind, name, **params)
        if kind == "spike_law":
            obj.validate(prefix)
    except ValidationError as exc:
        raise config_error(exc, prefix) from None
    except PluginError as exc:
        raise ConfigError(prefix, str(exc)) from None
    return obj


#: Up to this many particles the default broad phase is ``nsquared``: it then runs fused with the
#: compiled narrow phase in one call per step, faster than a cell list (docs/performance.md).
SMALL_N = 200


def default_broad_phase(n_particles: int | None = None) -> str:
    """``nsquared`` for at most :data:`SMALL_N` particles, else ``cell_list`` if installed."""
    if n_particles is not None and n_particles <= SMALL_N:
        return "nsquared"
    try:
        registry.load_class("broad_phase", "cell_list")
    except PluginError:
        return "nsquared"
    return "cell_list"
