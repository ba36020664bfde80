"""Compiled (numba) kernels of the hot path: narrow phase, force assembly, small-N broad phase.

Every kernel repeats, operation for operation, the floating-point arithmetic of the numpy
reference it replaces (:mod:`hedgehog.geometry.narrowphase`, ``Simulation._assemble``,
:class:`~hedgehog.broadphase.NSquared`), so results agree bit for bit wherever the compiler
keeps IEEE semantics (no ``fastmath``), and to rounding otherwise. Kernels are compiled on
first use and cached on disk (``cache=True``); see ``docs/performance.md`` for the cost.
"""

from __future__ import annotations

import sys
import threading

import numba as nb
import numpy as np

from hedgehog.geometry.narrowphase import _RADIUS_PAD, TWO_PI, Crossings
from hedgehog.geometry.polygon import FrozenGeometry

_NEAR = 1e-12
#: (S, 2) outputs at least this large come from the pool: the C allocator maps such blocks
#: afresh for every request (above its 32 MiB mmap limit) and each step would pay the page faults.
_POOL_MIN_BYTES = 32 * 2**20
_POOL_SIZE = 16
_pool: list[np.ndarray] = []
_pool_lock = threading.Lock()
#: angular pad (rad) of the sector bounds: 10 times the error bound of :func:`_atan2`
_FAST_PAD = 1e-4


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


@nb.njit(cache=True, inline="always")
def _angle(y: float, x: float) -> float:
    """Polar angle of ``(x, y)`` in ``[0, 2 pi)`` to within 1e-5 rad (Abramowitz and Stegun 4.4.49).

    Only for the conservative sector bounds (padded by ``_FAST_PAD``), never for a result.
    """
    ax = abs(x)
    ay = abs(y)
    big = max(ax, ay)
    t = min(ax, ay) / big if big > 0.0 else 0.0
    t2 = t * t
    r = t * (0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351))))
    r = 0.5 * np.pi - r if ay > ax else r
    r = np.pi - r if x < 0.0 else r
    r = TWO_PI - r if y < 0.0 else r
    return r if r < TWO_PI else 0.0


@nb.njit(cache=True, inline="always")
def _sector(angle: np.ndarray, fb: int, nb_: int, x: float) -> int:
    """Local index ``j`` of the edge whose cone ``[alpha_j, alpha_{j+1})`` holds angle ``x``.

    ``searchsorted(alpha, x, 'right') - 1``, cyclic (``n - 1`` below ``alpha_0``); starts from the
    guess of evenly spaced spikes and walks, one or two steps for the usual particles.
    """
    j = int(x * nb_ / TWO_PI)
    if j >= nb_:
        j = nb_ - 1
    while j >= 0 and angle[fb + j] > x:
        j -= 1
    while j + 1 < nb_ and angle[fb + j + 1] <= x:
        j += 1
    return j if j >= 0 else nb_ - 1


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


@nb.njit(cache=True, inline="always")
def _cross_eq3(s1x: float, s1y: float, rx: float, ry: float, e1x: float, e1y: float, sx: float,
               sy: float) -> float:
    """``theta_a`` of the paper's eq. (3) for spike ``s1 + theta_a r`` and edge ``e1 + theta_b s``.

    Returns -1 where they do not cross (parallel, ``theta_b`` outside ``[0, 1)`` or ``theta_a``
    outside ``(0, 1]``): the arithmetic of :func:`hedgehog.geometry.narrowphase._solve`.
    """
    denom = rx * sy - ry * sx
    if denom == 0.0:
        return -1.0
    qx = e1x - s1x
    qy = e1y - s1y
    theta_b = (qx * ry - qy * rx) / denom
    if not (theta_b >= 0.0 and theta_b < 1.0):
        return -1.0
    theta_a = (qx * sy - qy * sx) / denom
    if not (theta_a > 0.0 and theta_a <= 1.0):
        return -1.0
    return theta_a


