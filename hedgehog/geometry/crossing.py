"""The compiled narrow phase, docs/model.md §2 step 2: every spike's binding crossing, particle by particle.

The twin of :func:`hedgehog.geometry.narrowphase.binding_crossings`, equal to it (crossings,
partners, walls, edges bit for bit; see the tests). Each particle ``a`` owns its spikes'
results, so particles run in parallel with no shared writes. For every partner ``b`` of
``a`` (its compressed list, :mod:`hedgehog.geometry.neighbours`):

1. the spikes of ``a`` that enter ``b``'s enveloping circle (the reference's test without its
   square root: the segment's near root ``-wu - sqrt(disc)`` lies before the probe tip and its
   far root after the centre, compared squared; the same spikes enter but where a spike's
   end lies on the padded circle to rounding), in one vectorisable loop;
2. with sector pruning, the edges of ``b`` that can hold a crossing at all: every crossing
   point lies in the lens where the two enveloping discs overlap (a spike of ``a`` is no
   longer than ``R_a``, ``b``'s polygon lies in its disc), and edge ``j`` lies in the cone
   between ``b``'s spikes ``j`` and ``j + 1``; so only the cones that meet the lens's angular
   range seen from ``c_b`` are tested, found by a branch-free count over ``b``'s spike angles.
   The angles are pseudo-angles (:func:`pseudo_angle`, monotone in the true angle, one
   division) of directions built from the cosine of the lens's half-angle, padded so the
   range only ever grows. Without pruning every edge of ``b`` is tested;
3. each entering spike against each edge of the range whose two vertices do not lie on one
   side of the spike's line, by more than a margin far above rounding (the sides are shared
   by neighbouring edges, three operations a vertex), then by the paper's eq. (3) in the
   reference's arithmetic, after an exact division-free rejection: ``theta_b = n_b / den``
   lies in ``[0, 1)`` and ``theta_a = n_a / den`` in ``(0, 1]`` only if ``n_b`` and ``n_a``
   (signed by ``den``) lie in those ranges times ``|den|`` (correctly rounded division is
   monotone, and ``x / y > 1`` whenever ``x > y > 0``).

The binding crossing is the smallest ``d``; exact ties go to a particle before a wall, then
the lower index, then the lower edge, so the result does not depend on the order of tests.

The ranges of 1. and 2. (the first spike and edge and their numbers, per list slot) come from
a pass over the slots before the crossings (:func:`_lens_body`): the narrow phase's loop then
starts each pair on loads it needs anyway instead of four counts over the spike angles.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.compiled import pick, twins
from hedgehog.geometry.narrowphase import _RADIUS_PAD, Crossings, PartnerLists
from hedgehog.geometry.neighbours import neighbour_lists, wall_lists
from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.geometry.pool import Pool

#: Particles per parallel chunk (each chunk allocates its own small scratch arrays once).
CHUNK = 128
#: Pad (pseudo-angle units, about radians) of the lens's angular range.
ANGLE_PAD = 1e-6
#: Pad subtracted from the cosine of the lens's half-angle (widens the range).
COS_PAD = 1e-9
#: Ranges wider than about 2 acos(COS_MIN) test every edge (a range must stay below pi).
COS_MIN = 1e-3
#: Margin of the side test, relative to the lens's size plus the coordinates' magnitude: a
#: vertex this far off the spike's line is on that side whatever the rounding of eq. (3)
#: (about 1e-15 of that size).
SIDE_PAD = 1e-10


@nb.njit(cache=True, inline="always")
def pseudo_angle(y: float, x: float) -> float:
    """A monotone stand-in for the polar angle of ``(x, y)``: ``[0, 4)`` for ``[0, 2 pi)`` (one division).

    ``1 - x / (|x| + |y|)`` for ``y >= 0``, ``3 + x / (|x| + |y|)`` below; its derivative with
    respect to the true angle lies in ``[1/2, 1]``.
    """
    s = abs(x) + abs(y)
    r = x / s if s > 0.0 else 1.0
    return 1.0 - r if y >= 0.0 else 3.0 + r


@nb.njit(cache=True)
def reference_pseudo_angles(cos_angle: np.ndarray, sin_angle: np.ndarray) -> np.ndarray:
    """(S,) pseudo-angles of the spikes' reference angles (each in its particle's frame)."""
    out = np.empty(cos_angle.shape[0])
    for i in range(cos_angle.shape[0]):
        out[i] = pseudo_angle(sin_angle[i], cos_angle[i])
    return out


@nb.njit(cache=True, inline="always")
def cone(pa: np.ndarray, fb: int, nb_: int, x: float) -> int:
    """Local index of the cone ``[alpha_j, alpha_{j+1})`` of spikes ``fb..fb+nb_`` holding ``x``."""
    c = 0
    for j in range(nb_):
        c += pa[np.uint64(fb + j)] <= x
    return c - 1 if c > 0 else nb_ - 1


@nb.njit(cache=True, inline="always")
def _better(d: float, is_wall: int, other: int, e: int, best_d: float, best_wall: int, best_other: int,
            best_e: int) -> bool:
    """Order of candidate crossings: smaller ``d``; ties: particle before wall, lower index, lower edge."""
    if d != best_d:
        return d < best_d
    if is_wall != best_wall:
        return is_wall < best_wall
    if other != best_other:
        return other < best_other
    return e < best_e


@nb.njit(cache=True, inline="always")
def _pseudo_angle_flat(y: float, x: float) -> float:
    """:func:`pseudo_angle` written as flat selects (the same value), so that a loop around it vectorises."""
    s = abs(x) + abs(y)
    r = x / s
    r = r if s > 0.0 else 1.0
    below = 3.0 + r
    r = 1.0 - r
    return r if y >= 0.0 else below


@nb.njit(cache=True, error_model="numpy")
def _lens_block(wx_: np.ndarray, wy_: np.ndarray, ra_: np.ndarray, rb_: np.ndarray, cbc_: np.ndarray,
                cbs_: np.ndarray, cac_: np.ndarray, cas_: np.ndarray, lens: np.ndarray) -> None:
    """The lens ranges of a run of slots from their gathered inputs (contiguous: the loop vectorises).

    ``w = c_a - c_b``, the padded radii, the rotations' cosines and sines of ``b`` and ``a``; writes
    ``lens[:, i]``: the lower and upper pseudo-angle bounds of the lens seen from ``c_b`` (rows 0-1)
    and of the cone from ``c_a`` (rows 2-3), a lower bound of -1 meaning all.
    """
    for i in range(wx_.shape[0]):
        q = np.uint64(i)
        wx = wx_[i]
        wy = wy_[i]
        ra = ra_[i]
        rb = rb_[i]
        ww = wx * wx + wy * wy
        dw = np.sqrt(ww)
        tangent = np.sqrt(max(ww - ra * ra, 0.0)) / dw
        cg = (ww + rb * rb - ra * ra) / (2.0 * dw * rb)
        cg = cg if ww - ra * ra > rb * rb else tangent
        cg -= COS_PAD
        wide = (not ww > ra * ra) | (not cg > COS_MIN)
        sg = np.sqrt(max(1.0 - cg * cg, 0.0))
        cb_c = cbc_[i]
        cb_s = cbs_[i]
        hx = (cb_c * wx + cb_s * wy) / dw
        hy = (cb_c * wy - cb_s * wx) / dw
        lo = _pseudo_angle_flat(cg * hy - sg * hx, cg * hx + sg * hy) - ANGLE_PAD
        lo = lo + 4.0 if lo < 0.0 else lo
        hi = _pseudo_angle_flat(cg * hy + sg * hx, cg * hx - sg * hy) + ANGLE_PAD
        hi = hi - 4.0 if hi >= 4.0 else hi
        lens[0, q] = -1.0 if wide else lo
        lens[1, q] = hi
        # the tangent cone from c_a to b's disc, axis -w, half-angle asin(rb / |w|)
        cb = np.sqrt(max(ww - rb * rb, 0.0)) / dw - COS_PAD
        sb = np.sqrt(max(1.0 - cb * cb, 0.0))
        ca_c = cac_[i]
        ca_s = cas_[i]
        ax = -(ca_c * wx + ca_s * wy) / dw
        ay = -(ca_c * wy - ca_s * wx) / dw
        lo = _pseudo_angle_flat(cb * ay - sb * ax, cb * ax + sb * ay) - ANGLE_PAD
        lo = lo + 4.0 if lo < 0.0 else lo
        hi = _pseudo_angle_flat(cb * ay + sb * ax, cb * ax - sb * ay) + ANGLE_PAD
        hi = hi - 4.0 if hi >= 4.0 else hi
        lens[2, q] = -1.0 if (not ww > rb * rb) | (not cb > COS_MIN) else lo
        lens[3, q] = hi


def _lens_body(center: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray, radius: np.ndarray,
               nfirst: np.ndarray, nbr: np.ndarray, first: np.ndarray, pa: np.ndarray, sector: bool,
               ranges: np.ndarray) -> None:
    """Per list slot ``(a, b)``: the ranges of spikes and edges that prune the slot's tests.

    ``ranges`` (int, per slot): the first spike of ``a`` in the cone of directions from ``c_a``
    that meet ``b``'s disc and their number, the first edge of ``b`` in the lens seen from ``c_b``
    and their number: the local indices the narrow phase loops over (counted here, slot after
    slot, rather than between its dependent loads). A separate pass over the slots, chunk of
    particles by chunk: their slots' inputs are gathered into contiguous scratch, one loop over
    them computes the padded pseudo-angle bounds (:func:`_lens_block`, vectorised: the square
    roots and divisions of different slots run side by side), then the cones are counted from
    the chunk's bounds, which never leave its scratch.
    """
    n = nfirst.shape[0] - 1
    for chunk in nb.prange((n + CHUNK - 1) // CHUNK):
        a0 = chunk * CHUNK
        a1 = min(n, a0 + CHUNK)
        o = nfirst[a0]
        m = nfirst[a1] - o
        buf = np.empty((8, m))
        t = 0
        for a in range(a0, a1):
            ua = np.uint64(a)
            cax = center[ua, 0]
            cay = center[ua, 1]
            ra = radius[ua] * (1.0 + _RADIUS_PAD)
            ca_c = cos_rotation[ua]
            ca_s = sin_rotation[ua]
            for kk in range(nfirst[ua], nfirst[ua + np.uint64(1)]):
                b = np.uint64(nbr[np.uint64(kk)])
                ut = np.uint64(t)
                buf[0, ut] = cax - center[b, 0]
                buf[1, ut] = cay - center[b, 1]
                buf[2, ut] = ra
                buf[3, ut] = radius[b] * (1.0 + _RADIUS_PAD)
                buf[4, ut] = cos_rotation[b]
                buf[5, ut] = sin_rotation[b]
                buf[6, ut] = ca_c
                buf[7, ut] = ca_s
                t += 1
        lens = np.empty((4, m))
        _lens_block(buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[7], lens)
        for a in range(a0, a1):
            ua = np.uint64(a)
            fa = first[ua]
            na = first[ua + np.uint64(1)] - fa
            for kk in range(nfirst[ua], nfirst[ua + np.uint64(1)]):
                q = np.uint64(kk)
                ql = np.uint64(kk - o)
                ub = np.uint64(nbr[q])
                k0 = 0
                n_k = na
                lo = lens[2, ql]
                if lo >= 0.0:
                    k0 = cone(pa, fa, na, lo) + 1
                    n_k = cone(pa, fa, na, lens[3, ql]) + 1 - k0
                    n_k = n_k + na if n_k < 0 else n_k
                    k0 = k0 - na if k0 >= na else k0
                fb = first[ub]
                nbe = first[ub + np.uint64(1)] - fb
                j = 0
                count = nbe
                lo = lens[0, ql]
                if sector and lo >= 0.0:
                    j = cone(pa, fb, nbe, lo)
                    count = cone(pa, fb, nbe, lens[1, ql]) - j + 1
                    count = count + nbe if count <= 0 else count
                ranges[0, q] = k0
                ranges[1, q] = n_k
                ranges[2, q] = j
                ranges[3, q] = count


lens_into = twins(_lens_body, error_model="numpy")
lens_serial = lens_into[0]


def _crossings_body(center: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray, first: np.ndarray,
                    direction: np.ndarray, probe: np.ndarray, tip: np.ndarray, radius: np.ndarray,
                    nfirst: np.ndarray, nbr: np.ndarray, wfirst: np.ndarray, walls: np.ndarray,
                    wall_p0: np.ndarray, wall_p1: np.ndarray, max_spikes: int,
                    dist: np.ndarray, partner: np.ndarray, wall: np.ndarray,
                    edge: np.ndarray, tests: np.ndarray, slot: np.ndarray, ranges: np.ndarray) -> None:
    n = first.shape[0] - 1
    m = max(max_spikes, 1)
    for chunk in nb.prange((n + CHUNK - 1) // CHUNK):
        ux_ = np.empty(m)
        uy_ = np.empty(m)
        pl_ = np.empty(m)
        s1x_ = np.empty(m)
        s1y_ = np.empty(m)
        rx_ = np.empty(m)
        ry_ = np.empty(m)
        idx = np.empty(m, dtype=np.int64)
        bd = np.empty(m)
        bw = np.empty(m, dtype=np.int64)
        bo = np.empty(m, dtype=np.int64)
        be = np.empty(m, dtype=np.int64)
        bs = np.empty(m, dtype=np.int64)
        ex_ = np.empty(m)
        ey_ = np.empty(m)
        esx = np.empty(m)
        esy = np.empty(m)
        eid = np.empty(m, dtype=np.int64)
        dvx = np.empty(m + 1)
        dvy = np.empty(m + 1)
        for a in range(chunk * CHUNK, min(n, (chunk + 1) * CHUNK)):
            cax = center[a, 0]
            cay = center[a, 1]
            fa = first[a]
            na = first[a + 1] - fa
            ra = radius[a] * (1.0 + _RADIUS_PAD)
            n_tests = 0
            for k in range(na):
                i = np.uint64(fa + k)  # unsigned indices: no negative-index fix-up on every access
                ux = direction[i, 0]
                uy = direction[i, 1]
                pl = probe[i]
                ux_[k] = ux
                uy_[k] = uy
                pl_[k] = pl
                sx1 = cax + pl * ux
                sy1 = cay + pl * uy
                s1x_[k] = sx1
                s1y_[k] = sy1
                rx_[k] = cax - sx1
                ry_[k] = cay - sy1
                bd[k] = np.inf
                bw[k] = 0
                bo[k] = -1
                be[k] = -1
                bs[k] = -1
            for kk in range(nfirst[a], nfirst[a + 1]):
                b = nbr[np.uint64(kk)]
                ub = np.uint64(b)
                wx = cax - center[ub, 0]
                wy = cay - center[ub, 1]
                ww = wx * wx + wy * wy
                rb = radius[ub] * (1.0 + _RADIUS_PAD)
                c0 = ww - rb * rb
                # the spikes of a pointing into b's disc (a cyclic range), then the circle test, squared
                k0 = ranges[0, np.uint64(kk)]
                n_k = ranges[1, np.uint64(kk)]
                n_in = 0
                for t in range(n_k):
                    k = k0 + t
                    k = k - na if k >= na else k
                    wu = wx * ux_[k] + wy * uy_[k]
                    disc = wu * wu - c0
                    reach = wu + pl_[k]
                    ahead = (wu <= 0.0) | (c0 <= 0.0)
                    idx[n_in] = k
                    n_in += (disc >= 0.0) & ((reach >= 0.0) | (reach * reach <= disc)) & ahead
                if n_in == 0:
                    continue
                fb = first[ub]
                nbe = first[ub + np.uint64(1)] - fb
                j = ranges[2, np.uint64(kk)]
                count = ranges[3, np.uint64(kk)]
                for q in range(count):
                    e = fb + j
                    j = j + 1 if j + 1 < nbe else 0
                    ue = np.uint64(e)
                    un = np.uint64(fb + j)
                    e1x = tip[ue, 0]
                    e1y = tip[ue, 1]
                    ex_[q] = e1x
                    ey_[q] = e1y
                    esx[q] = tip[un, 0] - e1x
                    esy[q] = tip[un, 1] - e1y
                    eid[q] = e
                    dvx[q] = e1x - cax
                    dvy[q] = e1y - cay
                    if q + 1 == count:
                        dvx[count] = tip[un, 0] - cax
                        dvy[count] = tip[un, 1] - cay
                tol = SIDE_PAD * (ra + 2.0 * rb + abs(cax) + abs(cay))
                n_tests += n_in * count
                for t in range(n_in):
                    k = idx[t]
                    ux = ux_[k]
                    uy = uy_[k]
                    sx1 = s1x_[k]
                    sy1 = s1y_[k]
                    rx = rx_[k]
                    ry = ry_[k]
                    side = ux * dvy[0] - uy * dvx[0]
                    for q in range(count):
                        nside = ux * dvy[q + 1] - uy * dvx[q + 1]
                        same = ((side > tol) & (nside > tol)) | ((side < -tol) & (nside < -tol))
                        side = nside
                        if same:
                            continue
                        sx = esx[q]
                        sy = esy[q]
                        denom = rx * sy - ry * sx
                        qx = ex_[q] - sx1
                        qy = ey_[q] - sy1
                        nb_ = qx * ry - qy * rx
                        na_ = qx * sy - qy * sx
                        ad = abs(denom)
                        sb = nb_ if denom > 0.0 else -nb_
                        sa = na_ if denom > 0.0 else -na_
                        if not ((sb >= 0.0) & (sb < ad) & (sa > 0.0) & (sa <= ad)):
                            continue
                        theta_b = nb_ / denom
                        if not (theta_b >= 0.0 and theta_b < 1.0):
                            continue
                        theta_a = na_ / denom
                        if not (theta_a > 0.0 and theta_a <= 1.0):
                            continue
                        d = (1.0 - theta_a) * pl_[k]
                        if _better(d, 0, b, eid[q], bd[k], bw[k], bo[k], be[k]):
                            bd[k] = d
                            bw[k] = 0
                            bo[k] = b
                            be[k] = eid[q]
                            bs[k] = kk
            for kk in range(wfirst[a], wfirst[a + 1]):
                w = walls[np.uint64(kk)]
                uw = np.uint64(w)
                e1x = wall_p0[uw, 0]
                e1y = wall_p0[uw, 1]
                sx = wall_p1[uw, 0] - e1x
                sy = wall_p1[uw, 1] - e1y
                n_tests += na
                for k in range(na):
                    sx1 = s1x_[k]
                    sy1 = s1y_[k]
                    rx = cax - sx1
                    ry = cay - sy1
                    denom = rx * sy - ry * sx
                    if denom == 0.0:
                        continue
                    qx = e1x - sx1
                    qy = e1y - sy1
                    theta_b = (qx * ry - qy * rx) / denom
                    if not (theta_b >= 0.0 and theta_b < 1.0):
                        continue
                    theta_a = (qx * sy - qy * sx) / denom
                    if not (theta_a > 0.0 and theta_a <= 1.0):
                        continue
                    d = (1.0 - theta_a) * pl_[k]
                    if _better(d, 1, w, -1, bd[k], bw[k], bo[k], be[k]):
                        bd[k] = d
                        bw[k] = 1
                        bo[k] = w
                        be[k] = -1
            for k in range(na):
                i = np.uint64(fa + k)
                to_wall = bw[k] == 1
                dist[i] = bd[k]
                partner[i] = -1 if to_wall else bo[k]
                wall[i] = bo[k] if to_wall else -1
                edge[i] = be[k]
                slot[i] = -1 if to_wall else bs[k]
            tests[np.uint64(a)] = n_tests


crossings_into = twins(_crossings_body)
crossings_serial = crossings_into[0]


def _rows(a: np.ndarray, dtype: type) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype == dtype and a.ndim == 2 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=dtype).reshape(-1, 2)


def compiled_crossings(g: FrozenGeometry, pairs: np.ndarray, wall_pairs: np.ndarray,
                       wall_p0: np.ndarray, wall_p1: np.ndarray, *, sector: bool = True,
                       pseudo_angles: np.ndarray | None = None, max_spikes: int | None = None,
                       pool: Pool | None = None,
                       lists: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                       walls_of: tuple[np.ndarray, np.ndarray] | None = None) -> Crossings:
    """Binding crossing of every spike, compiled; same contract and result as ``binding_crossings``.

    ``pseudo_angles`` (:func:`reference_pseudo_angles` of the angles) and ``max_spikes`` are
    per-topology constants a caller may keep; ``pool`` provides the (S,)-sized outputs.
    ``lists`` (``neighbour_lists(pairs, N)``) and ``walls_of`` (``wall_lists(wall_pairs, N)``) are
    the pairs as per-particle lists when the caller has them already.
    """
    n = len(g.first) - 1
    s = len(g.angle)
    nfirst, nbr, mirror = lists if lists is not None else neighbour_lists(_rows(pairs, np.int64), n)
    wfirst, walls = walls_of if walls_of is not None else wall_lists(_rows(wall_pairs, np.int64), n)
    if pseudo_angles is None:
        pseudo_angles = reference_pseudo_angles(np.cos(g.angle), np.sin(g.angle))
    if max_spikes is None:
        max_spikes = int(np.diff(g.first).max()) if n else 0
    cr = g.cos_rotation if g.cos_rotation is not None else np.cos(g.rotation)
    sr = g.sin_rotation if g.sin_rotation is not None else np.sin(g.rotation)
    take = pool.take if pool is not None else np.empty
    dist = take(s)
    ints = take((4, s), np.int64)
    tests = np.empty(n, dtype=np.int64)
    ranges = np.empty((4, len(nbr)), dtype=np.int32)
    pick(lens_into, s)(g.center, cr, sr, g.radius, nfirst, nbr, g.first, pseudo_angles, bool(sector), ranges)
    pick(crossings_into, s)(g.center, cr, sr, g.first, g.direction, g.probe_length, g.tip, g.radius, nfirst,
                            nbr, wfirst, walls, _rows(wall_p0, np.float64), _rows(wall_p1, np.float64),
                            int(max_spikes), dist, ints[0], ints[1], ints[2], tests, ints[3], ranges)
    return Crossings(distance=dist, partner=ints[0], wall=ints[1], edge=ints[2], point=None, geometry=g,
                     n_tests=int(tests.sum()),
                     lists=PartnerLists(first=nfirst, partner=nbr, mirror=mirror, slot=ints[3]))
