"""What one evaluation computes and what one increment proposes: immutable results of the step's operations.

:class:`Evaluation` is the trial of docs/model.md §2 steps 1-4 at a
:class:`~hedgehog.state.Configuration`: crossings, the laws' new states, spike forces,
particle forces and moments, wall forces. Nothing in it is committed; the explicit step
commits the evaluation at the committed configuration, the quasi-static integrator
(docs/model.md §6) iterates evaluations and commits the converged one.
:class:`Increment` is an integrator's proposal: an evaluation plus the new placement of
particles and walls. :meth:`Simulation.commit <hedgehog.simulation.Simulation.commit>` writes it.
"""

from __future__ import annotations

from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

from hedgehog.friction import FrictionUpdate
from hedgehog.geometry.narrowphase import Crossings
from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.state import Configuration


@attrs.frozen(eq=False)
class Adjustment:
    """A constraint's correction of one evaluation (docs/model.md §2, between steps 3 and 4).

    Every field is optional: None leaves the laws' result as it is. ``state`` is the
    constraint's new run-time state, handed to :meth:`Constraint.commit` when (and only
    when) the evaluation is committed.
    """

    length: NDArray[np.float64] | None = None          #: (S,) new spike lengths (m)
    plastic_strain: NDArray[np.float64] | None = None  #: (S,) new plastic strains
    spike_force: NDArray[np.float64] | None = None     #: (S,) force added to each spike's axial force (N/m)
    force: NDArray[np.float64] | None = None           #: (N, 2) force added to each particle (N/m)
    moment: NDArray[np.float64] | None = None          #: (N,) moment added to each particle (N)
    state: dict[str, Any] = attrs.field(factory=dict)  #: the constraint's new run-time state


#: The adjustment that changes nothing.
NO_ADJUSTMENT = Adjustment()


@attrs.frozen(eq=False)
class SpikeUpdate:
    """The spike laws' trial result (docs/model.md §2, step 3), before any constraint."""

    active: NDArray[np.bool_]              #: (S,) bool: indented (eps > eps_p) and evaluated by its law
    strain: NDArray[np.float64]            #: (S,) total strain eps where indented, else eps_p
    strain_increment: NDArray[np.float64]  #: (S,) eps minus the committed strain where loaded before, else 0
    force: NDArray[np.float64]             #: (S,) spike force A s (N/m), >= 0
    length: NDArray[np.float64]            #: (S,) new lengths: d where indented, l_free elsewhere (m)
    plastic_strain: NDArray[np.float64]    #: (S,) new plastic strains
    law_state: tuple[dict[str, NDArray[np.float64]], ...]  #: per law group, the new state other than eps_p
    plastic_work: float                    #: sum A L s d(eps_p) of this trial (J per unit depth), §3
    #: sum of the laws' stored energy over indented spikes (J per unit depth)
    elastic_energy: float


@attrs.frozen(eq=False)
class Forces:
    """Force assembly (docs/model.md §2, step 4): particle and wall forces, moments, recorded contacts."""

    #: (N, 2) net force on each particle (N/m), constraint and external included
    force: NDArray[np.float64]
    moment: NDArray[np.float64]         #: (N,) net moment on each particle (N)
    wall_force: NDArray[np.float64]     #: (W, 2) force the particles exert on each wall (N/m)
    partner: NDArray[np.int64]          #: (S,) particle bound by each loaded spike, or -1
    wall: NDArray[np.int64]             #: (S,) wall bound by each loaded spike, or -1
    contact_point: NDArray[np.float64]  #: (S, 2) crossing point X of each loaded spike (m), NaN elsewhere


@attrs.frozen(eq=False)
class Evaluation:
    """One trial of docs/model.md §2 steps 1-4 at ``configuration``, committing nothing."""

    configuration: Configuration
    geometry: FrozenGeometry            #: the frozen geometry of steps 1-2
    pairs: NDArray[np.int64]            #: (P, 2) candidate particle pairs of the broad phase
    wall_pairs: NDArray[np.int64]       #: (Q, 2) candidate (particle, wall) pairs
    crossings: Crossings                #: binding crossing of every spike
    spikes: SpikeUpdate                 #: the laws' trial result
    adjustment: Adjustment              #: the constraint's correction
    force: NDArray[np.float64]          #: (S,) final spike forces (N/m): the laws' plus the constraint's
    length: NDArray[np.float64]         #: (S,) final spike lengths (m)
    plastic_strain: NDArray[np.float64]  #: (S,) final plastic strains
    forces: Forces                      #: particle and wall forces (friction included)
    #: the trial friction state (docs/model.md §7), None without friction
    friction: FrictionUpdate | None = None

    # -- the names diagnostics read ----------------------------------------------------
    @property
    def active(self) -> NDArray[np.bool_]:
        """(S,) spike indented and evaluated by its law."""
        return self.spikes.active

    @property
    def strain(self) -> NDArray[np.float64]:
        """(S,) total strain where indented, else eps_p."""
        return self.spikes.strain

    @property
    def strain_increment(self) -> NDArray[np.float64]:
        """(S,) per-step strain increment of loaded contacts (docs/model.md §5)."""
        return self.spikes.strain_increment

    @property
    def particle_force(self) -> NDArray[np.float64]:
        """(N, 2) net force on each particle (N/m)."""
        return self.forces.force

    @property
    def moment(self) -> NDArray[np.float64]:
        """(N,) net moment on each particle (N)."""
        return self.forces.moment

    @property
    def wall_force(self) -> NDArray[np.float64]:
        """(W, 2) force the particles exert on each wall (N/m)."""
        return self.forces.wall_force


@attrs.frozen(eq=False)
class Increment:
    """An integrator's proposal for one step: what to commit (docs/model.md §2.5-2.6, §6)."""

    evaluation: Evaluation           #: the evaluation whose spike state and forces are committed
    center: NDArray[np.float64]      #: (N, 2) new centres (m)
    rotation: NDArray[np.float64]    #: (N,) new rotations (rad)
    wall_p0: NDArray[np.float64]     #: (W, 2) new wall start points (m)
    wall_p1: NDArray[np.float64]     #: (W, 2) new wall end points (m)
    dt: float                        #: time the increment advances (s)
    iterations: int = 0              #: equilibrium iterations used (0 for an explicit step)
    residual: float = float("nan")  #: final relative residual of the equilibrium iteration (NaN: explicit)
    cuts: int = 0                    #: how often the increment was halved before it converged
    #: halvings of the integrator's ``dt`` the next increment starts at, and how many increments in a
    #: row converged there without a cut (``QuasiStatic.grow_after``; 0 and 0 otherwise)
    level: int = 0
    streak: int = 0
    #: (S,) the edge lengths to commit (m) where the integrator mixes them with the committed ones
    #: (``OverdampedEuler.length_mixing``); None: the evaluation's
    length: NDArray[np.float64] | None = None


#: The former name of :class:`Evaluation` (what ``Simulation.last`` holds).
StepData = Evaluation
