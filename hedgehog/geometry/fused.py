"""Small systems: the whole compiled detection (geometry, all pairs, wall pairs, crossings) in one call.

What dominates a system of a few dozen particles is the cost of each call, not arithmetic;
one compiled call runs :mod:`~hedgehog.geometry.shape`, :func:`~hedgehog.geometry.neighbours.all_pairs`,
the default wall test and :mod:`~hedgehog.geometry.crossing` in turn, serially, and returns
the same arrays as those calls one by one.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.geometry import crossing, neighbours, shape
from hedgehog.geometry.narrowphase import Crossings, PartnerLists
from hedgehog.geometry.polygon import FrozenGeometry


@nb.njit(cache=True)
def _detect(center: np.ndarray, rotation: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray,
            first: np.ndarray, cos_angle: np.ndarray, sin_angle: np.ndarray, ref_length: np.ndarray,
            plastic_strain: np.ndarray,
            length: np.ndarray, wall_p0: np.ndarray, wall_p1: np.ndarray, pa: np.ndarray, sector: bool,
            max_spikes: int, direction: np.ndarray, tip: np.ndarray, dist: np.ndarray,
            ints: np.ndarray) -> tuple:
    n = first.shape[0] - 1
    s = ref_length.shape[0]
    probe = np.empty(s)
    radius = np.empty(n)
    shape.geometry_serial(center, rotation, first, cos_angle, sin_angle, ref_length, plastic_strain, length,
                          np.empty((0, 2)), np.empty((0, 2)), direction, tip, probe, radius, cos_rotation,
                          sin_rotation, np.empty(0, dtype=np.int64))
    pairs = neighbours.all_pairs(center, radius)
    count = np.empty(n + 1, dtype=np.int64)
    n_walls = neighbours.wall_count_serial(center, radius, wall_p0, wall_p1, count)
    walls = np.empty((n_walls, 2), dtype=np.int64)
    neighbours.wall_fill_serial(center, radius, wall_p0, wall_p1, count, walls)
    nfirst = np.empty(n + 1, dtype=np.int64)
    nbr = np.empty(2 * pairs.shape[0], dtype=np.int64)
    mirror = np.empty(2 * pairs.shape[0], dtype=np.int64)
    neighbours._lists_into(pairs, n, True, nfirst, nbr, mirror)
    wfirst = np.empty(n + 1, dtype=np.int64)
    wl = np.empty(walls.shape[0], dtype=np.int64)
    neighbours._lists_into(walls, n, False, wfirst, wl, wl[:0])
    tests = np.empty(n, dtype=np.int64)
    ranges = np.empty((4, nbr.shape[0]), dtype=np.int32)
    crossing.lens_serial(center, cos_rotation, sin_rotation, radius, nfirst, nbr, first, pa, sector, ranges)
    crossing.crossings_serial(center, cos_rotation, sin_rotation, first, direction, probe, tip, radius,
                              nfirst, nbr, wfirst, wl, wall_p0, wall_p1, max_spikes, dist,
                              ints[0], ints[1], ints[2], tests, ints[3], ranges)
    return probe, radius, pairs, walls, tests.sum(), nfirst, nbr, mirror


def detect_all_pairs(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                     angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                     ref_length: np.ndarray, plastic_strain: np.ndarray, length: np.ndarray,
                     angle_trig: np.ndarray | tuple[np.ndarray, np.ndarray],
                     wall_p0: np.ndarray, wall_p1: np.ndarray,
                     sector: bool, pseudo_angles: np.ndarray, max_spikes: int
                     ) -> tuple[FrozenGeometry, np.ndarray, np.ndarray, Crossings]:
    """Steps 1-2 with the NSquared broad phase and the default wall test, in one compiled call."""
    s = len(angle)
    cr, sr = np.empty(len(first) - 1), np.empty(len(first) - 1)
    direction, tip = np.empty((s, 2)), np.empty((s, 2))
    dist = np.empty(s)
    ints = np.empty((4, s), dtype=np.int64)
    probe, radius, pairs, walls, n_tests, nfirst, nbr, mirror = _detect(
        center, rotation, cr, sr, first, angle_trig[0], angle_trig[1], ref_length, plastic_strain, length,
        crossing._rows(wall_p0, np.float64), crossing._rows(wall_p1, np.float64), pseudo_angles, bool(sector),
        int(max_spikes), direction, tip, dist, ints)
    g = FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                       sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                       next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
    return g, pairs, walls, Crossings(distance=dist, partner=ints[0], wall=ints[1], edge=ints[2], point=None,
                                      geometry=g,
                                      n_tests=int(n_tests),
                                      lists=PartnerLists(first=nfirst, partner=nbr, mirror=mirror,
                                                         slot=ints[3]))
