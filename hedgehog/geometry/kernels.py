"""Compiled (numba) kernels of the hot path: narrow phase, force assembly, small-N broad phase.

Every kernel repeats, operation for operation, the floating-point arithmetic of the numpy
reference it replaces (:mod:`hedgehog.geometry.narrowphase`, ``Simulation._assemble``,
:class:`~hedgehog.broadphase.NSquared`), so results agree bit for bit wherever the compiler
keeps IEEE semantics (no ``fastmath``), and to rounding otherwise. Kernels are compiled on
first use and cached on disk (``cache=True``); see ``docs/performance.md`` for the cost.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.geometry.narrowphase import _ANGLE_PAD, _RADIUS_PAD, TWO_PI, Crossings
from hedgehog.geometry.polygon import FrozenGeometry

_NEAR = 1e-12


@nb.njit(cache=True, inline="always")
def _upper(angle: np.ndarray, lo: int, hi: int, x: float) -> int:
    """Number of ``angle[lo:hi]`` (sorted) that are ``<= x``: ``searchsorted(side='right')``."""
    a, b = lo, hi
    while a < b:
        m = (a + b) >> 1
        if angle[m] <= x:
            a = m + 1
        else:
            b = m
    return a - lo


@nb.njit(cache=True, inline="always")
def _better(d: float, is_wall: int, other: int, best_d: float, best_wall: int, best_other: int) -> bool:
    """Order of candidate crossings: smaller ``d``; exact ties by particle before wall, lower index."""
    if d < best_d:
        return True
    if d > best_d:
        return False
    if is_wall != best_wall:
        return is_wall < best_wall
    return other < best_other


@nb.njit(cache=True)
def _narrow(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
            angle: np.ndarray, direction: np.ndarray, probe: np.ndarray, tip: np.ndarray,
            next_spike: np.ndarray, radius: np.ndarray, pairs: np.ndarray, wall_pairs: np.ndarray,
            wall_p0: np.ndarray, wall_p1: np.ndarray, sector: bool
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    n_spikes = angle.shape[0]
    dist = np.full(n_spikes, np.inf)
    partner = np.full(n_spikes, -1, dtype=np.int64)
    wall = np.full(n_spikes, -1, dtype=np.int64)
    is_wall = np.zeros(n_spikes, dtype=np.int64)
    n_tests = 0
    for k in range(pairs.shape[0] * 2):
        if k < pairs.shape[0]:
            a = pairs[k, 0]
            b = pairs[k, 1]
        else:
            a = pairs[k - pairs.shape[0], 1]
            b = pairs[k - pairs.shape[0], 0]
        cax = center[a, 0]
        cay = center[a, 1]
        cbx = center[b, 0]
        cby = center[b, 1]
        wx = cax - cbx
        wy = cay - cby
        ww = wx * wx + wy * wy
        rb = radius[b] * (1.0 + _RADIUS_PAD)
        c0 = ww - rb * rb
        fb = first[b]
        nbe = first[b + 1] - fb
        rot_b = rotation[b]
        for i in range(first[a], first[a + 1]):
            ux = direction[i, 0]
            uy = direction[i, 1]
            wu = wx * ux + wy * uy
            disc = wu * wu - c0
            if not disc >= 0.0:
                continue
            root = np.sqrt(disc)
            t_in = max(-wu - root, 0.0)
            pl = probe[i]
            t_out = min(-wu + root, pl)
            if not t_in <= t_out:
                continue
            if sector:
                v0x = cax + t_in * ux - cbx
                v0y = cay + t_in * uy - cby
                if abs(v0x * uy - v0y * ux) <= _NEAR * radius[b]:
                    j_lo = 0
                    count = nbe
                else:
                    v1x = cax + t_out * ux - cbx
                    v1y = cay + t_out * uy - cby
                    ang0 = np.arctan2(v0y, v0x)
                    dtheta = np.arctan2(v0x * v1y - v0y * v1x, v0x * v1x + v0y * v1y)
                    lo = (ang0 + min(dtheta, 0.0) - rot_b - _ANGLE_PAD) % TWO_PI
                    hi = lo + (abs(dtheta) + 2.0 * _ANGLE_PAD)
                    if hi >= TWO_PI:
                        hi -= TWO_PI
                    j_lo = _upper(angle, fb, fb + nbe, lo) - 1
                    if j_lo < 0:
                        j_lo = nbe - 1
                    j_hi = _upper(angle, fb, fb + nbe, hi) - 1
                    if j_hi < 0:
                        j_hi = nbe - 1
                    count = (j_hi - j_lo) % nbe + 1
            else:
                j_lo = 0
                count = nbe
            n_tests += count
            s1x = cax + pl * ux
            s1y = cay + pl * uy
            rx = cax - s1x
            ry = cay - s1y
            j = j_lo
            for _ in range(count):
                e = fb + j
                j += 1
                if j == nbe:
                    j = 0
                e1x = tip[e, 0]
                e1y = tip[e, 1]
                en = next_spike[e]
                sx = tip[en, 0] - e1x
                sy = tip[en, 1] - e1y
                denom = rx * sy - ry * sx
                if denom == 0.0:
                    continue
                qx = e1x - s1x
                qy = e1y - s1y
                theta_b = (qx * ry - qy * rx) / denom
                if not (theta_b >= 0.0 and theta_b < 1.0):
                    continue
                theta_a = (qx * sy - qy * sx) / denom
                if not (theta_a > 0.0 and theta_a <= 1.0):
                    continue
                d = (1.0 - theta_a) * pl
                if _better(d, 0, b, dist[i], is_wall[i], partner[i] if is_wall[i] == 0 else wall[i]):
                    dist[i] = d
                    partner[i] = b
                    wall[i] = -1
                    is_wall[i] = 0
    for k in range(wall_pairs.shape[0]):
        p = wall_pairs[k, 0]
        w = wall_pairs[k, 1]
        cax = center[p, 0]
        cay = center[p, 1]
        e1x = wall_p0[w, 0]
        e1y = wall_p0[w, 1]
        sx = wall_p1[w, 0] - e1x
        sy = wall_p1[w, 1] - e1y
        n_tests += first[p + 1] - first[p]
        for i in range(first[p], first[p + 1]):
            pl = probe[i]
            s1x = cax + pl * direction[i, 0]
            s1y = cay + pl * direction[i, 1]
            rx = cax - s1x
            ry = cay - s1y
            denom = rx * sy - ry * sx
            if denom == 0.0:
                continue
            qx = e1x - s1x
            qy = e1y - s1y
            theta_b = (qx * ry - qy * rx) / denom
            if not (theta_b >= 0.0 and theta_b < 1.0):
                continue
            theta_a = (qx * sy - qy * sx) / denom
            if not (theta_a > 0.0 and theta_a <= 1.0):
                continue
            d = (1.0 - theta_a) * pl
            if _better(d, 1, w, dist[i], is_wall[i], partner[i] if is_wall[i] == 0 else wall[i]):
                dist[i] = d
                partner[i] = -1
                wall[i] = w
                is_wall[i] = 1
    point = np.full((n_spikes, 2), np.nan)
    for i in range(n_spikes):
        if dist[i] < np.inf:
            o = owner[i]
            point[i, 0] = center[o, 0] + dist[i] * direction[i, 0]
            point[i, 1] = center[o, 1] + dist[i] * direction[i, 1]
    return dist, partner, wall, point, n_tests


def compiled_crossings(g: FrozenGeometry, pairs: np.ndarray, wall_pairs: np.ndarray,
                       wall_p0: np.ndarray, wall_p1: np.ndarray, *, sector: bool = True) -> Crossings:
    """Binding crossing of every spike, compiled; same contract and result as ``binding_crossings``.

    With ``sector=True`` a spike is tested only against the edges of the partner inside the
    angular sector that the spike's chord through the enveloping circle subtends at the
    partner's centre (MODEL.md section 2, step 2; the pruning never changes the result).
    """
    pairs = np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2)
    wall_pairs = np.ascontiguousarray(wall_pairs, dtype=np.int64).reshape(-1, 2)
    dist, partner, wall, point, n_tests = _narrow(
        g.center, g.rotation, g.first, g.owner, g.angle, g.direction, g.probe_length, g.tip,
        g.next_spike, g.radius, pairs, wall_pairs, np.ascontiguousarray(wall_p0, dtype=float).reshape(-1, 2),
        np.ascontiguousarray(wall_p1, dtype=float).reshape(-1, 2), bool(sector))
    return Crossings(distance=dist, partner=partner, wall=wall, point=point, n_tests=int(n_tests))
