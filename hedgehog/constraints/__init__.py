"""Constraints: corrections of a trial after the spike laws, before the forces (docs/model.md §2, steps 3-4).

The interface
-------------
A :class:`Constraint` sees one trial (:class:`ConstraintInput`: the frozen geometry, the
crossings and the laws' result) and returns an :class:`~hedgehog.step.Adjustment`: new
spike lengths (m) and plastic strains, forces added to the spikes' axial forces (N/m),
per-particle forces (N/m) and moments (N), and its own new run-time state. It never
changes the simulation (after ASE's ``adjust_positions``/``adjust_forces``): the
simulation applies the adjustment to the trial and, when it commits that trial, hands the
adjustment's ``state`` to :meth:`Constraint.commit`, the one writer of the constraint's
run-time arrays. The default does nothing.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any

import attrs

from hedgehog.step import NO_ADJUSTMENT, Adjustment

if TYPE_CHECKING:
    from hedgehog.geometry.narrowphase import Crossings
    from hedgehog.geometry.polygon import FrozenGeometry
    from hedgehog.simulation import Simulation
    from hedgehog.step import SpikeUpdate
    from hedgehog.topology import Topology


@attrs.frozen(eq=False)
class ConstraintInput:
    """What a constraint sees of one trial (read-only)."""

    topology: Topology        #: the constant spike layout
    geometry: FrozenGeometry  #: frozen geometry of the trial (probe lengths, directions, ...)
    crossings: Crossings      #: binding crossing of every spike (distance d, partner, wall)
    spikes: SpikeUpdate       #: the laws' result: active mask, forces, new lengths and plastic strains


class Constraint(abc.ABC):
    """Interface of a per-particle constraint (e.g. area preservation, ``docs/isochoric.md``)."""

    @abc.abstractmethod
    def adjust(self, trial: ConstraintInput) -> Adjustment:
        """The correction of ``trial``; must leave satisfied particles unchanged and write nothing."""

    def bind(self, sim: Simulation) -> None:  # noqa: B027 - optional hook
        """Called once when the simulation is built (to read initial areas, say)."""

    def commit(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        """Take the run-time state of the committed trial's adjustment (``Adjustment.state``)."""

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

    def adjust(self, trial: ConstraintInput) -> Adjustment:
        return NO_ADJUSTMENT


__all__ = ["Constraint", "ConstraintInput", "NoConstraint"]
