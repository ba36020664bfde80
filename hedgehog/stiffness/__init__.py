"""The tangent of one evaluation: how particle forces, moments and lengths change with the configuration.

For the quasi-static solver (docs/model.md §6) the unknowns are ``x = (q, l)``: every
particle's centre and rotation ``q = (x_p, y_p, phi_p)`` and every spike length ``l_i``
(the lengths that form the edges). The residual is ``R(x) = (F_p, m_p, G_i(x) - l_i)``,
particle forces and moments (§2.4) and the length consistency: ``G_i`` is the length the
evaluation gives spike ``i`` (the crossing distance ``d_i`` where indented, ``l_free``
elsewhere, §2.3). :func:`jacobian` is ``dR/dx`` at an evaluation, exact for a fixed set of
contacts, from the geometry of eq. (3):

a spike of ``a`` along ``u`` from ``c_a`` crosses the edge ``T1 T2`` (``e = T2 - T1``) at
``d = ((T1 - c_a) x e) / (u x e)``; its force ``f = A s(eps)`` with ``eps = (L - d) / L``
changes by ``df = -(A / L) s'(eps) dd`` (``s'`` the law's tangent); ``a`` feels ``-f u``
through its centre, the partner ``b`` feels ``+f u`` and the moment ``f (c_a - c_b) x u``
(the crossing point lies on the spike's line). Edge tips move with the partner
(``T = c_b + l w``), walls do not move. With friction (docs/model.md §7) a sticking contact adds
``dF_t = -k_t d(dS)``, the slide of ``a``'s material point at ``X`` over ``b``'s along ``t``, and
a slipping one ``dF_t = (F_t / f) df``; the turning of ``t`` and the motion of ``X`` along the
edge are left out (a quasi-Newton stiffness there).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

    from hedgehog.step import Evaluation
    from hedgehog.topology import Topology


#: sparse entries ``(rows, columns, values)``, repeated positions to be summed
Triplets = tuple[np.ndarray, np.ndarray, np.ndarray]


def _perp(v: np.ndarray) -> np.ndarray:
    """``v`` turned by +90 degrees (the derivative of a unit vector by its angle)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of ``a x b``."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@attrs.frozen(eq=False)
class _CrossingDerivatives:
    """Each indented spike's crossing of eq. (3) and the derivatives of its distance ``d`` (m).

    Over the indented spikes ``i`` (owner ``a``, direction ``u``, force ``f`` in N/m, partner ``bb``
    where ``on_b``, else a wall): the crossed edge ``T1 T2`` (``e = T2 - T1``, ``den = u x e``) and
    ``dd/dc_a`` (``= -dd/dc_b``, normal to the edge), ``dd/dphi_a`` and ``dd/dphi_b`` (m/rad).
    """

    i: np.ndarray
    a: np.ndarray
    u: np.ndarray
    up: np.ndarray
    d: np.ndarray
    f: np.ndarray
    on_b: np.ndarray
    bb: np.ndarray
    j1: np.ndarray
    j2: np.ndarray
    t1: np.ndarray
    e: np.ndarray
    den: np.ndarray
    ca: np.ndarray
    cb: np.ndarray
    dd_ca: np.ndarray
    dd_pa: np.ndarray
    dd_pb: np.ndarray


