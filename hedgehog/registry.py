"""Name resolution of implementations through entry points (one door for built-ins and plugins).

Groups, one per interface: ``hedgehog.spike_laws``, ``hedgehog.broad_phases``,
``hedgehog.integrators``, ``hedgehog.constraints``, ``hedgehog.writers``. A name resolves to the entry
point of that name in its group; a ``"package.module:Class"`` string resolves by
import, for code that is not packaged yet. Resolution rules (docs/plugins.md):

- two installed distributions that register one name in one group make that
  name an error that names both distributions (never a silent pick);
- a plugin that fails to import is reported with its distribution and the
  import error, and only that name fails: resolving any other name still works;
- what is loaded must be a concrete subclass of the group's interface.

Entry-point scans are cached per group, ``sys.path`` and the modification times of its
directories (a package installed while running is seen); :func:`clear_cache` forgets them.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import sys
from collections.abc import Iterable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

import attrs

from hedgehog.errors import PluginError, ValidationError

GROUPS: dict[str, str] = {
    "spike_law": "hedgehog.spike_laws",
    "broad_phase": "hedgehog.broad_phases",
    "integrator": "hedgehog.integrators",
    "constraint": "hedgehog.constraints",
    "writer": "hedgehog.writers",
}

_KIND_OF_GROUP: dict[str, str] = {g: k for k, g in GROUPS.items()}


class ParameterError(ValidationError, PluginError):
    """A parameter given to a named implementation is unknown, missing or has a bad value.

    It is both a :class:`~hedgehog.errors.ValidationError` (``field`` names the
    parameter) and a :class:`~hedgehog.errors.PluginError`.
    """


@attrs.frozen
class Registration:
    """One entry point of one distribution: ``name = module:attr`` in ``group``."""

    group: str
    name: str
    value: str
    distribution: str
    version: str
    entry_point: EntryPoint = attrs.field(eq=False, repr=False)

    @property
    def kind(self) -> str:
        return _KIND_OF_GROUP[self.group]


def kind_of(kind_or_group: str) -> str:
    """The kind (``"spike_law"``, ...) for a kind or a group name; PluginError for anything else."""
    if kind_or_group in GROUPS:
        return kind_or_group
    if kind_or_group in _KIND_OF_GROUP:
        return _KIND_OF_GROUP[kind_or_group]
    raise PluginError(f"unknown kind {kind_or_group!r}; kinds: {sorted(GROUPS)} "
                      f"(or groups {sorted(_KIND_OF_GROUP)})")


def interface(kind: str) -> type:
    """The abstract base class every implementation of ``kind`` must subclass."""
    from hedgehog.broadphase import BroadPhase
    from hedgehog.constraints import Constraint
    from hedgehog.integrators import Integrator
    from hedgehog.laws import SpikeLaw
    from hedgehog.writers import Writer

    return {"spike_law": SpikeLaw, "broad_phase": BroadPhase, "integrator": Integrator,
            "constraint": Constraint, "writer": Writer}[kind_of(kind)]


# -- scanning ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _scan(group: str, path_key: tuple[tuple[str, int], ...]) -> tuple[Registration, ...]:
    regs = []
    for ep in entry_points(group=group):
        dist = ep.dist
        regs.append(Registration(group=group, name=ep.name, value=ep.value,
                                 distribution=getattr(dist, "name", None) or "<unknown>",
                                 version=getattr(dist, "version", None) or "?", entry_point=ep))
    return tuple(sorted(regs, key=lambda r: (r.name, r.distribution)))


def _path_key() -> tuple[tuple[str, int], ...]:
    """``sys.path`` with each entry's modification time: installing a package changes the key."""
    key = []
    for entry in sys.path:
        try:
            key.append((entry, os.stat(entry or ".").st_mtime_ns))
        except OSError:
            key.append((entry, -1))
    return tuple(key)


def registrations(kind: str) -> tuple[Registration, ...]:
    """Every entry point registered for ``kind``, sorted by name then distribution.

    Cached per group; the cache is keyed on ``sys.path`` and the modification times of its
    directories, so a package installed or a path added while running is seen.
    """
    return _scan(GROUPS[kind_of(kind)], _path_key())


