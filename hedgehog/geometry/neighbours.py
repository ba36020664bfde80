"""Candidate pairs as per-particle lists, and the compiled exact pair tests (docs/model.md §2 step 1).

The narrow phase runs particle by particle (each particle owns its spikes' results), so it
reads the broad phase's pairs as compressed lists: for particle ``a``, ``nbr[first[a]:first[a+1]]``
are its partners in ascending order, each pair listed under both of its particles. The same
for the walls a particle's enveloping circle touches.

:func:`all_pairs` and :func:`wall_pairs` are the compiled twins of
:meth:`NSquared.particle_pairs <hedgehog.broadphase.NSquared.particle_pairs>` and the default
:meth:`BroadPhase.wall_pairs <hedgehog.broadphase.BroadPhase.wall_pairs>`: the same rows in the
same order.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.compiled import pick, twins


@nb.njit(cache=True)
def _sorted_rows(pairs: np.ndarray) -> bool:
    """Whether the rows are strictly ascending, lexicographically."""
    for k in range(1, pairs.shape[0]):
        p, q, p0, q0 = pairs[k, 0], pairs[k, 1], pairs[k - 1, 0], pairs[k - 1, 1]
        if p < p0 or (p == p0 and q <= q0):
            return False
    return True


@nb.njit(cache=True)
def _lists_into(pairs: np.ndarray, n: int, both: bool, first: np.ndarray, out: np.ndarray,
                mirror: np.ndarray) -> None:
    """Lists of sorted ``pairs`` rows ``(p, q)``: ``q`` under ``p``, and ``p`` under ``q`` if ``both``.

    Filled in row order, so each list is ascending; ``mirror`` (if ``both``) pairs the two slots
    of each row.
    """
    first[:] = 0
    for k in range(pairs.shape[0]):
        first[pairs[k, 0] + 1] += 1
        if both:
            first[pairs[k, 1] + 1] += 1
    for p in range(n):
        first[p + 1] += first[p]
    fill = first[:-1].copy()
    for k in range(pairs.shape[0]):
        p = pairs[k, 0]
        q = pairs[k, 1]
        sp = fill[p]
        out[sp] = q
        fill[p] += 1
        if both:
            sq = fill[q]
            out[sq] = p
            fill[q] += 1
            mirror[sp] = sq
            mirror[sq] = sp


def _sorted(rows: np.ndarray) -> np.ndarray:
    if _sorted_rows(rows):
        return rows
    rows = np.unique(rows, axis=0)
    return np.ascontiguousarray(rows, dtype=np.int64)


def neighbour_lists(pairs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(first, nbr, mirror)``: every particle's partners in ``pairs`` (rows ``p, q``, both ways), ascending.

    ``mirror[k]`` is the slot of the same pair in the other particle's list.
    """
    pairs = _sorted(pairs)
    first = np.empty(n + 1, dtype=np.int64)
    out = np.empty(2 * len(pairs), dtype=np.int64)
    mirror = np.empty(2 * len(pairs), dtype=np.int64)
    _lists_into(pairs, n, True, first, out, mirror)
    return first, out, mirror


def wall_lists(wall_pairs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(first, walls)``: each particle's walls in ``wall_pairs`` (rows ``particle, wall``), ascending."""
    wall_pairs = _sorted(wall_pairs)
    first = np.empty(n + 1, dtype=np.int64)
    out = np.empty(len(wall_pairs), dtype=np.int64)
    _lists_into(wall_pairs, n, False, first, out, out[:0])
    return first, out


@nb.njit(cache=True, inline="always")
def _circles_touch(center: np.ndarray, radius: np.ndarray, i: int, j: int) -> bool:
    """``|c_i - c_j| <= R_i + R_j`` in NSquared's arithmetic (squared distances)."""
    dx = center[i, 0] - center[j, 0]
    dy = center[i, 1] - center[j, 1]
    r = radius[i] + radius[j]
    return dx * dx + dy * dy <= r * r


@nb.njit(cache=True)
def all_pairs_into(center: np.ndarray, radius: np.ndarray, out: np.ndarray) -> int:
    """:func:`all_pairs` written into ``out`` (at least ``n (n - 1) / 2`` rows); returns the row count."""
    n = center.shape[0]
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            if _circles_touch(center, radius, i, j):
                out[k, 0] = i
                out[k, 1] = j
                k += 1
    return k


@nb.njit(cache=True)
def all_pairs(center: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Every pair ``p < q`` with ``|c_p - c_q|^2 <= (R_p + R_q)^2``, rows sorted: NSquared's array."""
    n = center.shape[0]
    count = 0
    for i in range(n):
        for j in range(i + 1, n):
            if _circles_touch(center, radius, i, j):
                count += 1
    out = np.empty((count, 2), dtype=np.int64)
    all_pairs_into(center, radius, out)
    return out


@nb.njit(cache=True, inline="always")
def touches_wall(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray, p: int,
                  w: int) -> bool:
    """Whether particle ``p``'s enveloping circle touches wall ``w`` (the default wall test)."""
    sx = p1[w, 0] - p0[w, 0]
    sy = p1[w, 1] - p0[w, 1]
    rx = center[p, 0] - p0[w, 0]
    ry = center[p, 1] - p0[w, 1]
    l2 = sx * sx + sy * sy
    t = (rx * sx + ry * sy) / l2 if l2 > 0 else 0.0
    t = min(max(t, 0.0), 1.0)
    qx = center[p, 0] - (p0[w, 0] + t * sx)
    qy = center[p, 1] - (p0[w, 1] + t * sy)
    return np.sqrt(qx * qx + qy * qy) <= radius[p]


def _wall_count_body(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                     count: np.ndarray) -> int:
    """``count[p + 1]``: walls particle ``p`` touches, then the running sum; returns the total."""
    n = center.shape[0]
    for p in nb.prange(n):
        c = 0
        for w in range(p0.shape[0]):
            c += touches_wall(center, radius, p0, p1, p, w)
        count[p + 1] = c
    count[0] = 0
    for p in range(n):
        count[p + 1] += count[p]
    return int(count[n])


def _wall_fill_body(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                    count: np.ndarray, out: np.ndarray) -> None:
    for p in nb.prange(center.shape[0]):
        k = count[p]
        if count[p + 1] > k:
            for w in range(p0.shape[0]):
                if touches_wall(center, radius, p0, p1, p, w):
                    out[k, 0] = p
                    out[k, 1] = w
                    k += 1


_wall_count = twins(_wall_count_body)
_wall_fill = twins(_wall_fill_body)
wall_count_serial = _wall_count[0]
wall_fill_serial = _wall_fill[0]


def wall_pairs(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """``(particle, wall)`` rows whose enveloping circle touches the wall: ``BroadPhase.wall_pairs``."""
    n = len(center)
    work = n * max(1, len(p0))
    count = np.empty(n + 1, dtype=np.int64)
    out = np.empty((pick(_wall_count, work)(center, radius, p0, p1, count), 2), dtype=np.int64)
    pick(_wall_fill, work)(center, radius, p0, p1, count, out)
    return out