def _crossing_derivatives(topology: Topology, ev: Evaluation) -> _CrossingDerivatives:
    t, g, cr = topology, ev.geometry, ev.crossings
    i = np.flatnonzero(ev.active)
    a = t.owner[i]
    u = g.direction[i]
    up = _perp(u)
    d = cr.distance[i]
    b = cr.partner[i]
    on_b = b >= 0
    bb = np.maximum(b, 0)
    w = np.maximum(cr.wall[i], 0)
    j1 = np.where(on_b, cr.edge[i], 0)
    j2 = t.next_spike[j1]
    p0, p1 = ev.configuration.wall_p0, ev.configuration.wall_p1
    t1 = np.where(on_b[:, None], g.tip[j1], p0[w]) if len(p0) else g.tip[j1]
    t2 = np.where(on_b[:, None], g.tip[j2], p1[w]) if len(p1) else g.tip[j2]
    e = t2 - t1
    den = _cross(u, e)
    ca, cb = g.center[a], g.center[bb]
    dd_ca = np.stack([-e[:, 1], e[:, 0]], axis=1) / den[:, None]
    dd_pa = -d * _cross(up, e) / den
    dd_pb = (_cross(_perp(t1 - cb), e) + _cross(t1 - ca, _perp(e)) - d * _cross(u, _perp(e))) / den
    return _CrossingDerivatives(i, a, u, up, d, ev.spikes.force[i], on_b, bb, j1, j2, t1, e, den,
                                ca, cb, dd_ca, dd_pa, dd_pb)


