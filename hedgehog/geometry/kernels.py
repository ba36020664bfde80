"""Compiled (numba) kernels of the hot path: the force assembly here, the rest in their own modules.

Every kernel repeats, operation for operation, the floating-point arithmetic of the numpy
reference it replaces, so results agree bit for bit (no ``fastmath``). Kernels are compiled
on first use and cached on disk (``cache=True``); see ``docs/performance.md`` for the cost.
The frozen geometry is :mod:`hedgehog.geometry.shape`, the narrow phase
:mod:`hedgehog.geometry.crossing`, the pair lists and exact pair tests
:mod:`hedgehog.geometry.neighbours`, the spike bookkeeping :mod:`hedgehog.laws.kernels`;
their names are re-exported here.
"""

from __future__ import annotations

import sys
import threading

import numba as nb
import numpy as np

from hedgehog.geometry.crossing import compiled_crossings
from hedgehog.geometry.fused import detect_all_pairs
from hedgehog.geometry.neighbours import all_pairs, wall_pairs
from hedgehog.geometry.shape import compiled_geometry
from hedgehog.laws.kernels import finish_spikes, masked_energy, merge_law_result, spike_strains

__all__ = ["all_pairs", "assemble", "buffer", "compiled_crossings", "compiled_geometry", "detect_all_pairs",
           "finish_spikes", "masked_energy", "merge_law_result", "spike_strains", "wall_pairs"]

#: (S, 2) outputs at least this large come from the pool: the C allocator maps such blocks
#: afresh for every request (above its 32 MiB mmap limit) and each step would pay the page faults.
_POOL_MIN_BYTES = 32 * 2**20
_POOL_SIZE = 16
_pool: list[np.ndarray] = []
_pool_lock = threading.Lock()


def buffer(shape: tuple[int, int]) -> np.ndarray:
    """An uninitialised float64 array for a kernel to fill.

    Large arrays are taken from a small pool when no one else references them any more (the
    pool's own references only), so that a long run reuses the same memory; every other
    request is a plain ``np.empty``.
    """
    if shape[0] * shape[1] * 8 < _POOL_MIN_BYTES:
        return np.empty(shape)
    with _pool_lock:
        for a in _pool:
            if a.shape == shape and sys.getrefcount(a) <= 3:  # the pool, ``a`` and the call's argument
                return a
        a = np.empty(shape)
        _pool.append(a)
        if len(_pool) > _POOL_SIZE:
            _pool.pop(0)
        return a


@nb.njit(cache=True)
def assemble(owner: np.ndarray, first: np.ndarray, direction: np.ndarray, f: np.ndarray,
             partner: np.ndarray, wall: np.ndarray, point: np.ndarray, center: np.ndarray,
             extra_force: np.ndarray, extra_moment: np.ndarray, n_walls: int, contact: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Particle forces and moments, wall forces and the recorded contacts (MODEL.md section 2, step 4).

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