@nb.njit(cache=True)
def _narrow(center: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray, first: np.ndarray,
            owner: np.ndarray, angle: np.ndarray, direction: np.ndarray, probe: np.ndarray, tip: np.ndarray,
            next_spike: np.ndarray, radius: np.ndarray, pairs: np.ndarray, wall_pairs: np.ndarray,
            wall_p0: np.ndarray, wall_p1: np.ndarray, sector: bool, point: np.ndarray, dist: np.ndarray,
            partner: np.ndarray, wall: np.ndarray, edge: np.ndarray) -> int:
    """The binding crossing of every spike into the given arrays (:class:`Crossings`); returns the
    test count."""
    n_spikes = angle.shape[0]
    dist[:] = np.inf
    partner[:] = -1
    wall[:] = -1
    edge[:] = -1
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
        cb_c = cos_rotation[b]
        cb_s = sin_rotation[b]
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
                    # Both ends in b's frame; the chord runs counter-clockwise from lo to hi.
                    x0 = cb_c * v0x + cb_s * v0y
                    y0 = cb_c * v0y - cb_s * v0x
                    x1 = cb_c * v1x + cb_s * v1y
                    y1 = cb_c * v1y - cb_s * v1x
                    a0 = _angle(y0, x0)
                    a1 = _angle(y1, x1)
                    if x0 * y1 - y0 * x1 < 0.0:
                        a0, a1 = a1, a0
                    lo = a0 - _FAST_PAD
                    if lo < 0.0:
                        lo += TWO_PI
                    hi = a1 + _FAST_PAD
                    if hi >= TWO_PI:
                        hi -= TWO_PI
                    j_lo = _sector(angle, fb, nbe, lo)
                    j_hi = _sector(angle, fb, nbe, hi)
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
                theta_a = _cross_eq3(s1x, s1y, rx, ry, e1x, e1y, tip[en, 0] - e1x, tip[en, 1] - e1y)
                if theta_a < 0.0:
                    continue
                d = (1.0 - theta_a) * pl
                if _better(d, 0, b, dist[i], is_wall[i], partner[i] if is_wall[i] == 0 else wall[i]):
                    dist[i] = d
                    partner[i] = b
                    wall[i] = -1
                    edge[i] = e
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
            theta_a = _cross_eq3(s1x, s1y, cax - s1x, cay - s1y, e1x, e1y, sx, sy)
            if theta_a < 0.0:
                continue
            d = (1.0 - theta_a) * pl
            if _better(d, 1, w, dist[i], is_wall[i], partner[i] if is_wall[i] == 0 else wall[i]):
                dist[i] = d
                partner[i] = -1
                wall[i] = w
                edge[i] = -1
                is_wall[i] = 1
    for i in range(n_spikes):
        point[i, 0] = np.nan
        point[i, 1] = np.nan
        if dist[i] < np.inf:
            o = owner[i]
            point[i, 0] = center[o, 0] + dist[i] * direction[i, 0]
            point[i, 1] = center[o, 1] + dist[i] * direction[i, 1]
    return n_tests


def _index_rows(a: np.ndarray) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype == np.int64 and a.ndim == 2 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.int64).reshape(-1, 2)


def _point_rows(a: np.ndarray) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)


def compiled_crossings(g: FrozenGeometry, pairs: np.ndarray, wall_pairs: np.ndarray,
                       wall_p0: np.ndarray, wall_p1: np.ndarray, *, sector: bool = True) -> Crossings:
    """Binding crossing of every spike, compiled; same contract and result as ``binding_crossings``.

    With ``sector=True`` a spike is tested only against the edges of the partner inside the
    angular sector that the spike's chord through the enveloping circle subtends at the
    partner's centre (MODEL.md section 2, step 2; the pruning never changes the result).
    """
    pairs = _index_rows(pairs)
    wall_pairs = _index_rows(wall_pairs)
    cr = g.cos_rotation if g.cos_rotation is not None else np.cos(g.rotation)
    sr = g.sin_rotation if g.sin_rotation is not None else np.sin(g.rotation)
    n = len(g.angle)
    point = buffer((n, 2))
    dist = np.empty(n)
    ints = np.empty((3, n), dtype=np.int64)
    n_tests = _narrow(g.center, cr, sr, g.first, g.owner, g.angle, g.direction, g.probe_length, g.tip,
                      g.next_spike, g.radius, pairs, wall_pairs, _point_rows(wall_p0), _point_rows(wall_p1),
                      bool(sector), point, dist, ints[0], ints[1], ints[2])
    return Crossings(distance=dist, partner=ints[0], wall=ints[1], edge=ints[2], point=point,
                     n_tests=int(n_tests))


