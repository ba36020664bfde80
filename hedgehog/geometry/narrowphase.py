"""Spike-edge narrow phase: the binding crossing of every spike (docs/model.md §2.2).

For every candidate pair, in both roles, each spike of the spike owner ``a``
(the segment from its probe tip ``s1 = c_a + l_probe u`` to its centre
``s2 = c_a``) is tested against edges ``e1 = T_j``, ``e2 = T_{j+1}`` of the edge
owner ``b`` by the paper's eq. (3). A crossing needs ``0 <= theta_b < 1`` and
``0 < theta_a <= 1``; it lies at ``d = (1 - theta_a) l_probe`` from ``c_a`` at
the point ``X`` of eq. (5). Each spike keeps the crossing with the smallest
``d`` over all partners and walls.

Two prunings never change the result, only the number of tests:

* a spike is tested against ``b`` only where it enters ``b``'s enveloping
  circle (all of ``b``'s edges lie inside it);
* with ``sector=True`` only the edges of ``b`` whose angular sector, seen from
  ``c_b``, meets the angular span of the part of the spike inside the circle
  (edge ``j`` lies in the cone between the rays of spikes ``j`` and ``j+1``).
"""

from __future__ import annotations

import attrs
import numpy as np

from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.geometry.segments import cross2, ragged_arange

TWO_PI = 2.0 * np.pi
_ANGLE_PAD = 1e-9
_RADIUS_PAD = 1e-9


@attrs.frozen(eq=False)
class Crossings:
    """The binding crossing of every spike (``inf`` / ``-1`` where the spike crosses nothing).

    ``point`` is given, or (compiled detection) computed on first use from the distances and
    the frozen geometry, ``X = c + d u`` as the reference computes it: most evaluations never
    read it, and not writing it saves memory traffic of the narrow phase.
    """

    distance: np.ndarray  #: (S,) d, distance from the spike's centre to the crossing (m)
    partner: np.ndarray   #: (S,) edge-owning particle, or -1
    wall: np.ndarray      #: (S,) wall, or -1
    edge: np.ndarray      #: (S,) crossed edge of the partner (the spike index of its first vertex), or -1
    _point: np.ndarray | None = attrs.field(alias="point")  #: (S, 2) crossing points, or None: from geometry
    n_tests: int = 0      #: spike-edge tests evaluated (for benchmarks)
    #: the candidate partners of every particle and which spikes bind each (compiled detection
    #: only; the compiled assembly gathers a particle's received forces from them), else None
    lists: PartnerLists | None = None
    #: the frozen geometry the crossings were found in (to compute ``point`` when not given)
    geometry: FrozenGeometry | None = attrs.field(default=None, repr=False)

    @property
    def point(self) -> np.ndarray:
        """(S, 2) crossing point X (m) of every spike, ``c + d u``; NaN where none."""
        if self._point is None:
            g = self.geometry
            d = self.distance
            hit = np.isfinite(d)
            p = np.full((len(d), 2), np.nan)
            p[hit] = g.center[g.owner[hit]] + d[hit, None] * g.direction[hit]  # type: ignore[union-attr]
            object.__setattr__(self, "_point", p)
        return self._point  # type: ignore[return-value]


@attrs.frozen(eq=False)
class PartnerLists:
    """Every particle's candidate partners (both roles of each pair, ascending), and which one a spike binds.

    Slot ``k`` in ``first[a]:first[a+1]`` names the partner ``partner[k]``; ``mirror[k]`` is the slot
    of the same pair in the partner's list; ``slot[i]`` is the slot (in its particle's list) of
    the partner spike ``i`` binds, -1 for a spike bound to a wall or to nothing.
    """

    first: np.ndarray    #: (N + 1,) int64 offsets
    partner: np.ndarray  #: (L,) int64
    mirror: np.ndarray   #: (L,) int64
    slot: np.ndarray     #: (S,) int64


