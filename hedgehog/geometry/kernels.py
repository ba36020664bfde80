"""Compiled (numba) kernels of the hot path: the force assembly here, the rest in their own modules.

Every kernel repeats the floating-point arithmetic of the numpy reference it replaces (no
``fastmath``), so results agree bit for bit, except where a kernel's docstring names a
different but fixed summation order. Kernels are compiled on first use and cached on disk
(``cache=True``); see ``docs/performance.md`` for the cost.
The frozen geometry is :mod:`hedgehog.geometry.shape`, the narrow phase
:mod:`hedgehog.geometry.crossing`, the pair lists and exact pair tests
:mod:`hedgehog.geometry.neighbours`, the spike bookkeeping :mod:`hedgehog.laws.kernels`;
their names are re-exported here.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.compiled import pick, twins
from hedgehog.geometry.crossing import compiled_crossings
from hedgehog.geometry.fused import detect_all_pairs
from hedgehog.geometry.narrowphase import PartnerLists
from hedgehog.geometry.neighbours import all_pairs, wall_pairs
from hedgehog.geometry.shape import compiled_geometry
from hedgehog.laws.kernels import finish_spikes, masked_energy, merge_law_result, spike_strains

__all__ = ["all_pairs", "assemble", "assemble_gather", "compiled_crossings", "compiled_geometry",
           "detect_all_pairs", "finish_spikes", "masked_energy", "merge_law_result", "spike_strains",
           "wall_pairs"]


@nb.njit(cache=True)
def assemble(owner: np.ndarray, first: np.ndarray, direction: np.ndarray, f: np.ndarray,
             partner: np.ndarray, wall: np.ndarray, point: np.ndarray, center: np.ndarray,
             extra_force: np.ndarray, extra_moment: np.ndarray, n_walls: int, contact: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Particle forces and moments, wall forces and the recorded contacts (docs/model.md §2.4).

    Sums run in spike order, as numpy's ``bincount`` does, so the result equals the numpy path.
    """
    n = first.shape[0] - 1
    s = f.shape[0]
    force = np.empty((n, 2))
    moment = np.empty(n)
    wall_force = np.empty((n_walls, 2))
    s_partner = np.empty(s, dtype=np.int64)
    s_wall = np.empty(s, dtype=np.int64)
    _assemble_into(owner, first, direction, f, partner, wall, point, center, extra_force, extra_moment,
                   contact, force, moment, wall_force, s_partner, s_wall)
    return force, moment, wall_force, s_partner, s_wall


@nb.njit(cache=True)
def _assemble_into(owner: np.ndarray, first: np.ndarray, direction: np.ndarray, f: np.ndarray,
                   partner: np.ndarray, wall: np.ndarray, point: np.ndarray, center: np.ndarray,
                   extra_force: np.ndarray, extra_moment: np.ndarray, contact: np.ndarray,
                   force: np.ndarray, moment: np.ndarray, wall_force: np.ndarray, s_partner: np.ndarray,
                   s_wall: np.ndarray) -> None:
    """:func:`assemble` writing every result into the given arrays."""
    n = first.shape[0] - 1
    own = np.zeros((n, 2))
    recv = np.zeros((n, 2))
    moment[:] = 0.0
    wall_force[:] = 0.0
    s_partner[:] = -1
    s_wall[:] = -1
    for i in range(f.shape[0]):
        contact[i, 0] = np.nan
        contact[i, 1] = np.nan
        if f[i] == 0.0:
            continue
        fx = f[i] * direction[i, 0]
        fy = f[i] * direction[i, 1]
        o = owner[i]
        own[o, 0] += fx
        own[o, 1] += fy
        if f[i] > 0.0:
            contact[i, 0] = point[i, 0]
            contact[i, 1] = point[i, 1]
            b = partner[i]
            if b >= 0:
                s_partner[i] = b
                recv[b, 0] += fx
                recv[b, 1] += fy
                ax = point[i, 0] - center[b, 0]
                ay = point[i, 1] - center[b, 1]
                moment[b] += ax * fy - ay * fx
            w = wall[i]
            if w >= 0:
                s_wall[i] = w
                wall_force[w, 0] += fx
                wall_force[w, 1] += fy
    for p in range(n):
        force[p, 0] = -own[p, 0] + recv[p, 0] + extra_force[p, 0]
        force[p, 1] = -own[p, 1] + recv[p, 1] + extra_force[p, 1]
        moment[p] = moment[p] + extra_moment[p]


