"""The conformance kit: reusable checks and hypothesis strategies for hedgehog extensions.

A plugin's own test suite calls one check per implementation (docs/plugins.md)::

    from hedgehog.testing import (check_spike_law, check_broad_phase, check_integrator,
                                  check_constraint, check_writer)

    def test_my_law():
        check_spike_law(lambda: MyLaw(E=100.0, yield_stress=1.0))

Submodules, one per interface: :mod:`hedgehog.testing.laws` (SpikeLaw),
:mod:`hedgehog.testing.broadphase` (BroadPhase), :mod:`hedgehog.testing.integrators`
(Integrator), :mod:`hedgehog.testing.constraints` (Constraint), :mod:`hedgehog.testing.writers`
(Writer), and
:mod:`hedgehog.testing.strategies` (random star-shaped particles and dense
configurations). Every public name of the submodules is available here; the
submodules are imported on first use, so ``import hedgehog.testing`` is cheap.

The kit needs hypothesis (and a plugin's suite runs it under pytest): both come with the
extra ``hedgehog-dem[testing]``; without hypothesis, importing this package says so.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

#: The extra that installs the kit's own dependencies.
EXTRA = "hedgehog-dem[testing]"

try:
    import hypothesis  # noqa: F401
except ModuleNotFoundError as exc:
    if exc.name != "hypothesis":
        raise
    raise ModuleNotFoundError("hedgehog.testing (the conformance kit) needs hypothesis, which is not "
                              f"installed: pip install \"{EXTRA}\"", name="hypothesis") from exc

#: Submodules whose public names this package re-exports, searched in this order.
SUBMODULES: tuple[str, ...] = ("strategies", "integrators", "constraints", "laws", "broadphase", "writers")


def _module(name: str) -> ModuleType | None:
    full = f"{__name__}.{name}"
    try:
        return importlib.import_module(full)
    except ModuleNotFoundError as exc:
        if exc.name == full:
            return None
        raise


def _public(mod: ModuleType) -> list[str]:
    declared = getattr(mod, "__all__", None)
    if declared is not None:
        return list(declared)
    return [k for k, v in vars(mod).items()
            if not k.startswith("_") and getattr(v, "__module__", None) == mod.__name__]


def _exports() -> dict[str, str]:
    table: dict[str, str] = {}
    for sub in SUBMODULES:
        mod = _module(sub)
        if mod is None:
            continue
        for name in _public(mod):
            table.setdefault(name, sub)
    return table


def __getattr__(name: str) -> Any:
    if name == "__all__":
        return sorted(_exports())
    if name in SUBMODULES:
        mod = _module(name)
        if mod is not None:
            return mod
    sub = _exports().get(name)
    if sub is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{sub}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_exports()))