# -- frozen geometry (MODEL.md section 1) -----------------------------------------------------
@nb.njit(cache=True)
def _geometry(center: np.ndarray, first: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray,
              cos_angle: np.ndarray, sin_angle: np.ndarray, ref_length: np.ndarray,
              plastic_strain: np.ndarray, length: np.ndarray, direction: np.ndarray, tip: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    probe = np.empty(ref_length.shape[0])
    radius = np.empty(first.shape[0] - 1)
    _geometry_into(center, first, cos_rotation, sin_rotation, cos_angle, sin_angle, ref_length,
                   plastic_strain, length, direction, tip, probe, radius)
    return probe, radius


@nb.njit(cache=True)
def _geometry_into(center: np.ndarray, first: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray,
                   cos_angle: np.ndarray, sin_angle: np.ndarray, ref_length: np.ndarray,
                   plastic_strain: np.ndarray, length: np.ndarray, direction: np.ndarray, tip: np.ndarray,
                   probe: np.ndarray, radius: np.ndarray) -> None:
    """:func:`_geometry` writing the probe lengths and radii into the given arrays."""
    n = first.shape[0] - 1
    for p in range(n):
        cx = center[p, 0]
        cy = center[p, 1]
        c = cos_rotation[p]
        sn = sin_rotation[p]
        r = -np.inf
        for i in range(first[p], first[p + 1]):
            ux = c * cos_angle[i] - sn * sin_angle[i]
            uy = sn * cos_angle[i] + c * sin_angle[i]
            direction[i, 0] = ux
            direction[i, 1] = uy
            ln = ref_length[i]
            free = ln * (1.0 - plastic_strain[i])
            pl = ln if ln >= free else free
            probe[i] = pl
            if pl > r:
                r = pl
            tip[i, 0] = cx + length[i] * ux
            tip[i, 1] = cy + length[i] * uy
        radius[p] = r


def compiled_geometry(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                      angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                      ref_length: np.ndarray, plastic_strain: np.ndarray,
                      length: np.ndarray, angle_trig: tuple[np.ndarray, np.ndarray] | None = None
                      ) -> FrozenGeometry:
    """:func:`~hedgehog.geometry.polygon.frozen_geometry` in one compiled pass over the spikes.

    Same operations in the same order and numpy's ``cos``/``sin`` of the rotations, so the arrays
    are equal bit for bit.
    """
    ca, sa = angle_trig if angle_trig is not None else (np.cos(angle), np.sin(angle))
    cr, sr = np.cos(rotation), np.sin(rotation)
    direction = buffer((len(angle), 2))
    tip = buffer((len(angle), 2))
    probe, radius = _geometry(center, first, cr, sr, ca, sa, ref_length, plastic_strain, length,
                              direction, tip)
    return FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                          sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                          next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)


# -- broad phase for small N: the NSquared pair set and the default wall test ---------------------
@nb.njit(cache=True, inline="always")
def _circles_touch(center: np.ndarray, radius: np.ndarray, i: int, j: int) -> bool:
    """``|c_i - c_j| <= R_i + R_j`` in NSquared's arithmetic (squared distances)."""
    dx = center[i, 0] - center[j, 0]
    dy = center[i, 1] - center[j, 1]
    r = radius[i] + radius[j]
    return dx * dx + dy * dy <= r * r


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
    _all_pairs_into(center, radius, out)
    return out


