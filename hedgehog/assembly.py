"""Force assembly, docs/model.md §2 step 4: particle forces and moments, wall forces, recorded contacts.

A spike ``i`` of ``a`` with force ``f > 0`` bound to partner ``b`` at ``X`` adds ``-f u_i``
to ``a`` (through its centre: no moment) and ``+f u_i`` at ``X`` to ``b``: force and moment
``(X - c_b) x (f u_i)`` (the paper's eq. (6) without its typo). Bound to a wall, ``+f u_i``
is the force on the wall. Newton's third law and the moment balance hold exactly.

Two implementations of one contract, chosen once at build time: :class:`NumpyAssembly`
(``bincount``, the reference) and :class:`CompiledAssembly` (one compiled pass in spike
order, the same sums bit for bit).
"""

from __future__ import annotations

import abc

import numpy as np

from hedgehog.geometry import kernels
from hedgehog.geometry.narrowphase import Crossings
from hedgehog.geometry.pool import Pool
from hedgehog.step import Forces
from hedgehog.topology import Topology


class Assembly(abc.ABC):
    """Interface of the force assembly; pure."""

    @abc.abstractmethod
    def assemble(self, topology: Topology, center: np.ndarray, direction: np.ndarray, f: np.ndarray,
                 crossings: Crossings, n_walls: int, extra_force: np.ndarray, extra_moment: np.ndarray,
                 external_force: np.ndarray | None) -> Forces:
        """Forces (N/m) and moments (N) from spike forces ``f`` (N/m) along ``direction`` at the crossings.

        ``extra_force`` (N, 2) and ``extra_moment`` (N,) are a constraint's additions, ``external_force``
        (N, 2) a body force; both are added to the contact forces.
        """


class NumpyAssembly(Assembly):
    """The vectorised reference."""

    def assemble(self, topology: Topology, center: np.ndarray, direction: np.ndarray, f: np.ndarray,
                 crossings: Crossings, n_walls: int, extra_force: np.ndarray, extra_moment: np.ndarray,
                 external_force: np.ndarray | None) -> Forces:
        cr = crossings
        owner = topology.owner
        n = topology.n_particles
        loaded = f > 0.0
        fvec = f[:, None] * direction
        force = np.empty((n, 2))
        force[:, 0] = -np.bincount(owner, weights=fvec[:, 0], minlength=n)
        force[:, 1] = -np.bincount(owner, weights=fvec[:, 1], minlength=n)
        on_p = loaded & (cr.partner >= 0)
        b = cr.partner[on_p]
        fb = fvec[on_p]
        force[:, 0] += np.bincount(b, weights=fb[:, 0], minlength=n)
        force[:, 1] += np.bincount(b, weights=fb[:, 1], minlength=n)
        arm = cr.point[on_p] - center[b]
        moment = np.bincount(b, weights=arm[:, 0] * fb[:, 1] - arm[:, 1] * fb[:, 0], minlength=n)
        on_w = loaded & (cr.wall >= 0)
        w = cr.wall[on_w]
        fw = fvec[on_w]
        wall_force = np.zeros((n_walls, 2))
        if len(w):
            wall_force[:, 0] = np.bincount(w, weights=fw[:, 0], minlength=n_walls)
            wall_force[:, 1] = np.bincount(w, weights=fw[:, 1], minlength=n_walls)
        force += extra_force
        moment = moment + extra_moment
        if external_force is not None:
            force += external_force
        return Forces(force=force, moment=moment, wall_force=wall_force,
                      partner=np.where(loaded, cr.partner, -1), wall=np.where(loaded, cr.wall, -1),
                      contact_point=np.where(loaded[:, None], cr.point, np.nan))


class CompiledAssembly(Assembly):
    """The compiled twin: :func:`~hedgehog.geometry.kernels.assemble_gather` particle by particle (parallel)
    over the crossings' neighbour lists, else the serial :func:`~hedgehog.geometry.kernels.assemble`.

    Owns the pool its (S,)-sized outputs come from.
    """

    def __init__(self) -> None:
        self.pool = Pool()

    def assemble(self, topology: Topology, center: np.ndarray, direction: np.ndarray, f: np.ndarray,
                 crossings: Crossings, n_walls: int, extra_force: np.ndarray, extra_moment: np.ndarray,
                 external_force: np.ndarray | None) -> Forces:
        cr = crossings
        s = len(f)
        contact = self.pool.take((s, 2))
        if cr.lists is not None:
            ints = self.pool.take((2, s), np.int64)
            partner, wall = ints[0], ints[1]
            force, moment, wall_force = kernels.assemble_gather(
                topology.first, direction, f, cr.partner, cr.wall, cr.distance, center, extra_force,
                extra_moment, n_walls, cr.lists, contact, partner, wall)
        else:
            force, moment, wall_force, partner, wall = kernels.assemble(
                topology.owner, topology.first, direction, f, cr.partner, cr.wall, cr.point, center,
                extra_force, extra_moment, n_walls, contact)
        if external_force is not None:
            force += external_force
        return Forces(force=force, moment=moment, wall_force=wall_force, partner=partner, wall=wall,
                      contact_point=contact)


def with_tangential(forces: Forces, topology: Topology, center: np.ndarray, crossings: Crossings,
                    tangential: np.ndarray) -> Forces:
    """``forces`` plus friction (docs/model.md §7.3): ``tangential`` (S, 2) = ``F_t t`` (N/m) of every spike.

    ``F_t t`` acts on the spike's owner ``a`` at the crossing point ``X`` (moment
    ``(X - c_a) x F_t t``), ``-F_t t`` on the partner at ``X`` or on the wall: equal, opposite, on
    one point. Sums in spike order (``bincount``), the same for both backends.
    """
    n, n_walls = topology.n_particles, len(forces.wall_force)
    k = np.flatnonzero(np.any(tangential != 0.0, axis=1))
    if not len(k):
        return forces
    ft = tangential[k]
    x = crossings.point[k]
    a = topology.owner[k]
    force = forces.force.copy()
    moment = forces.moment.copy()
    wall_force = forces.wall_force.copy()
    arm = x - center[a]
    for c in range(2):
        force[:, c] += np.bincount(a, weights=ft[:, c], minlength=n)
    moment += np.bincount(a, weights=arm[:, 0] * ft[:, 1] - arm[:, 1] * ft[:, 0], minlength=n)
    b = crossings.partner[k]
    on_b = b >= 0
    bb, fb = b[on_b], ft[on_b]
    arm_b = x[on_b] - center[bb]
    for c in range(2):
        force[:, c] -= np.bincount(bb, weights=fb[:, c], minlength=n)
    moment -= np.bincount(bb, weights=arm_b[:, 0] * fb[:, 1] - arm_b[:, 1] * fb[:, 0], minlength=n)
    w = crossings.wall[k][~on_b]
    fw = ft[~on_b]
    for c in range(2):
        wall_force[:, c] -= np.bincount(w, weights=fw[:, c], minlength=n_walls)
    return Forces(force=force, moment=moment, wall_force=wall_force, partner=forces.partner, wall=forces.wall,
                  contact_point=forces.contact_point)


def make_assembly(backend: str) -> Assembly:
    """The assembly of ``backend`` (``"numba"`` or ``"numpy"``)."""
    return CompiledAssembly() if backend == "numba" else NumpyAssembly()
