"""The callback and writer protocol of :meth:`Simulation.run` (after HOOMD-blue's writers)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import attrs

from hedgehog.errors import ValidationError

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


@runtime_checkable
class Callback(Protocol):
    """Called with the simulation after every ``period``-th step; returning True stops the run."""

    period: int

    def __call__(self, sim: Simulation) -> Any: ...


def _period(instance: Any, attribute: attrs.Attribute, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValidationError("Every.period", f"must be an integer >= 1 (steps), got {value!r}")


def _callable(instance: Any, attribute: attrs.Attribute, value: object) -> None:
    if not callable(value):
        raise ValidationError("Every.fn", f"must be callable as fn(sim), got {type(value).__name__} "
                                          f"{value!r}")


@attrs.frozen
class Every:
    """Wrap a plain function ``fn(sim)`` to be called every ``period`` steps."""

    period: int = attrs.field(validator=_period)
    fn: Callable[[Simulation], Any] = attrs.field(validator=_callable)

    def __call__(self, sim: Simulation) -> Any:
        return self.fn(sim)


def as_callback(obj: Callback | Callable[[Simulation], Any], field: str = "callback") -> Callback:
    """A callback with a period: objects with ``period`` are kept, plain callables run every step.

    Anything else (a number, a callable with a period that is not an integer >= 1) raises
    :class:`~hedgehog.errors.ValidationError` naming ``field``.
    """
    if not callable(obj):
        raise ValidationError(field, f"must be callable as cb(sim) (a function or an object with period and "
                                     f"__call__), got {type(obj).__name__} {obj!r}")
    period = getattr(obj, "period", None)
    if period is None:
        return Every(1, obj)  # type: ignore[return-value]
    if isinstance(period, bool) or not isinstance(period, int) or period < 1:
        raise ValidationError(f"{field}.period", f"must be an integer >= 1 (steps), got {period!r}")
    return obj  # type: ignore[return-value]


def as_callbacks(callbacks: Any) -> list[Callback]:
    """The callbacks of :meth:`Simulation.run` (an iterable), each checked by :func:`as_callback`."""
    if callable(callbacks) or isinstance(callbacks, str | bytes):
        callbacks = [callbacks]
    try:
        items = list(callbacks)
    except TypeError:
        raise ValidationError("callbacks", "must be an iterable of callbacks, got "
                                           f"{type(callbacks).__name__} "
                                           f"{callbacks!r}") from None
    return [as_callback(c, f"callbacks[{k}]") for k, c in enumerate(items)]
