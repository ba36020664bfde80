"""The compiled twin of the tangent (:mod:`hedgehog.stiffness`) for the quasi-static Newton, docs/model.md §6.

:func:`jacobian_split` gives what :func:`hedgehog.stiffness.jacobian_entries` gives, already split
into the two blocks Newton solves with (``_Linear`` of the quasi-static integrator): the rows and
columns of the kept unknowns (every position and rotation, the lengths of the indented spikes)
and the columns of the dropped ones (the lengths of the other spikes, whose rows ``dR/dl = -1``
are solved at once). The triplets are those of the numpy reference, in its order, with the
kept and dropped indices already applied, so that SciPy assembles the same matrices bit for bit
(``tests/test_stiffness.py``). The work is over the indented spikes only: near jamming they are a
few per cent of all spikes, where the reference spends most of its time on whole-spike arrays.
:func:`local_stiffness` is the twin of :func:`hedgehog.stiffness.local_stiffness`, and
:func:`energy_drive` of :func:`hedgehog.stiffness.energy_drive` (the relaxation's drive of
``relaxation = "energy"``), bit for bit.

Both run serially: their loops write the triplets in the reference's order (a sum of duplicates
then rounds the same way), and a linearisation is small beside the factorisation that follows it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np

if TYPE_CHECKING:
    from hedgehog.step import Evaluation
    from hedgehog.stiffness import Triplets
    from hedgehog.topology import Topology

#: Triplets per indented spike at most: its length's identity, then per column (8) two force
#: components on each particle, the partner's moment and the length (6), and with friction six more.
_PER_SPIKE = 1 + 8 * 12


@nb.njit(cache=True)
def _split(i: np.ndarray, owner: np.ndarray, direction: np.ndarray, distance: np.ndarray, force: np.ndarray,
           k: np.ndarray, partner: np.ndarray, wall: np.ndarray, edge: np.ndarray, next_spike: np.ndarray,
           tip: np.ndarray, p0: np.ndarray, p1: np.ndarray, center: np.ndarray, kept_length: np.ndarray,
           dropped_length: np.ndarray, friction: bool, ft: np.ndarray, tt: np.ndarray, slip: np.ndarray,
           xi: np.ndarray, kk_r: np.ndarray, kk_c: np.ndarray, kk_v: np.ndarray, kd_r: np.ndarray,
           kd_c: np.ndarray, kd_v: np.ndarray) -> tuple[int, int]:
    """Fill the kept (``kk_*``) and dropped (``kd_*``) triplets; returns their counts.

    ``i`` the indented spikes (ascending), ``k`` their ``-(A / L) ds/deps``; ``kept_length[j]`` is the
    kept index of spike ``j``'s length column (-1 where dropped), ``dropped_length[j]`` its dropped
    index. The arithmetic is the reference's, operation for operation.
    """
    m_ = i.shape[0]
    nq = 3 * (center.shape[0])
    walls = p0.shape[0] > 0
    col = np.empty((m_, 8), dtype=np.int64)
    dd = np.empty((m_, 8))
    darm = np.zeros((m_, 8))
    a_ = np.empty(m_, dtype=np.int64)
    b_ = np.empty(m_, dtype=np.int64)
    on_b = np.empty(m_, dtype=np.bool_)
    arm = np.empty(m_)
    arm_a = np.zeros(m_)
    arm_b = np.zeros(m_)
    ratio = np.zeros(m_)
    k_t = np.zeros(m_)
    slide = np.zeros((m_, 8))
    for m in range(m_):
        s = i[m]
        a = owner[s]
        ux = direction[s, 0]
        uy = direction[s, 1]
        upx = -uy
        upy = ux
        d = distance[s]
        b = partner[s]
        ob = b >= 0
        bb = b if ob else 0
        w = wall[s] if wall[s] > 0 else 0
        j1 = edge[s] if ob else 0
        j2 = next_spike[j1]
        if ob or not walls:
            t1x, t1y, t2x, t2y = tip[j1, 0], tip[j1, 1], tip[j2, 0], tip[j2, 1]
        else:
            t1x, t1y, t2x, t2y = p0[w, 0], p0[w, 1], p1[w, 0], p1[w, 1]
        ex = t2x - t1x
        ey = t2y - t1y
        den = ux * ey - uy * ex
        cax = center[a, 0]
        cay = center[a, 1]
        cbx = center[bb, 0]
        cby = center[bb, 1]
        w1x, w1y = direction[j1, 0], direction[j1, 1]
        w2x, w2y = direction[j2, 0], direction[j2, 1]
        dca0 = -ey / den
        dca1 = ex / den
        qx = t1x - cax
        qy = t1y - cay
        px = t1x - cbx
        py = t1y - cby
        dd_pa = -d * (upx * ey - upy * ex) / den
        dd_pb = (((-py) * ey - px * ex) + (qx * ex - qy * (-ey)) - d * (ux * ex - uy * (-ey))) / den
        dd_l1 = ((w1x * ey - w1y * ex) - (qx * w1y - qy * w1x) + d * (ux * w1y - uy * w1x)) / den
        dd_l2 = ((qx * w2y - qy * w2x) - d * (ux * w2y - uy * w2x)) / den
        abx = cax - cbx
        aby = cay - cby
        a_[m] = a
        b_[m] = bb
        on_b[m] = ob
        arm[m] = abx * uy - aby * ux
        col[m, 0], col[m, 1], col[m, 2] = 3 * a, 3 * a + 1, 3 * a + 2
        col[m, 3], col[m, 4], col[m, 5] = 3 * bb, 3 * bb + 1, 3 * bb + 2
        col[m, 6], col[m, 7] = nq + j1, nq + j2
        dd[m, 0], dd[m, 1], dd[m, 2], dd[m, 3] = dca0, dca1, dd_pa, -dca0
        dd[m, 4], dd[m, 5], dd[m, 6], dd[m, 7] = -dca1, dd_pb, dd_l1, dd_l2
        darm[m, 0], darm[m, 1], darm[m, 2] = uy, -ux, abx * upy - aby * upx
        darm[m, 3], darm[m, 4] = -uy, ux
        if friction:
            f_t = ft[s]
            tx = tt[s, 0]
            ty = tt[s, 1]
            xx = cax + d * ux
            xy = cay + d * uy
            arm_a[m] = (xx - cax) * ty - (xy - cay) * tx
            arm_b[m] = (xx - cbx) * ty - (xy - cby) * tx
            f = force[s]
            if f_t != 0.0 and slip[s]:
                ratio[m] = f_t / (f if f > 0.0 else 1.0)
            if f_t != 0.0 and not slip[s]:
                k_t[m] = -f_t / (xi[s] if xi[s] != 0.0 else 1.0)
            turn_a = (-(xy - cay)) * tx + (xx - cax) * ty
            turn_b = (-(xy - cby)) * tx + (xx - cbx) * ty
            slide[m, 0], slide[m, 1], slide[m, 2] = tx, ty, turn_a
            slide[m, 3], slide[m, 4], slide[m, 5] = -tx, -ty, -turn_b
    nk = 0
    nd = 0
    for m in range(m_):
        kk_r[nk] = nq + m
        kk_c[nk] = nq + m
        kk_v[nk] = -1.0
        nk += 1
    for c in range(8):
        for group in range(12):
            for m in range(m_):
                s = i[m]
                f = force[s]
                has = c < 3 or on_b[m]
                loaded = f > 0.0
                df = k[m] * dd[m, c]
                if group < 4:
                    comp = group // 2
                    if not (has and loaded) or (group % 2 == 1 and not on_b[m]):
                        continue
                    u_c = direction[s, comp]
                    up_c = -direction[s, 1] if comp == 0 else direction[s, 0]
                    dfa = -u_c * df - (f * up_c if c == 2 else 0.0)
                    r = (3 * b_[m] if group % 2 == 1 else 3 * a_[m]) + comp
                    v = -dfa if group % 2 == 1 else dfa
                elif group == 4:
                    if not (has and on_b[m] and loaded):
                        continue
                    r = 3 * b_[m] + 2
                    v = arm[m] * df + f * darm[m, c]
                elif group == 5:
                    if not has:
                        continue
                    r = nq + m
                    v = dd[m, c]
                else:
                    if not friction or not (has and loaded and ft[s] != 0.0):
                        continue
                    dft = ratio[m] * df - k_t[m] * slide[m, c]
                    if group < 10:
                        comp = (group - 6) // 2
                        if group % 2 == 1 and not on_b[m]:
                            continue
                        r = (3 * b_[m] if group % 2 == 1 else 3 * a_[m]) + comp
                        v = (-tt[s, comp] if group % 2 == 1 else tt[s, comp]) * dft
                    elif group == 10:
                        r = 3 * a_[m] + 2
                        v = arm_a[m] * dft
                    else:
                        if not on_b[m]:
                            continue
                        r = 3 * b_[m] + 2
                        v = -arm_b[m] * dft
                cc = col[m, c]
                if cc >= nq and kept_length[cc - nq] < 0:
                    kd_r[nd] = r
                    kd_c[nd] = dropped_length[cc - nq]
                    kd_v[nd] = v
                    nd += 1
                else:
                    kk_r[nk] = r
                    kk_c[nk] = cc if cc < nq else nq + kept_length[cc - nq]
                    kk_v[nk] = v
                    nk += 1
    return nk, nd


def jacobian_split(topology: Topology, ev: Evaluation, tangent: np.ndarray) -> tuple[Triplets, Triplets]:
    """The Jacobian's triplets ``(rows, columns, values)`` over the kept and over the dropped unknowns.

    Kept: ``3 p + (0, 1, 2)`` for every particle, then ``3 N + m`` for the ``m``-th indented spike's
    length; dropped: the ``m``-th length of a spike that is not indented. Rows are kept indices
    (the dropped rows are ``dR/dl = -1`` alone). ``tangent`` is ``ds/deps`` (Pa) of every spike.
    """
    t, g, cr = topology, ev.geometry, ev.crossings
    active = ev.active
    i = np.flatnonzero(active)
    k = -(t.cross_section[i] / t.ref_length[i]) * tangent[i]
    kept = np.cumsum(active) - 1
    kept[~active] = -1
    dropped = np.cumsum(~active) - 1
    dropped[active] = -1
    p0, p1 = ev.configuration.wall_p0, ev.configuration.wall_p1
    fr = ev.friction
    size = _PER_SPIKE * len(i)
    kk = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64), np.empty(size)
    kd = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64), np.empty(size)
    empty, flags, pairs = np.empty(0), np.empty(0, dtype=np.bool_), np.empty((0, 2))
    nk, nd = _split(i, t.owner, g.direction, cr.distance, ev.spikes.force, k, cr.partner, cr.wall, cr.edge,
                    t.next_spike, g.tip, np.asarray(p0, dtype=np.float64).reshape(-1, 2),
                    np.asarray(p1, dtype=np.float64).reshape(-1, 2), g.center, kept, dropped, fr is not None,
                    fr.force if fr is not None else empty, fr.tangent if fr is not None else pairs,
                    fr.slip if fr is not None else flags, fr.xi if fr is not None else empty, *kk, *kd)
    return (kk[0][:nk], kk[1][:nk], kk[2][:nk]), (kd[0][:nd], kd[1][:nd], kd[2][:nd])


@nb.njit(cache=True)
def _local(owner: np.ndarray, active: np.ndarray, partner: np.ndarray, stiffness: np.ndarray,
           distance: np.ndarray, direction: np.ndarray, center: np.ndarray, floor: float, r2: float,
           out: np.ndarray) -> None:
    n = center.shape[0]
    kt = np.zeros(n)
    kb = np.zeros(n)
    kr = np.zeros(n)
    for s in range(owner.shape[0]):
        kt[owner[s]] += stiffness[s] if active[s] else 0.0
    for s in range(owner.shape[0]):
        b = partner[s]
        if active[s] and b >= 0:
            a = owner[s]
            ax = (center[a, 0] + distance[s] * direction[s, 0]) - center[b, 0]
            ay = (center[a, 1] + distance[s] * direction[s, 1]) - center[b, 1]
            kb[b] += stiffness[s]
            kr[b] += stiffness[s] * (ax * ax + ay * ay)
    for p in range(n):
        kp = kt[p] + kb[p]
        out[3 * p] = out[3 * p + 1] = kp if kp > floor else floor
        out[3 * p + 2] = kr[p] if kr[p] > floor * r2 else floor * r2


def local_stiffness(topology: Topology, ev: Evaluation, spike_stiffness: np.ndarray,
                    floor: float) -> np.ndarray:
    """:func:`hedgehog.stiffness.local_stiffness`, compiled: (3N,) N/m per m and N m per rad."""
    out = np.empty(3 * topology.n_particles)
    g = ev.geometry
    _local(topology.owner, ev.active, ev.crossings.partner, spike_stiffness, ev.crossings.distance,
           g.direction, g.center, float(floor), float(np.mean(topology.ref_length)) ** 2, out)
    return out


@nb.njit(cache=True)
def _energy(i: np.ndarray, owner: np.ndarray, direction: np.ndarray, distance: np.ndarray, force: np.ndarray,
            k: np.ndarray, partner: np.ndarray, wall: np.ndarray, edge: np.ndarray, next_spike: np.ndarray,
            tip: np.ndarray, p0: np.ndarray, p1: np.ndarray, center: np.ndarray, particle_force: np.ndarray,
            particle_moment: np.ndarray, out_force: np.ndarray, out_moment: np.ndarray,
            out_block: np.ndarray) -> None:
    """The sums of :func:`hedgehog.stiffness.energy_drive` in the reference's order (per particle, the
    owners' terms first, then the partners', each in spike order); the reference's arithmetic.

    The crossing's geometry is written out as in :func:`_split`: an inlined helper returning it as a
    tuple made :func:`jacobian_split` 1.5 times and this kernel 1.3 times slower (2.4 against 3.5 ms and
    0.17 against 0.22 ms on die_1000 near jamming; docs/performance.md, what numba needed).
    """
    n = center.shape[0]
    walls = p0.shape[0] > 0
    fa = np.zeros((n, 2))
    fb = np.zeros((n, 2))
    ma = np.zeros(n)
    mb = np.zeros(n)
    ka = np.zeros((n, 3, 3))
    kb = np.zeros((n, 3, 3))
    ga = np.empty(3)
    gb = np.empty(3)
    for m in range(i.shape[0]):
        s = i[m]
        a = owner[s]
        ux = direction[s, 0]
        uy = direction[s, 1]
        upx = -uy
        upy = ux
        d = distance[s]
        b = partner[s]
        ob = b >= 0
        bb = b if ob else 0
        w = wall[s] if wall[s] > 0 else 0
        j1 = edge[s] if ob else 0
        j2 = next_spike[j1]
        if ob or not walls:
            t1x, t1y, t2x, t2y = tip[j1, 0], tip[j1, 1], tip[j2, 0], tip[j2, 1]
        else:
            t1x, t1y, t2x, t2y = p0[w, 0], p0[w, 1], p1[w, 0], p1[w, 1]
        ex = t2x - t1x
        ey = t2y - t1y
        den = ux * ey - uy * ex
        cax = center[a, 0]
        cay = center[a, 1]
        cbx = center[bb, 0]
        cby = center[bb, 1]
        dca0 = -ey / den
        dca1 = ex / den
        qx = t1x - cax
        qy = t1y - cay
        px = t1x - cbx
        py = t1y - cby
        dd_pa = -d * (upx * ey - upy * ex) / den
        dd_pb = (((-py) * ey - px * ex) + (qx * ex - qy * (-ey)) - d * (ux * ex - uy * (-ey))) / den
        f = force[s]
        fa[a, 0] += f * (dca0 + ux)
        fa[a, 1] += f * (dca1 + uy)
        ma[a] += f * dd_pa
        ga[0], ga[1], ga[2] = dca0, dca1, dd_pa
        for r in range(3):
            for c in range(r, 3):
                ka[a, r, c] += k[m] * ga[r] * ga[c]
        if ob:
            fb[bb, 0] += f * (dca0 + ux)
            fb[bb, 1] += f * (dca1 + uy)
            mb[bb] += f * (dd_pb - ((cax - cbx) * uy - (cay - cby) * ux))
            gb[0], gb[1], gb[2] = -dca0, -dca1, dd_pb
            for r in range(3):
                for c in range(r, 3):
                    kb[bb, r, c] += k[m] * gb[r] * gb[c]
    for p in range(n):
        out_force[p, 0] = (particle_force[p, 0] + fa[p, 0]) - fb[p, 0]
        out_force[p, 1] = (particle_force[p, 1] + fa[p, 1]) - fb[p, 1]
        out_moment[p] = (particle_moment[p] + ma[p]) + mb[p]
        for r in range(3):
            for c in range(r, 3):
                out_block[p, r, c] = out_block[p, c, r] = ka[p, r, c] + kb[p, r, c]


def energy_drive(topology: Topology, ev: Evaluation,
                 spike_stiffness: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hedgehog.stiffness.energy_drive`, compiled over the indented spikes: forces (N, 2) in N/m,
    moments (N,) and the energy's stiffness blocks (N, 3, 3)."""
    t, g, cr = topology, ev.geometry, ev.crossings
    i = np.flatnonzero(ev.active)
    n = t.n_particles
    p0, p1 = ev.configuration.wall_p0, ev.configuration.wall_p1
    force, moment, block = np.empty((n, 2)), np.empty(n), np.empty((n, 3, 3))
    walls = np.asarray(p0, dtype=np.float64).reshape(-1, 2), np.asarray(p1, dtype=np.float64).reshape(-1, 2)
    _energy(i, t.owner, g.direction, cr.distance, ev.force, np.ascontiguousarray(spike_stiffness[i]),
            cr.partner, cr.wall, cr.edge, t.next_spike, g.tip, *walls, g.center, ev.particle_force, ev.moment,
            force, moment, block)
    return force, moment, block
