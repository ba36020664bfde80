"""Name resolution of implementations through entry points (one door for built-ins and plugins).

Groups: ``hedgehog.spike_laws``, ``hedgehog.broad_phases``, ``hedgehog.integrators``,
``hedgehog.constraints``. A ``"package.module:Class"`` string also resolves.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from hedgehog.errors import PluginError

GROUPS: dict[str, str] = {
    "spike_law": "hedgehog.spike_laws",
    "broad_phase": "hedgehog.broad_phases",
    "integrator": "hedgehog.integrators",
    "constraint": "hedgehog.constraints",
}


def _interface(kind: str) -> type:
    from hedgehog.broadphase import BroadPhase
    from hedgehog.constraints import Constraint
    from hedgehog.integrators import Integrator
    from hedgehog.laws import SpikeLaw

    return {"spike_law": SpikeLaw, "broad_phase": BroadPhase, "integrator": Integrator,
            "constraint": Constraint}[kind]


def load_class(kind: str, name: str) -> type:
    """The class registered as ``name`` for ``kind`` (e.g. ``"spike_law"``), checked against its interface."""
    if kind not in GROUPS:
        raise PluginError(f"unknown kind {kind!r}; kinds: {sorted(GROUPS)}")
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise PluginError(f"{kind} {name!r} cannot be imported: {exc}") from exc
    else:
        found = [ep for ep in entry_points(group=GROUPS[kind]) if ep.name == name]
        if not found:
            known = sorted({ep.name for ep in entry_points(group=GROUPS[kind])})
            raise PluginError(f"no {kind} named {name!r}; installed: {known}")
        dists = sorted({getattr(ep.dist, "name", "?") for ep in found})
        if len(dists) > 1:
            raise PluginError(f"{kind} {name!r} is claimed by several distributions: {dists}")
        try:
            cls = found[0].load()
        except Exception as exc:
            raise PluginError(f"{kind} {name!r} from distribution {dists[0]} failed to import: "
                              f"{type(exc).__name__}: {exc}") from exc
    iface = _interface(kind)
    if not (isinstance(cls, type) and issubclass(cls, iface)):
        raise PluginError(f"{kind} {name!r} resolved to {cls!r}, which does not implement "
                          f"{iface.__module__}.{iface.__name__}")
    return cls


def create(kind: str, spec: Any, **params: Any) -> Any:
    """An instance from an instance (returned as is), a class, or a registered name with parameters."""
    iface = _interface(kind)
    if isinstance(spec, iface):
        if params:
            raise PluginError(f"{kind}: parameters given together with an instance")
        return spec
    cls = spec if isinstance(spec, type) else load_class(kind, str(spec))
    if not issubclass(cls, iface):
        raise PluginError(f"{kind} {cls!r} does not implement {iface.__name__}")
    try:
        return cls(**params)
    except TypeError as exc:
        raise PluginError(f"{kind} {getattr(cls, '__name__', cls)}: bad parameters {sorted(params)}: "
                          f"{exc}") from exc
