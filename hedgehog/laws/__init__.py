"""Spike laws: the one-dimensional constitutive behaviour of a spike (docs/model.md §3).

The interface
-------------
A :class:`SpikeLaw` maps the total compressive strain ``eps`` of many spikes at
once (compression positive, dimensionless) and their state to the compressive
stress (Pa, or any consistent unit) and a new state. It is *pure*: it returns a
new state dict and never mutates its inputs. The spike force is ``f = A * s``
(docs/model.md §3), applied by the engine, not by the law.

Parameters are attrs fields listed in ``parameters``; each is a float or a 1-D
array with one value per spike. The engine groups every particle that uses the
same law class into one instance with concatenated per-spike arrays, so a law
is evaluated for all its spikes of a simulation in one vectorised call.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import attrs
import numpy as np
from numpy.typing import NDArray

from hedgehog._validate import positive_finite

State = dict[str, NDArray[np.float64]]


class SpikeLaw(abc.ABC):
    """Interface of every spike law (docs/model.md §3).

    Subclasses are frozen attrs classes. Every law has an initial Young's
    modulus ``E`` (Pa) and an initial yield stress ``yield_stress`` (Pa): the
    engine uses them for stored energy and the quasi-static diagnostics of
    docs/model.md §5.
    """

    #: Names of the per-spike numeric parameters (attrs fields).
    parameters: ClassVar[tuple[str, ...]] = ()
    #: Parameters that must be finite and strictly positive.
    positive_parameters: ClassVar[tuple[str, ...]] = ()
    #: Parameters that must be finite and >= 0.
    nonnegative_parameters: ClassVar[tuple[str, ...]] = ()
    #: Units of the parameters, for ``hedgehog plugins`` and the docs.
    units: ClassVar[Mapping[str, str]] = {}

    E: Any
    yield_stress: Any

    # -- the contract -----------------------------------------------------------------
    @abc.abstractmethod
    def initial_state(self, n: int) -> State:
        """Virgin state of ``n`` spikes; must contain ``"plastic_strain"`` (dimensionless)."""

    @abc.abstractmethod
    def stress(self, strain: NDArray[np.float64], state: State,
               dt: float) -> tuple[NDArray[np.float64], State]:
        """Compressive stress (Pa) and new state for total strain ``strain`` over a step ``dt`` (s).

        ``strain`` and every state array have one entry per spike of this law.
        """

    def relax(self, state: State, dt: float) -> State:
        """State evolution of free spikes (zero stress) over ``dt`` (docs/model.md §2.3).

        Rate-independent laws leave the state unchanged, which is the default.
        """
        return state

    def admissible(self, stress: NDArray[np.float64], state: State) -> NDArray[np.bool_]:
        """Whether each ``stress`` (Pa) lies in the law's admissible set for ``state`` (bool array).

        For a rate-independent law this is the closed elastic domain (e.g. ``|s| <= sigma_y``);
        for a rate-dependent one, the set a long-held (converged) state must reach. Used by the
        conformance kit :mod:`hedgehog.testing.laws`; the default admits every stress.
        """
        return np.ones(np.shape(stress), dtype=bool)

    def stored_energy_density(self, strain: NDArray[np.float64], state: State) -> NDArray[np.float64]:
        """Stored elastic energy per unit volume (J/m^3): ``1/2 E (eps - eps_p)^2`` (docs/model.md §3)."""
        elastic = strain - state["plastic_strain"]
        return 0.5 * np.asarray(self.E) * elastic * elastic

    def trial_energy_density(self, strain: NDArray[np.float64], state: State,
                             dt: float) -> NDArray[np.float64] | None:
        """The potential of a trial from ``state`` (J/m^3): ``psi(eps) = int_{eps_p}^{eps} s(e) de``, or None.

        ``d psi / d eps`` must be the stress :meth:`stress` returns for ``strain`` from the same
        ``state`` over ``dt`` (Pa) at every compressive trial (``strain > eps_p``: only those load a
        spike); 0 below. The quasi-static integrator with ``minimiser = "lbfgs"`` minimises the spikes'
        trial energy ``sum A L psi`` where every law gives it (docs/quasistatic.md 4.5.13); None (the
        default) leaves it to Newton and the relaxation, which need only the stress.
        :func:`hedgehog.testing.laws.check_trial_energy` checks it.
        """
        return None

    def compiled_update(self, n: int) -> Callable[..., Any] | None:
        """The compiled twin of the whole spike update of a group of ``n`` spikes that all use this law.

        None (the default) means the engine evaluates :meth:`stress` in numpy. A twin is called
        ``twin(distance, plastic_strain, old_force, old_strain, ref_length, cross_section, dt)``
        and returns the :class:`~hedgehog.step.SpikeUpdate` that
        :class:`~hedgehog.laws.update.LawUpdate` would, bit for bit (see :class:`Prandtl`).
        """
        return None

    # -- grouping and validation ------------------------------------------------------
    def validate(self, field_prefix: str = "law") -> None:
        """Raise :class:`~hedgehog.errors.ValidationError` for a parameter out of range."""
        for name in self.positive_parameters:
            positive_finite(f"{field_prefix}.{name}", getattr(self, name))
        from hedgehog._validate import nonnegative_finite

        for name in self.nonnegative_parameters:
            nonnegative_finite(f"{field_prefix}.{name}", getattr(self, name))

    def n_values(self) -> int | None:
        """Number of spikes the per-spike parameter arrays describe (None if all scalar)."""
        sizes = {np.size(getattr(self, p)) for p in self.parameters if np.ndim(getattr(self, p)) > 0}
        if len(sizes) > 1:
            from hedgehog.errors import ValidationError

            raise ValidationError("law", f"per-spike parameter arrays differ in length: {sorted(sizes)}")
        return sizes.pop() if sizes else None

    def group_key(self) -> tuple[Any, ...]:
        """Laws with equal keys are evaluated together; by default the class and non-parameter fields."""
        others = tuple(
            (f.name, getattr(self, f.name))
            for f in attrs.fields(type(self))  # type: ignore[arg-type]
            if f.name not in self.parameters
        )
        return (type(self), others)

    def broadcast(self, n: int) -> dict[str, NDArray[np.float64]]:
        """Every parameter as an array of length ``n``."""
        return {p: np.broadcast_to(np.asarray(getattr(self, p), dtype=float), (n,)).copy()
                for p in self.parameters}

    @classmethod
    def concatenate(cls, laws: Sequence[SpikeLaw], sizes: Sequence[int]) -> SpikeLaw:
        """One law whose per-spike parameters are those of ``laws`` (with ``sizes`` spikes each), in order."""
        first = laws[0]
        params = {p: np.concatenate([law.broadcast(n)[p] for law, n in zip(laws, sizes, strict=True)])
                  for p in cls.parameters}
        return attrs.evolve(first, **params)  # type: ignore[misc]

    def take(self, index: np.ndarray) -> SpikeLaw:
        """The law restricted to the spikes ``index`` (array parameters are indexed)."""
        changes = {p: np.asarray(getattr(self, p))[index]
                   for p in self.parameters if np.ndim(getattr(self, p)) > 0}
        return attrs.evolve(self, **changes) if changes else self  # type: ignore[misc]


def _convert_parameter(value: Any, instance: Any, field: attrs.Attribute) -> float | np.ndarray:
    from hedgehog._validate import param_array

    return param_array(value, f"{type(instance).__name__}.{field.name}")


def parameter_field(unit: str, doc: str, default: Any = attrs.NOTHING) -> Any:
    """An attrs field for a per-spike law parameter with its unit in the metadata.

    The converter takes a number or a 1-D array of numbers and refuses anything else (a
    string such as ``"100"``, a boolean) with a :class:`~hedgehog.errors.ValidationError`
    naming the parameter.
    """
    return attrs.field(default=default, converter=attrs.Converter(_convert_parameter, takes_self=True,
                                                                        takes_field=True),
                       metadata={"unit": unit, "doc": doc})


from hedgehog.laws.prandtl import Prandtl  # noqa: E402

__all__ = ["Prandtl", "SpikeLaw", "State", "parameter_field"]