def names(kind: str) -> list[str]:
    """The registered names of ``kind``, sorted (duplicates and broken plugins included)."""
    return sorted({r.name for r in registrations(kind)})


def clear_cache() -> None:
    """Forget every cached entry-point scan and loaded class."""
    _scan.cache_clear()
    _load_registration.cache_clear()


def duplicates(regs: Iterable[Registration]) -> dict[str, list[Registration]]:
    """Names claimed by more than one distribution, with their registrations."""
    by_name: dict[str, list[Registration]] = {}
    for r in regs:
        by_name.setdefault(r.name, []).append(r)
    return {n: rs for n, rs in by_name.items() if len({r.distribution for r in rs}) > 1}


def _describe(r: Registration) -> str:
    return f"{r.distribution} {r.version} ({r.value})"


# -- loading ----------------------------------------------------------------------------
def check_interface(kind: str, obj: Any, label: str) -> type:
    """``obj`` if it is a concrete subclass of the interface of ``kind``, else a PluginError."""
    iface = interface(kind)
    if not (isinstance(obj, type) and issubclass(obj, iface)):
        raise PluginError(f"{kind} {label} resolved to {obj!r}, which does not implement "
                          f"{iface.__module__}.{iface.__name__}")
    if inspect.isabstract(obj):
        missing = sorted(getattr(obj, "__abstractmethods__", ()))
        raise PluginError(f"{kind} {label} resolved to {obj.__module__}.{obj.__qualname__}, which "
                          f"does not implement the abstract methods {missing} of {iface.__name__}")
    return obj


@functools.lru_cache(maxsize=256)
def _load_registration(reg: Registration) -> type:
    try:
        obj = reg.entry_point.load()
    except Exception as exc:
        raise PluginError(f"{reg.kind} {reg.name!r} from distribution {reg.distribution} "
                          f"{reg.version} ({reg.value}) failed to import: "
                          f"{type(exc).__name__}: {exc}") from exc
    return check_interface(reg.kind, obj, f"{reg.name!r} from distribution {reg.distribution}")


def load_registration(reg: Registration) -> type:
    """The class of one registration, checked against its interface (PluginError if broken)."""
    return _load_registration(reg)


def load_path(kind: str, path: str) -> type:
    """The class named by ``"package.module:Class"`` (``Class`` may be dotted), interface-checked."""
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise PluginError(f"{kind} {path!r}: a class path has the form 'package.module:Class'")
    try:
        obj: Any = importlib.import_module(module)
    except Exception as exc:
        raise PluginError(f"{kind} {path!r}: module {module!r} cannot be imported: "
                          f"{type(exc).__name__}: {exc}") from exc
    try:
        for part in attr.split("."):
            obj = getattr(obj, part)
    except AttributeError as exc:
        raise PluginError(f"{kind} {path!r}: module {module!r} has no attribute {attr!r}") from exc
    return check_interface(kind, obj, repr(path))


def load_class(kind: str, name: str) -> type:
    """The class registered as ``name`` for ``kind`` (e.g. ``"spike_law"``), checked against its interface.

    ``name`` is an entry-point name of the kind's group or a ``"package.module:Class"`` path.
    Raises :class:`~hedgehog.errors.PluginError` for an unknown name (listing the installed
    ones), a name claimed by two distributions (naming both), a plugin that fails to import
    (naming its distribution and the error) or a class that does not implement the interface.
    """
    kind = kind_of(kind)
    if not isinstance(name, str) or not name:
        raise PluginError(f"{kind}: expected a registered name or 'package.module:Class', got {name!r}")
    if ":" in name:
        return load_path(kind, name)
    regs = registrations(kind)
    found = [r for r in regs if r.name == name]
    if not found:
        elsewhere = [k for k in GROUPS if k != kind and name in names(k)]
        hint = f"; {name!r} is a {' and a '.join(elsewhere)}" if elsewhere else ""
        raise PluginError(f"no {kind} named {name!r} in entry-point group {GROUPS[kind]!r}; "
                          f"installed: {names(kind)} (or give a 'package.module:Class' path){hint}")
    if len({r.distribution for r in found}) > 1:
        claims = "; ".join(_describe(r) for r in found)
        raise PluginError(f"{kind} {name!r} is registered by {len(found)} distributions: {claims}. "
                          "Uninstall one, or use the 'package.module:Class' path of the one you mean")
    return load_registration(found[0])


