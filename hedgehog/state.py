"""The committed state of a simulation as structure-of-arrays, and the configuration a trial is evaluated at.

Ownership (``docs/architecture.md``): the :class:`~hedgehog.simulation.Simulation` owns one
:class:`State`; :meth:`Simulation.commit <hedgehog.simulation.Simulation.commit>` is the one
place that writes it (and :mod:`hedgehog.io.checkpoint` on restore). The constant spike
layout is the frozen :class:`~hedgehog.topology.Topology`, reachable read-only through the
state's properties.
"""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import NDArray

from hedgehog.topology import Topology


@attrs.frozen(eq=False)
class Configuration:
    """Where a trial is evaluated (docs/model.md §2 and §6): particle placement, spike lengths and walls.

    The spike lengths are those that form the edges (the previous step's or iterate's);
    the walls are segments ``wall_p0``-``wall_p1``.
    """

    center: NDArray[np.float64]    #: (N, 2) centres c_p (m)
    rotation: NDArray[np.float64]  #: (N,) rotations phi_p (rad)
    length: NDArray[np.float64]    #: (S,) current spike lengths l_i (m)
    wall_p0: NDArray[np.float64]   #: (W, 2) wall start points (m)
    wall_p1: NDArray[np.float64]   #: (W, 2) wall end points (m)


@attrs.define(eq=False)
class State:
    """Everything a step changes; spikes are stored particle by particle (CSR offsets ``first``)."""

    topology: Topology                   #: the constant spike layout (read-only)
    center: NDArray[np.float64]          #: (N, 2) centres c_p (m)
    rotation: NDArray[np.float64]        #: (N,) rotations phi_p (rad)
    length: NDArray[np.float64]          #: (S,) current lengths l_i (m)
    plastic_strain: NDArray[np.float64]  #: (S,) plastic strain eps_p_i (compression positive): the one copy
    law_state: tuple[dict[str, NDArray[np.float64]], ...]  #: per law group, the law's state other than eps_p
    force: NDArray[np.float64]           #: (S,) spike force f_i >= 0 of the last step (N/m)
    partner: NDArray[np.int64]           #: (S,) particle whose edge binds spike i in the last step, or -1
    wall: NDArray[np.int64]              #: (S,) wall that binds spike i in the last step, or -1
    contact_point: NDArray[np.float64]   #: (S, 2) crossing point X of the last step (m), NaN where none
    strain: NDArray[np.float64]          #: (S,) total strain eps of the last step where indented, else eps_p
    xi: NDArray[np.float64]              #: (S,) tangential elastic displacement of each bound spike (m), §7
    #: (N, 2) centres of the last committed evaluation (m): friction's dS origin
    ref_center: NDArray[np.float64]
    ref_rotation: NDArray[np.float64]    #: (N,) rotations of the last committed evaluation (rad)
    ref_wall_p0: NDArray[np.float64]     #: (W, 2) wall start points of the last committed evaluation (m)
    time: float = 0.0                    #: simulated time (s)
    timestep: int = 0                    #: number of steps done
    plastic_work: float = 0.0            #: dissipated plastic work sum A L s d(eps_p) (J per unit depth), §3
    elastic_energy: float = 0.0  #: stored elastic energy of the last step's contacts (J per unit depth), §3
    friction_work: float = 0.0           #: dissipated friction work sum mu N |slip| (J per unit depth), §7
    #: halvings of ``dt`` the next quasi-static increment starts at, and the increments in a row that
    #: converged there without a cut (``QuasiStatic.grow_after``, docs/quasistatic.md)
    increment_level: int = 0
    increment_streak: int = 0

    # -- the constant layout, read-only ------------------------------------------------
    @property
    def first(self) -> NDArray[np.int64]:
        return self.topology.first

    @property
    def owner(self) -> NDArray[np.int64]:
        return self.topology.owner

    @property
    def angle(self) -> NDArray[np.float64]:
        return self.topology.angle

    @property
    def ref_length(self) -> NDArray[np.float64]:
        return self.topology.ref_length

    @property
    def cross_section(self) -> NDArray[np.float64]:
        return self.topology.cross_section

    @property
    def next_spike(self) -> NDArray[np.int64]:
        return self.topology.next_spike

    @property
    def sector_key(self) -> NDArray[np.float64]:
        return self.topology.sector_key

    # -- derived -----------------------------------------------------------------------
    @property
    def n_particles(self) -> int:
        return len(self.rotation)

    @property
    def n_spikes(self) -> int:
        return self.topology.n_spikes

    @property
    def free_length(self) -> NDArray[np.float64]:
        """Stress-free lengths ``L (1 - eps_p)`` (m), docs/model.md §1."""
        return self.topology.ref_length * (1.0 - self.plastic_strain)

    @property
    def direction(self) -> NDArray[np.float64]:
        """(S, 2) unit spike directions ``u_i``."""
        theta = self.rotation[self.owner] + self.angle
        return np.stack([np.cos(theta), np.sin(theta)], axis=1)

    @property
    def tips(self) -> NDArray[np.float64]:
        """(S, 2) current tips ``T_i = c_p + l_i u_i`` (m): the polygon vertices."""
        return self.center[self.owner] + self.length[:, None] * self.direction
