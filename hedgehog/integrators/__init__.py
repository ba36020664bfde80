"""Integrators: how one step turns evaluations into motion (docs/model.md §2.5-2.6 and §6).

The interface
-------------
An :class:`Integrator` owns the time step ``dt`` (s). Given a :class:`Problem` (the
committed configuration, the boundary, and ``evaluate``, the trial of docs/model.md §2
steps 1-4 that commits nothing) it returns an :class:`~hedgehog.step.Increment`: the
evaluation to commit and the new positions of particles and walls. It writes nothing;
the simulation commits the increment.

- An :class:`ExplicitIntegrator` evaluates once, at the committed configuration (the
  frozen step), moves the particles by :meth:`ExplicitIntegrator.advance` and the walls by
  their prescribed motion: "evaluate, move, commit".
- A quasi-static integrator (docs/model.md §6) moves the walls first, iterates evaluations
  to equilibrium and returns the converged one; while it iterates it may tell the problem's
  ``observers`` how far it is (:class:`IncrementProgress`), for a progress display.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import TYPE_CHECKING

import attrs
import numpy as np

from hedgehog.step import Evaluation, Increment

if TYPE_CHECKING:
    from hedgehog.boundary import Boundary
    from hedgehog.state import Configuration, State
    from hedgehog.topology import Topology


@attrs.frozen
class IncrementProgress:
    """Where an iterative load increment stands while it iterates: for a progress display.

    An increment near jamming can take 10^5 evaluations (minutes); an integrator that iterates
    sends one of these to every observer of :attr:`Problem.observers` now and then.
    """

    step: int           #: the step being solved (the committed timestep + 1)
    dt: float           #: this attempt's increment (s): halved by each cut
    evaluations: int    #: evaluations of this attempt so far
    worst: float        #: the latest iterate's largest relative residual (units of ``f_ref``)
    tolerance: float    #: the residual at which the increment is converged (units of ``f_ref``)


@attrs.frozen(eq=False)
class Problem:
    """What an integrator may use of a simulation: read the committed state, evaluate trials.

    ``state`` and ``boundary`` are the simulation's own objects: read them, never write them.
    """

    topology: Topology
    state: State
    boundary: Boundary
    evaluate: Callable[[Configuration, float], Evaluation]  #: §2 steps 1-4 at a configuration over dt (s)
    external_force: np.ndarray | None               #: (N, 2) constant body force (N/m), or None
    reference_force: np.ndarray                      #: (N,) f_ref = sigma_y A of each particle's spikes (N/m)
    spike_stiffness: np.ndarray                      #: (S,) E A / L of every spike (N/m per m)
    length_tolerance: np.ndarray                     #: (S,) (sigma_y / E) L (m): sigma_y A of force in length
    tangent: Callable[[Evaluation, float], np.ndarray]  #: (S,) ds/deps (Pa) of every spike's trial law
    #: the spikes' trial energy ``sum A L psi`` (J/m) at an evaluation over dt (s); None if a law has none
    trial_energy: Callable[[Evaluation, float], float | None] | None = None
    #: called with an :class:`IncrementProgress` while an iterative increment runs (display only:
    #: an observer must not touch the simulation)
    observers: list[Callable[[IncrementProgress], None]] = attrs.field(factory=list)

    @property
    def configuration(self) -> Configuration:
        """The committed configuration: centres, rotations, spike lengths, wall positions."""
        from hedgehog.state import Configuration

        s, b = self.state, self.boundary
        return Configuration(center=s.center, rotation=s.rotation, length=s.length, wall_p0=b.p0,
                             wall_p1=b.p1)


class Integrator(abc.ABC):
    """Interface of a time (or load-increment) integrator."""

    dt: float

    @abc.abstractmethod
    def increment(self, problem: Problem) -> Increment:
        """One step of ``dt``: the evaluation to commit and the new particle and wall positions."""


class ExplicitIntegrator(Integrator):
    """An integrator of the frozen step: one evaluation at the committed configuration per step."""

    #: ``alpha``: the step commits the edge lengths ``l + alpha (l_new - l)`` (1: the evaluation's)
    length_mixing: float = 1.0

    def increment(self, problem: Problem) -> Increment:
        cfg = problem.configuration
        ev = problem.evaluate(cfg, self.dt)
        center, rotation = self.advance(cfg.center, cfg.rotation, ev.particle_force, ev.moment,
                                        problem.boundary)
        p0, p1 = problem.boundary.moved(cfg.wall_p0, cfg.wall_p1, self.dt)
        alpha = self.length_mixing
        length = None if alpha == 1.0 else cfg.length + alpha * (ev.length - cfg.length)
        return Increment(evaluation=ev, center=center, rotation=rotation, wall_p0=p0, wall_p1=p1, dt=self.dt,
                         length=length)

    @abc.abstractmethod
    def advance(self, center: np.ndarray, rotation: np.ndarray, force: np.ndarray,
                moment: np.ndarray, walls: Boundary) -> tuple[np.ndarray, np.ndarray]:
        """New centres (N, 2) and rotations (N,) after one step of ``dt``; pure (new arrays).

        ``walls`` is the boundary at the start of the step (for a background flow).
        """


from hedgehog.integrators.euler import OverdampedEuler  # noqa: E402

__all__ = ["ExplicitIntegrator", "IncrementProgress", "Integrator", "OverdampedEuler", "Problem"]