# -- parameters -------------------------------------------------------------------------
def parameter_names(cls: type) -> tuple[list[str], list[str]]:
    """(all, required) keyword parameters of ``cls``: its attrs init fields, else its signature."""
    if attrs.has(cls):
        fields = [f for f in attrs.fields(cls) if f.init]
        return ([f.alias or f.name for f in fields],
                [f.alias or f.name for f in fields if f.default is attrs.NOTHING])
    sig = inspect.signature(cls)
    params = [p for p in sig.parameters.values()
              if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    return [p.name for p in params], [p.name for p in params if p.default is p.empty]


def _check_parameters(kind: str, cls: type, params: dict[str, Any]) -> None:
    label = f"{cls.__module__}.{cls.__qualname__}"
    allowed, required = parameter_names(cls)
    accepts_any = not attrs.has(cls) and any(
        p.kind == p.VAR_KEYWORD for p in inspect.signature(cls).parameters.values())
    if not accepts_any:
        for key in params:
            if key not in allowed:
                raise ParameterError(f"{kind}.{key}", f"unknown parameter of {label}; "
                                     f"parameters: {allowed}")
    missing = [r for r in required if r not in params]
    if missing:
        raise ParameterError(f"{kind}.{missing[0]}", f"required parameter(s) {missing} of {label} "
                             f"not given; parameters: {allowed} (required: {required})")
    if attrs.has(cls):
        for f in attrs.fields(cls):
            key = f.alias or f.name
            conv = f.converter
            simple = conv is not None and callable(conv) and not (
                hasattr(attrs, "Converter") and isinstance(conv, attrs.Converter))
            if key in params and simple:
                try:
                    conv(params[key])
                except Exception as exc:
                    raise ParameterError(f"{kind}.{key}", f"bad value {params[key]!r} for {label}: "
                                         f"{exc}") from exc


def create(kind: str, spec: Any, **params: Any) -> Any:
    """An instance from an instance (returned as is), a class, a registered name or a class path.

    Parameters are checked against the class's attrs fields before construction: an
    unknown or missing parameter, or a value its converter rejects, raises
    :class:`ParameterError` naming the parameter and the allowed ones. Spike laws are
    also range-checked (:meth:`~hedgehog.laws.SpikeLaw.validate`).
    """
    kind = kind_of(kind)
    iface = interface(kind)
    if isinstance(spec, iface):
        if params:
            raise PluginError(f"{kind}: parameters {sorted(params)} given together with an instance "
                              f"of {type(spec).__name__}; give a name or a class instead")
        return spec
    if isinstance(spec, type):
        cls = check_interface(kind, spec, f"{spec.__module__}.{spec.__qualname__}")
    elif isinstance(spec, str):
        cls = load_class(kind, spec)
    else:
        raise PluginError(f"{kind}: expected an instance of {iface.__name__}, a class, a registered "
                          f"name or 'package.module:Class', got {spec!r}")
    _check_parameters(kind, cls, params)
    try:
        obj = cls(**params)
    except ValidationError:
        raise
    except (TypeError, ValueError) as exc:
        allowed, _ = parameter_names(cls)
        raise ParameterError(kind, f"{cls.__qualname__}({', '.join(sorted(params))}) failed: {exc}; "
                             f"parameters: {allowed}") from exc
    from hedgehog.laws import SpikeLaw

    if isinstance(obj, SpikeLaw):
        obj.validate(kind)
    return obj


__all__ = [
    "GROUPS",
    "ParameterError",
    "Registration",
    "check_interface",
    "clear_cache",
    "create",
    "duplicates",
    "interface",
    "kind_of",
    "load_class",
    "load_path",
    "load_registration",
    "names",
    "parameter_names",
    "registrations",
]
