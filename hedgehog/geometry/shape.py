"""The compiled frozen geometry, docs/model.md §1: directions, tips, probe lengths, enveloping radii.

The twin of :func:`hedgehog.geometry.polygon.frozen_geometry`: the same operations in the same
order, so the arrays are equal bit for bit; one pass over the spikes, particle by particle, in
parallel when threads are active. The rotations' cosines and sines are taken in the same pass
(numba's ``np.cos`` and ``np.sin`` call the C library's functions, as numpy's float64 loops
do: the same bits, checked in the tests); with walls, the same pass also runs the default
wall test of each particle (:func:`hedgehog.geometry.neighbours.touches_wall`), so the
particle-wall pairs need no pass of their own.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.compiled import pick, twins
from hedgehog.geometry.neighbours import touches_wall
from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.geometry.pool import Pool

#: The fused wall test records each particle's walls as the bits of one int64.
MAX_FUSED_WALLS = 63


@nb.njit(cache=True, inline="always")
def particle_geometry(p: int, center: np.ndarray, first: np.ndarray, cos_rotation: np.ndarray,
                      sin_rotation: np.ndarray, cos_angle: np.ndarray, sin_angle: np.ndarray,
                      ref_length: np.ndarray, plastic_strain: np.ndarray, length: np.ndarray,
                      direction: np.ndarray, tip: np.ndarray, probe: np.ndarray) -> float:
    """Directions, tips and probe lengths of particle ``p``'s spikes; returns its enveloping radius (m)."""
    cx = center[p, 0]
    cy = center[p, 1]
    c = cos_rotation[p]
    sn = sin_rotation[p]
    r = -np.inf
    for k in range(first[p], first[p + 1]):
        i = np.uint64(k)  # unsigned: no negative-index fix-up on every access
        ux = c * cos_angle[i] - sn * sin_angle[i]
        uy = sn * cos_angle[i] + c * sin_angle[i]
        direction[i, 0] = ux
        direction[i, 1] = uy
        ln = ref_length[i]
        free = ln * (1.0 - plastic_strain[i])
        pl = ln if ln >= free else free
        probe[i] = pl
        r = pl if pl > r else r
        tip[i, 0] = cx + length[i] * ux
        tip[i, 1] = cy + length[i] * uy
    return r


def _geometry_body(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, cos_angle: np.ndarray,
                   sin_angle: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                   length: np.ndarray, wall_p0: np.ndarray, wall_p1: np.ndarray, direction: np.ndarray,
                   tip: np.ndarray, probe: np.ndarray, radius: np.ndarray, cos_rotation: np.ndarray,
                   sin_rotation: np.ndarray, wall_bits: np.ndarray) -> None:
    """Every particle's geometry; with walls, bit ``w`` of ``wall_bits[p]`` set: ``p`` touches wall ``w``."""
    n_walls = wall_p0.shape[0]
    for p in nb.prange(first.shape[0] - 1):
        phi = rotation[p]
        c = np.cos(phi)
        sn = np.sin(phi)
        cos_rotation[p] = c
        sin_rotation[p] = sn
        r = particle_geometry(p, center, first, cos_rotation, sin_rotation, cos_angle, sin_angle, ref_length,
                              plastic_strain, length, direction, tip, probe)
        radius[p] = r
        if n_walls:
            bits = np.int64(0)
            for w in range(n_walls):
                if touches_wall(center, radius, wall_p0, wall_p1, p, w):
                    bits |= np.int64(1) << np.int64(w)
            wall_bits[p] = bits


geometry_into = twins(_geometry_body)
geometry_serial = geometry_into[0]


@nb.njit(cache=True)
def wall_rows(wall_bits: np.ndarray, n_walls: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, first, walls)`` from :func:`_geometry_body`'s bits: the ``(particle, wall)`` rows in order
    (what :func:`hedgehog.geometry.neighbours.wall_pairs` returns) and the same as per-particle lists.

    Serial: one int64 a particle, most of them zero.
    """
    n = wall_bits.shape[0]
    first = np.empty(n + 1, dtype=np.int64)
    first[0] = 0
    k = 0
    for p in range(n):
        b = wall_bits[p]
        while b:
            b &= b - np.int64(1)
            k += 1
        first[p + 1] = k
    rows = np.empty((k, 2), dtype=np.int64)
    walls = np.empty(k, dtype=np.int64)
    k = 0
    for p in range(n):
        b = wall_bits[p]
        if b:
            for w in range(n_walls):
                if (b >> np.int64(w)) & np.int64(1):
                    rows[k, 0] = p
                    rows[k, 1] = w
                    walls[k] = w
                    k += 1
    return rows, first, walls


def compiled_geometry(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                      angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                      ref_length: np.ndarray, plastic_strain: np.ndarray,
                      length: np.ndarray,
                      angle_trig: np.ndarray | tuple[np.ndarray, np.ndarray] | None = None,
                      pool: Pool | None = None) -> FrozenGeometry:
    """:func:`~hedgehog.geometry.polygon.frozen_geometry` in one compiled pass over the spikes.

    ``pool`` provides the (S,)-sized outputs (plain arrays without one).
    """
    return geometry_and_walls(center, rotation, first, owner, angle, sector_key, next_spike, ref_length,
                              plastic_strain, length, angle_trig, pool, None, None)[0]


_NO_WALLS = np.empty((0, 2))


def geometry_and_walls(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                       angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                       ref_length: np.ndarray, plastic_strain: np.ndarray, length: np.ndarray,
                       angle_trig: np.ndarray | tuple[np.ndarray, np.ndarray] | None,
                       pool: Pool | None, wall_p0: np.ndarray | None, wall_p1: np.ndarray | None
                       ) -> tuple[FrozenGeometry, tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
    """:func:`compiled_geometry` and, given the walls' end points (at most :data:`MAX_FUSED_WALLS`
    walls), the default wall test in the same pass: ``(geometry, (rows, first, walls))`` with the
    ``(particle, wall)`` rows of :func:`hedgehog.geometry.neighbours.wall_pairs` and the same as
    per-particle lists (:func:`hedgehog.geometry.neighbours.wall_lists`); else ``(geometry, None)``.
    """
    ca, sa = angle_trig if angle_trig is not None else (np.cos(angle), np.sin(angle))
    s = len(angle)
    n = len(first) - 1
    take = pool.take if pool is not None else np.empty
    direction, tip, probe = take((s, 2)), take((s, 2)), take(s)
    radius = np.empty(n)
    cr, sr = np.empty(n), np.empty(n)
    fused = wall_p0 is not None and 0 < len(wall_p0) <= MAX_FUSED_WALLS
    p0 = np.ascontiguousarray(wall_p0, dtype=np.float64) if fused else _NO_WALLS
    p1 = np.ascontiguousarray(wall_p1, dtype=np.float64) if fused else _NO_WALLS
    bits = np.empty(n if fused else 0, dtype=np.int64)
    pick(geometry_into, s)(center, rotation, first, ca, sa, ref_length, plastic_strain, length, p0, p1,
                           direction, tip, probe, radius, cr, sr, bits)
    g = FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                       sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                       next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
    if not fused:
        return g, None
    return g, wall_rows(bits, len(p0))
