"""The callback and writer protocol of :meth:`Simulation.run` (after HOOMD-blue's writers)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import attrs

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


@runtime_checkable
class Callback(Protocol):
    """Called with the simulation after every ``period``-th step; returning True stops the run."""

    period: int

    def __call__(self, sim: Simulation) -> Any: ...


@attrs.frozen
class Every:
    """Wrap a plain function ``fn(sim)`` to be called every ``period`` steps."""

    period: int = attrs.field(validator=attrs.validators.ge(1))
    fn: Callable[[Simulation], Any]

    def __call__(self, sim: Simulation) -> Any:
        return self.fn(sim)


def as_callback(obj: Callback | Callable[[Simulation], Any]) -> Callback:
    """A callback with a period: objects with ``period`` are kept, plain callables run every step."""
    if isinstance(getattr(obj, "period", None), int):
        return obj  # type: ignore[return-value]
    return Every(1, obj)