def _own_body(first: np.ndarray, direction: np.ndarray, f: np.ndarray, partner: np.ndarray, wall: np.ndarray,
              distance: np.ndarray, center: np.ndarray, lfirst: np.ndarray, slot: np.ndarray,
              contact: np.ndarray, s_partner: np.ndarray, s_wall: np.ndarray, own: np.ndarray,
              slot_sum: np.ndarray, on_wall: np.ndarray) -> None:
    """Pass 1 of :func:`assemble_gather`, particle ``a`` by particle: what ``a``'s spikes do.

    ``own[a]``: the sum of ``f u`` over ``a``'s spikes in spike order; ``slot_sum[k]``: the force
    and the moment about the partner's centre that ``a``'s spikes bound to the partner of list
    slot ``k`` put on it, summed in spike order; the recorded contacts (the crossing points
    ``c_a + d u``, the reference's arithmetic); whether ``a`` touches a wall.
    """
    for a in nb.prange(first.shape[0] - 1):
        for kk in range(lfirst[a], lfirst[a + 1]):
            q = np.uint64(kk)
            slot_sum[q, 0] = 0.0
            slot_sum[q, 1] = 0.0
            slot_sum[q, 2] = 0.0
        cax = center[a, 0]
        cay = center[a, 1]
        ox = 0.0
        oy = 0.0
        touches = False
        for k in range(first[a], first[a + 1]):
            i = np.uint64(k)
            fi = f[i]
            contact[i, 0] = np.nan
            contact[i, 1] = np.nan
            s_partner[i] = -1
            s_wall[i] = -1
            if fi == 0.0:  # most spikes: their data is not even read
                continue
            fx = fi * direction[i, 0]
            fy = fi * direction[i, 1]
            ox += fx
            oy += fy
            if not fi > 0.0:
                continue
            d = distance[i]
            px = cax + d * direction[i, 0]
            py = cay + d * direction[i, 1]
            contact[i, 0] = px
            contact[i, 1] = py
            b = partner[i]
            w = wall[i]
            if w >= 0:
                s_wall[i] = w
                touches = True
            if b >= 0:
                s_partner[i] = b
                q = np.uint64(slot[i])
                ub = np.uint64(b)
                slot_sum[q, 0] += fx
                slot_sum[q, 1] += fy
                slot_sum[q, 2] += (px - center[ub, 0]) * fy - (py - center[ub, 1]) * fx
        own[a, 0] = ox
        own[a, 1] = oy
        on_wall[a] = touches


def _receive_body(lfirst: np.ndarray, mirror: np.ndarray, own: np.ndarray, slot_sum: np.ndarray,
                  extra_force: np.ndarray, extra_moment: np.ndarray, force: np.ndarray, moment: np.ndarray
                  ) -> None:
    """Pass 2 of :func:`assemble_gather`, particle ``b`` by particle: ``-own + received + extra``.

    The received forces and moments are the slot sums of ``b``'s partners, the partners ascending.
    """
    for b in nb.prange(lfirst.shape[0] - 1):
        rx = 0.0
        ry = 0.0
        m = 0.0
        for kk in range(lfirst[b], lfirst[b + 1]):
            j = np.uint64(mirror[np.uint64(kk)])
            rx += slot_sum[j, 0]
            ry += slot_sum[j, 1]
            m += slot_sum[j, 2]
        force[b, 0] = -own[b, 0] + rx + extra_force[b, 0]
        force[b, 1] = -own[b, 1] + ry + extra_force[b, 1]
        moment[b] = m + extra_moment[b]


_own = twins(_own_body)
_receive = twins(_receive_body)


@nb.njit(cache=True)
def _wall_sums(first: np.ndarray, direction: np.ndarray, f: np.ndarray, wall: np.ndarray, on_wall: np.ndarray,
               wall_force: np.ndarray) -> None:
    """Forces on the walls, in spike order over the particles that touch one (serial: few particles)."""
    wall_force[:] = 0.0
    for p in range(first.shape[0] - 1):
        if not on_wall[p]:
            continue
        for k in range(first[p], first[p + 1]):
            w = wall[k]
            if w >= 0 and f[k] > 0.0:
                wall_force[w, 0] += f[k] * direction[k, 0]
                wall_force[w, 1] += f[k] * direction[k, 1]


def assemble_gather(first: np.ndarray, direction: np.ndarray, f: np.ndarray, partner: np.ndarray,
                    wall: np.ndarray, distance: np.ndarray, center: np.ndarray, extra_force: np.ndarray,
                    extra_moment: np.ndarray, n_walls: int, lists: PartnerLists,
                    contact: np.ndarray, s_partner: np.ndarray, s_wall: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`assemble` in two passes over the particles (parallel with threads), gathering, no scatter.

    Pass 1: each particle sums its own spikes' forces, and, per partner in its list, the force
    and moment its spikes bound to that partner put on it (spike order). Pass 2: each particle
    adds up what its partners' passes left for it, the partners ascending. The sums therefore
    group each partner's spikes before adding them: the result can differ from :func:`assemble`'s
    spike-order scatter in the last bits (where a particle receives two or more spikes from one
    partner), but it is fixed, whatever the threads. The crossing points come from ``distance``
    (m) and the directions, as the narrow phase's reference computes them. Wall forces: spike
    order, serially over the particles that touch a wall. ``contact`` (S, 2), ``s_partner`` and
    ``s_wall`` (S,) are filled; returns the particle forces (N, 2), moments (N,) and wall
    forces (W, 2).
    """
    n = len(first) - 1
    s = len(f)
    own = np.empty((n, 2))
    slot_sum = np.empty((len(lists.partner), 3))
    on_wall = np.empty(n, dtype=np.bool_)
    pick(_own, s)(first, direction, f, partner, wall, distance, center, lists.first, lists.slot, contact,
                  s_partner, s_wall, own, slot_sum, on_wall)
    force = np.empty((n, 2))
    moment = np.empty(n)
    pick(_receive, s)(lists.first, lists.mirror, own, slot_sum, extra_force, extra_moment, force, moment)
    wall_force = np.empty((n_walls, 2))
    _wall_sums(first, direction, f, wall, on_wall, wall_force)
    return force, moment, wall_force
