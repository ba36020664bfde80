"""Constraints: corrections applied after the spike update, before forces are summed.

The interface
-------------
A :class:`Constraint` sees the simulation and the step's :class:`~hedgehog.step.StepData`
after every spike has been updated by its law (MODEL.md section 2, step 3) and
before forces are assembled (step 4). It may change, in place, the spike
lengths ``sim.state.length`` (m), plastic strains ``sim.state.plastic_strain``,
spike forces ``data.force`` (N/m) and add per-particle forces and moments to
``data.extra_force`` (N/m) and ``data.extra_moment`` (N). The default does nothing.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any

import attrs

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation
    from hedgehog.step import StepData


class Constraint(abc.ABC):
    """Interface of a per-particle constraint (e.g. area preservation, a later issue)."""

    @abc.abstractmethod
    def apply(self, sim: Simulation, data: StepData) -> None:
        """Adjust the step's spike state in place; must leave satisfied particles unchanged."""

    def bind(self, sim: Simulation) -> None:  # noqa: B027 - optional hook
        """Called once when the simulation is built (to read initial areas, say)."""

    def get_state(self) -> dict[str, Any]:
        """The constraint's mutable run-time state (arrays and scalars) for a checkpoint; default none.

        Everything :meth:`bind` derives from the simulation is rebuilt, not stored.
        """
        return {}

    def set_state(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        """Restore what :meth:`get_state` returned (after :meth:`bind` on the rebuilt simulation)."""


@attrs.frozen
class NoConstraint(Constraint):
    """The paper's model: no constraint (particles may lose area, the paper's Fig. 6)."""

    def apply(self, sim: Simulation, data: StepData) -> None:
        return None


__all__ = ["Constraint", "NoConstraint"]