@nb.njit(cache=True)
def wall_pairs(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """``(particle, wall)`` rows whose enveloping circle touches the wall: ``BroadPhase.wall_pairs``."""
    out = np.empty((center.shape[0] * p0.shape[0], 2), dtype=np.int64)
    k = _wall_pairs_into(center, radius, p0, p1, out)
    return out[:k].copy()


# -- spike update and force assembly (MODEL.md section 2, steps 3-4) ------------------------------
@nb.njit(cache=True)
def spike_strains(distance: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Law strain (``eps`` where indented, else ``eps_p``), indented and free masks of every spike."""
    s = distance.shape[0]
    law_strain = np.empty(s)
    active = np.empty(s, dtype=np.bool_)
    free = np.empty(s, dtype=np.bool_)
    _strains_into(distance, ref_length, plastic_strain, law_strain, active, free)
    return law_strain, active, free


@nb.njit(cache=True)
def _strains_into(distance: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                  law_strain: np.ndarray, active: np.ndarray, free: np.ndarray) -> None:
    """:func:`spike_strains` writing into the given arrays."""
    for i in range(distance.shape[0]):
        d = distance[i]
        ep = plastic_strain[i]
        if np.isfinite(d):
            ln = ref_length[i]
            eps = (ln - d) / ln
            free[i] = False
            if eps > ep:
                active[i] = True
                law_strain[i] = eps
                continue
        else:
            free[i] = True
        active[i] = False
        law_strain[i] = ep


@nb.njit(cache=True)
def merge_law_result(active: np.ndarray, sig: np.ndarray, new_plastic_strain: np.ndarray,
                     stress: np.ndarray, plastic_strain: np.ndarray) -> None:
    """In place: ``stress = sig`` and ``plastic_strain = new`` where indented; 0 and unchanged elsewhere."""
    for i in range(active.shape[0]):
        if active[i]:
            stress[i] = sig[i]
            plastic_strain[i] = new_plastic_strain[i]
        else:
            stress[i] = 0.0


@nb.njit(cache=True)
def masked_energy(active: np.ndarray, density: np.ndarray, cross_section: np.ndarray,
                  ref_length: np.ndarray) -> float:
    """Stored elastic energy ``sum density A L`` over the indented spikes (J per unit depth)."""
    total = 0.0
    for i in range(active.shape[0]):
        if active[i]:
            total += density[i] * cross_section[i] * ref_length[i]
    return total


@nb.njit(cache=True)
def finish_spikes(active: np.ndarray, distance: np.ndarray, law_strain: np.ndarray, stress: np.ndarray,
                  cross_section: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                  old_plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Forces, strain increments, new lengths and the plastic work of the step (J per unit depth)."""
    s = active.shape[0]
    force = np.empty(s)
    increment = np.empty(s)
    length = np.empty(s)
    work = _finish_into(active, distance, law_strain, stress, cross_section, ref_length, plastic_strain,
                        old_plastic_strain, old_force, old_strain, force, increment, length)
    return force, increment, length, work


@nb.njit(cache=True)
def _finish_into(active: np.ndarray, distance: np.ndarray, law_strain: np.ndarray, stress: np.ndarray,
                 cross_section: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                 old_plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray,
                 force: np.ndarray, increment: np.ndarray, length: np.ndarray) -> float:
    """:func:`finish_spikes` writing forces, increments and lengths into the given arrays; returns work."""
    work = 0.0
    for i in range(active.shape[0]):
        sig = stress[i]
        if active[i] and sig != 0.0:
            if sig < 0.0:
                sig = 0.0
            a = cross_section[i]
            force[i] = a * sig
            work += a * ref_length[i] * sig * (plastic_strain[i] - old_plastic_strain[i])
        else:
            # Zero stress: zero force and no work (A > 0 is finite); NaN propagates as in numpy.
            force[i] = cross_section[i] * sig if sig != sig else 0.0
        if active[i]:
            increment[i] = law_strain[i] - old_strain[i] if old_force[i] > 0.0 else 0.0
            length[i] = distance[i]
        else:
            increment[i] = 0.0
            length[i] = ref_length[i] * (1.0 - plastic_strain[i])
    return work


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


# -- small N: the whole detection (geometry, NSquared, default wall test, narrow phase) in one call --
@nb.njit(cache=True)
def _detect_all_pairs(center: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray,
                      first: np.ndarray, owner: np.ndarray, angle: np.ndarray, cos_angle: np.ndarray,
                      sin_angle: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                      length: np.ndarray, next_spike: np.ndarray, wall_p0: np.ndarray,
                      wall_p1: np.ndarray, sector: bool, direction: np.ndarray, tip: np.ndarray,
                      point: np.ndarray, dist: np.ndarray, ints: np.ndarray) -> tuple:
    probe, radius = _geometry(center, first, cos_rotation, sin_rotation, cos_angle, sin_angle, ref_length,
                              plastic_strain, length, direction, tip)
    pairs = all_pairs(center, radius)
    walls = wall_pairs(center, radius, wall_p0, wall_p1)
    n_tests = _narrow(center, cos_rotation, sin_rotation, first, owner, angle, direction, probe, tip,
                      next_spike,
                      radius, pairs, walls, wall_p0, wall_p1, sector, point, dist, ints[0], ints[1], ints[2])
    return probe, radius, pairs, walls, n_tests


def detect_all_pairs(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                     angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                     ref_length: np.ndarray, plastic_strain: np.ndarray, length: np.ndarray,
                     angle_trig: tuple[np.ndarray, np.ndarray], wall_p0: np.ndarray, wall_p1: np.ndarray,
                     sector: bool) -> tuple[FrozenGeometry, np.ndarray, np.ndarray, Crossings]:
    """Steps 1-2 with the NSquared broad phase and the default wall test, in one compiled call.

    The same arrays as :func:`compiled_geometry`, :func:`all_pairs`, :func:`wall_pairs` and
    :func:`compiled_crossings` in turn; one call saves their per-call overhead at small N.
    """
    cr, sr = np.cos(rotation), np.sin(rotation)
    n = len(angle)
    direction, tip, point = buffer((n, 2)), buffer((n, 2)), buffer((n, 2))
    dist = np.empty(n)
    ints = np.empty((3, n), dtype=np.int64)
    probe, radius, pairs, walls, n_tests = _detect_all_pairs(
        center, cr, sr, first, owner, angle, angle_trig[0], angle_trig[1], ref_length, plastic_strain,
        length, next_spike, _point_rows(wall_p0), _point_rows(wall_p1), bool(sector), direction, tip, point,
        dist, ints)
    g = FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                       sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                       next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
    return g, pairs, walls, Crossings(distance=dist, partner=ints[0], wall=ints[1], edge=ints[2], point=point,
                                      n_tests=int(n_tests))


# -- pair tests written into given arrays ---------------------------------------------------------
@nb.njit(cache=True)
def _all_pairs_into(center: np.ndarray, radius: np.ndarray, out: np.ndarray) -> int:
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
def _wall_pairs_into(center: np.ndarray, radius: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                     out: np.ndarray) -> int:
    """:func:`wall_pairs` written into ``out`` (at least ``n W`` rows); returns the row count."""
    k = 0
    for p in range(center.shape[0]):
        for w in range(p0.shape[0]):
            sx = p1[w, 0] - p0[w, 0]
            sy = p1[w, 1] - p0[w, 1]
            rx = center[p, 0] - p0[w, 0]
            ry = center[p, 1] - p0[w, 1]
            l2 = sx * sx + sy * sy
            t = (rx * sx + ry * sy) / l2 if l2 > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            qx = center[p, 0] - (p0[w, 0] + t * sx)
            qy = center[p, 1] - (p0[w, 1] + t * sy)
            if np.sqrt(qx * qx + qy * qy) <= radius[p]:
                out[k, 0] = p
                out[k, 1] = w
                k += 1
    return k