def _solve(s1: np.ndarray, s2: np.ndarray, e1: np.ndarray, e2: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve eq. (3): ``s1 + theta_a (s2 - s1) = e1 + theta_b (e2 - e1)``; returns theta_a, theta_b, ok."""
    r = s2 - s1
    s = e2 - e1
    w = e1 - s1
    denom = cross2(r, s)
    ok = denom != 0.0
    safe = np.where(ok, denom, 1.0)
    theta_a = cross2(w, s) / safe
    theta_b = cross2(w, r) / safe
    ok &= (theta_b >= 0.0) & (theta_b < 1.0) & (theta_a > 0.0) & (theta_a <= 1.0)
    return theta_a, theta_b, ok


def _spikes_entering(g: FrozenGeometry, a: np.ndarray, b: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Spikes of ``a`` that enter ``b``'s enveloping circle: (spike, b, t_in, t_out) along the spike."""
    spike, row = ragged_arange(g.first[a], g.count[a])
    bb = b[row]
    u = g.direction[spike]
    w = g.center[a[row]] - g.center[bb]
    wu = np.einsum("ij,ij->i", w, u)
    rb = g.radius[bb] * (1.0 + _RADIUS_PAD)
    disc = wu * wu - (np.einsum("ij,ij->i", w, w) - rb * rb)
    hit = disc >= 0.0
    root = np.sqrt(np.where(hit, disc, 0.0))
    t_in = np.maximum(-wu - root, 0.0)
    t_out = np.minimum(-wu + root, g.probe_length[spike])
    keep = hit & (t_in <= t_out)
    return spike[keep], bb[keep], t_in[keep], t_out[keep]


def _edge_ranges(g: FrozenGeometry, spike: np.ndarray, b: np.ndarray, t_in: np.ndarray,
                 t_out: np.ndarray, sector: bool) -> tuple[np.ndarray, np.ndarray]:
    """First edge (local index in b) and number of edges of b each spike may cross."""
    nb = g.count[b]
    if not sector:
        return np.zeros_like(nb), nb
    ca = g.center[g.owner[spike]]
    cb = g.center[b]
    u = g.direction[spike]
    v0 = ca + t_in[:, None] * u - cb
    v1 = ca + t_out[:, None] * u - cb
    ang0 = np.arctan2(v0[:, 1], v0[:, 0])
    dtheta = np.arctan2(cross2(v0, v1), np.einsum("ij,ij->i", v0, v1))
    lo = np.mod(ang0 + np.minimum(dtheta, 0.0) - g.rotation[b] - _ANGLE_PAD, TWO_PI)
    span = np.abs(dtheta) + 2.0 * _ANGLE_PAD
    # A spike line through (or next to) c_b subtends about pi: test every edge.
    near = np.abs(cross2(v0, u)) <= 1e-12 * g.radius[b]
    fb = g.first[b]
    base = b * (2.0 * TWO_PI)
    j_lo = np.searchsorted(g.sector_key, base + lo, side="right") - 1 - fb
    j_lo = np.where(j_lo < 0, nb - 1, j_lo)
    hi = lo + span
    wrap = hi >= TWO_PI
    hi = np.where(wrap, hi - TWO_PI, hi)
    j_hi = np.searchsorted(g.sector_key, base + hi, side="right") - 1 - fb
    j_hi = np.where(j_hi < 0, nb - 1, j_hi)
    count = np.mod(j_hi - j_lo, nb) + 1
    # Both ends in one sector but the span wrapped around the whole particle cannot happen
    # (span < pi + pad); a span that starts and ends in the same sector covers one edge.
    count = np.where(near, nb, count)
    j_lo = np.where(near, 0, j_lo)
    return j_lo, count


def binding_crossings(g: FrozenGeometry, pairs: np.ndarray, wall_pairs: np.ndarray,
                      wall_p0: np.ndarray, wall_p1: np.ndarray, *, sector: bool = True) -> Crossings:
    """Binding crossing of every spike over all candidate pairs (both roles) and walls."""
    n_spikes = len(g.angle)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])

    spike, bb, t_in, t_out = _spikes_entering(g, a, b)
    j_lo, count = _edge_ranges(g, spike, bb, t_in, t_out, sector)
    k, row = ragged_arange(np.zeros_like(count), count)
    sp = spike[row]
    eb = bb[row]
    nb = g.count[eb]
    edge = g.first[eb] + np.mod(j_lo[row] + k, nb)
    s1 = g.center[g.owner[sp]] + g.probe_length[sp, None] * g.direction[sp]
    s2 = g.center[g.owner[sp]]
    theta_a, _, ok = _solve(s1, s2, g.tip[edge], g.tip[g.next_spike[edge]])
    n_tests = len(sp)

    cand_spike = [sp[ok]]
    cand_theta = [theta_a[ok]]
    cand_partner = [eb[ok]]
    cand_wall = [np.full(int(ok.sum()), -1, dtype=np.int64)]
    cand_edge = [edge[ok]]

    if len(wall_pairs):
        wall_pairs = np.asarray(wall_pairs, dtype=np.int64).reshape(-1, 2)
        wsp, wrow = ragged_arange(g.first[wall_pairs[:, 0]], g.count[wall_pairs[:, 0]])
        wid = wall_pairs[wrow, 1]
        ws1 = g.center[g.owner[wsp]] + g.probe_length[wsp, None] * g.direction[wsp]
        ws2 = g.center[g.owner[wsp]]
        wtheta, _, wok = _solve(ws1, ws2, wall_p0[wid], wall_p1[wid])
        n_tests += len(wsp)
        cand_spike.append(wsp[wok])
        cand_theta.append(wtheta[wok])
        cand_partner.append(np.full(int(wok.sum()), -1, dtype=np.int64))
        cand_wall.append(wid[wok])
        cand_edge.append(np.full(int(wok.sum()), -1, dtype=np.int64))

    c_spike = np.concatenate(cand_spike)
    c_theta = np.concatenate(cand_theta)
    c_partner = np.concatenate(cand_partner)
    c_wall = np.concatenate(cand_wall)
    c_edge = np.concatenate(cand_edge)
    c_dist = (1.0 - c_theta) * g.probe_length[c_spike]

    distance = np.full(n_spikes, np.inf)
    partner = np.full(n_spikes, -1, dtype=np.int64)
    wall = np.full(n_spikes, -1, dtype=np.int64)
    edge_out = np.full(n_spikes, -1, dtype=np.int64)
    point = np.full((n_spikes, 2), np.nan)
    if len(c_spike):
        order = np.lexsort((c_dist, c_spike))
        first = np.ones(len(order), dtype=bool)
        first[1:] = c_spike[order[1:]] != c_spike[order[:-1]]
        best = order[first]
        s = c_spike[best]
        distance[s] = c_dist[best]
        partner[s] = c_partner[best]
        wall[s] = c_wall[best]
        edge_out[s] = c_edge[best]
        point[s] = g.center[g.owner[s]] + distance[s, None] * g.direction[s]
    return Crossings(distance=distance, partner=partner, wall=wall, edge=edge_out, point=point,
                     n_tests=n_tests)