def energy_drive(topology: Topology, ev: Evaluation,
                 spike_stiffness: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Particle forces (N/m) and moments (N m/m) of ``ev`` with every spike's axial force replaced
    by the gradient of its trial energy: a conservative stand-in for the relaxation.

    A spike's trial energy ``A L psi(eps)`` (``psi' = s``, the law's trial stress from the committed
    state) depends on the configuration through its crossing distance ``d`` alone, so its generalised
    force is ``f dd/dq``: on the owner ``f dd/dc_a`` (normal to the crossed edge; its part along ``u``
    is the model's ``-f u``), the opposite on the partner, and the moments ``f dd/dphi_a`` and
    ``f dd/dphi_b``. The model's spike forces (docs/model.md §2.4) keep only the axial part and put no
    moment on the owner, and have no potential (docs/quasistatic.md 4.5.10); this drive has one (the
    sum of the spikes' trial energies, the lengths held), so a relaxation along it cannot circulate.
    Where no spike is loaded both vanish together; where the packing carries load their zeros differ,
    and Newton on the model's residual finishes. ``f`` is the force the model applies (the laws' and
    the constraint's); friction and every other part of ``ev``'s forces are kept as they are.

    Returns the forces (N, 2), the moments (N,) and (N, 3, 3) each particle's block of the energy's
    Gauss-Newton stiffness, ``sum k g g^T`` over its spikes and the spikes indenting it (``g`` the
    gradient of ``d`` by its ``x, y, phi``, ``k`` the spike's ``spike_stiffness`` ``E A / L``; N/m per m,
    N per rad, N m per rad): the relaxation's step scale, since an oblique spike's ``|dd/dc| = 1 / sin``
    of its angle to the edge makes the energy stiffer than ``E A / L`` across the edge, not along it.
    """
    n = topology.n_particles
    x = _crossing_derivatives(topology, ev)
    f, a, bb, on_b = ev.force[x.i], x.a, x.bb, x.on_b
    tangential = f[:, None] * (x.dd_ca + x.u)  # the gradient's part across the spike, which the model drops
    arm = _cross(x.ca - x.cb, x.u)
    force = ev.particle_force.copy()
    moment = ev.moment + np.bincount(a, weights=f * x.dd_pa, minlength=n)
    moment += np.bincount(bb[on_b], weights=(f * (x.dd_pb - arm))[on_b], minlength=n)
    for comp in range(2):
        force[:, comp] += np.bincount(a, weights=tangential[:, comp], minlength=n)
        force[:, comp] -= np.bincount(bb[on_b], weights=tangential[on_b, comp], minlength=n)
    k = spike_stiffness[x.i]
    g_a = np.column_stack([x.dd_ca, x.dd_pa])
    g_b = np.column_stack([-x.dd_ca, x.dd_pb])
    stiff = np.empty((n, 3, 3))
    for r in range(3):
        for c in range(r, 3):
            entry = (np.bincount(a, weights=k * g_a[:, r] * g_a[:, c], minlength=n)
                     + np.bincount(bb[on_b], weights=(k * g_b[:, r] * g_b[:, c])[on_b], minlength=n))
            stiff[:, r, c] = stiff[:, c, r] = entry
    return force, moment, stiff


def local_stiffness(topology: Topology, ev: Evaluation, spike_stiffness: np.ndarray,
                    floor: float) -> np.ndarray:
    """(3N,) a bound on each particle's translational (N/m per m) and rotational (N m per rad) stiffness.

    The sum of ``E A / L`` over the particle's indented spikes and the spikes indenting it,
    for rotation weighted by the squared lever arm ``|X - c_p|^2``; at least ``floor``
    (a particle without contact keeps a finite step). The relaxation's per-particle scale.
    """
    t = topology
    n = t.n_particles
    k = np.where(ev.active, spike_stiffness, 0.0)
    kt = np.bincount(t.owner, weights=k, minlength=n)
    pa = ev.crossings.partner
    on = ev.active & (pa >= 0)
    kt += np.bincount(pa[on], weights=k[on], minlength=n)
    arm = ev.crossings.point[on] - ev.geometry.center[pa[on]]
    kr = np.bincount(pa[on], weights=k[on] * np.einsum("ij,ij->i", arm, arm), minlength=n)
    r2 = float(np.mean(t.ref_length)) ** 2
    out = np.empty(3 * n)
    out[0::3] = out[1::3] = np.maximum(kt, floor)
    out[2::3] = np.maximum(kr, floor * r2)
    return out


def jacobian(topology: Topology, ev: Evaluation, tangent: np.ndarray) -> sp.csc_matrix:
    """``dR/dx`` (sparse, (3N + S) square) at ``ev``; ``tangent`` is ``ds/deps`` of every spike (Pa).

    Rows and columns: ``3 p + (0, 1, 2)`` for ``(x_p, y_p, phi_p)`` and ``3 N + i`` for ``l_i``.
    """
    import scipy.sparse as sp

    rows, cols, vals = jacobian_entries(topology, ev, tangent)
    size = 3 * topology.n_particles + topology.n_spikes
    return sp.csc_matrix((vals, (rows, cols)), shape=(size, size))


def jacobian_entries(topology: Topology, ev: Evaluation,
                     tangent: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The entries of :func:`jacobian` as COO triplets ``(rows, columns, values)``, repeated
    positions to be summed: for a caller that assembles only some rows or columns of it."""
    t = topology
    n, s = t.n_particles, t.n_spikes
    nq = 3 * n
    x = _crossing_derivatives(t, ev)
    i, a, u, up, d, f, on_b, bb = x.i, x.a, x.u, x.up, x.d, x.f, x.on_b, x.bb
    j1, j2, t1, e, den, ca, cb = x.j1, x.j2, x.t1, x.e, x.den, x.ca, x.cb
    dd_ca, dd_pa, dd_pb = x.dd_ca, x.dd_pa, x.dd_pb
    k = -(t.cross_section[i] / t.ref_length[i]) * tangent[i]
    g, cr = ev.geometry, ev.crossings
    w1, w2 = g.direction[j1], g.direction[j2]
    dd_l1 = (_cross(w1, e) - _cross(t1 - ca, w1) + d * _cross(u, w1)) / den
    dd_l2 = (_cross(t1 - ca, w2) - d * _cross(u, w2)) / den
    arm = _cross(ca - cb, u)
    zero = np.zeros(len(i))
    everyone = np.ones(len(i), dtype=bool)
    loaded = f > 0.0
    #: per column: its index, dd/dcolumn, d((c_a - c_b) x u)/dcolumn, whether it turns u, which spikes have it
    columns = (
        (3 * a, dd_ca[:, 0], u[:, 1], False, everyone), (3 * a + 1, dd_ca[:, 1], -u[:, 0], False, everyone),
        (3 * a + 2, dd_pa, _cross(ca - cb, up), True, everyone),
        (3 * bb, -dd_ca[:, 0], -u[:, 1], False, on_b), (3 * bb + 1, -dd_ca[:, 1], u[:, 0], False, on_b),
        (3 * bb + 2, dd_pb, zero, False, on_b), (nq + j1, dd_l1, zero, False, on_b),
        (nq + j2, dd_l2, zero, False, on_b))
    rows, cols, vals = [np.arange(nq, nq + s)], [np.arange(nq, nq + s)], [-np.ones(s)]

    def add(r: np.ndarray, c: np.ndarray, v: np.ndarray, m: np.ndarray) -> None:
        rows.append(r[m])
        cols.append(c[m])
        vals.append(v[m])

    fr = ev.friction
    if fr is not None:
        ft, tt = fr.force[i], fr.tangent[i]
        x = cr.point[i]
        arm_a, arm_b = _cross(x - ca, tt), _cross(x - cb, tt)
        sticks = (ft != 0.0) & ~fr.slip[i]
        slips = (ft != 0.0) & fr.slip[i]
        ratio = np.where(slips, ft / np.where(f > 0.0, f, 1.0), 0.0)  # slipping: F_t = -mu |u.n| f sign(xi)
        k_t = np.where(sticks, -ft / np.where(fr.xi[i] != 0.0, fr.xi[i], 1.0), 0.0)  # sticking: F_t = -k_t xi
        #: d(dS)/dcolumn of a sticking contact: a's material point at X moves with a, b's with b
        turn_a = np.einsum("ij,ij->i", _perp(x - ca), tt)
        turn_b = np.einsum("ij,ij->i", _perp(x - cb), tt)
        dslide = (tt[:, 0], tt[:, 1], turn_a, -tt[:, 0], -tt[:, 1], -turn_b, zero, zero)
    for n_col, (col, dd, darm, turns, has) in enumerate(columns):
        df = k * dd
        for comp in range(2):
            dfa = -u[:, comp] * df - (f * up[:, comp] if turns else 0.0)
            add(3 * a + comp, col, dfa, has & loaded)
            add(3 * bb + comp, col, -dfa, has & on_b & loaded)
        add(3 * bb + 2, col, arm * df + f * darm, has & on_b & loaded)
        add(nq + i, col, dd, has)
        if fr is not None:
            dft = ratio * df - k_t * dslide[n_col]
            m = has & loaded & (ft != 0.0)
            for comp in range(2):
                add(3 * a + comp, col, tt[:, comp] * dft, m)
                add(3 * bb + comp, col, -tt[:, comp] * dft, m & on_b)
            add(3 * a + 2, col, arm_a * dft, m)
            add(3 * bb + 2, col, -arm_b * dft, m & on_b)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def jacobian_split(topology: Topology, ev: Evaluation, tangent: np.ndarray) -> tuple[Triplets, Triplets]:
    """:func:`jacobian_entries` split into the kept and the dropped unknowns of the quasi-static Newton.

    Kept: ``3 p + (0, 1, 2)`` for every particle, then ``3 N + m`` for the ``m``-th indented spike's
    length; dropped: the ``m``-th length of a spike that is not indented, whose row ``dR/dl = -1``
    stands alone and is solved at once. Returns the triplets ``(rows, columns, values)`` of the kept
    rows over the kept columns and over the dropped columns, rows and columns as kept and dropped
    indices, repeated positions to be summed. :func:`hedgehog.stiffness.compiled.jacobian_split` is
    the compiled twin (the same triplets in the same order).
    """
    nq = 3 * topology.n_particles
    rows, cols, vals = jacobian_entries(topology, ev, tangent)
    active = ev.active
    kept = np.full(nq + topology.n_spikes, -1)
    kept[:nq] = np.arange(nq)
    kept[nq + np.flatnonzero(active)] = nq + np.arange(int(np.count_nonzero(active)))
    dropped = np.full(nq + topology.n_spikes, -1)
    dropped[nq + np.flatnonzero(~active)] = np.arange(topology.n_spikes - int(np.count_nonzero(active)))
    r, ck, cd = kept[rows], kept[cols], dropped[cols]
    on_k = (r >= 0) & (ck >= 0)
    on_d = (r >= 0) & (cd >= 0)
    return (r[on_k], ck[on_k], vals[on_k]), (r[on_d], cd[on_d], vals[on_d])
