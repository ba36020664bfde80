"""The compiled frozen geometry, docs/model.md §1: directions, tips, probe lengths, enveloping radii.

The twin of :func:`hedgehog.geometry.polygon.frozen_geometry`: the same operations in the same
order (the rotations' cosines and sines come from numpy in both), so the arrays are equal bit
for bit; one pass over the spikes, particle by particle, in parallel when threads are active.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from hedgehog.compiled import pick, twins
from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.geometry.pool import Pool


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


def _geometry_body(center: np.ndarray, first: np.ndarray, cos_rotation: np.ndarray, sin_rotation: np.ndarray,
                   cos_angle: np.ndarray, sin_angle: np.ndarray, ref_length: np.ndarray,
                   plastic_strain: np.ndarray, length: np.ndarray, direction: np.ndarray, tip: np.ndarray,
                   probe: np.ndarray, radius: np.ndarray) -> None:
    for p in nb.prange(first.shape[0] - 1):
        radius[p] = particle_geometry(p, center, first, cos_rotation, sin_rotation, cos_angle, sin_angle,
                                      ref_length, plastic_strain, length, direction, tip, probe)


geometry_into = twins(_geometry_body)
geometry_serial = geometry_into[0]


def compiled_geometry(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                      angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                      ref_length: np.ndarray, plastic_strain: np.ndarray,
                      length: np.ndarray,
                      angle_trig: np.ndarray | tuple[np.ndarray, np.ndarray] | None = None,
                      pool: Pool | None = None) -> FrozenGeometry:
    """:func:`~hedgehog.geometry.polygon.frozen_geometry` in one compiled pass over the spikes.

    ``pool`` provides the (S,)-sized outputs (plain arrays without one).
    """
    ca, sa = angle_trig if angle_trig is not None else (np.cos(angle), np.sin(angle))
    cr, sr = np.cos(rotation), np.sin(rotation)
    s = len(angle)
    take = pool.take if pool is not None else np.empty
    direction, tip, probe = take((s, 2)), take((s, 2)), take(s)
    radius = np.empty(len(first) - 1)
    pick(geometry_into, s)(center, first, cr, sr, ca, sa, ref_length, plastic_strain, length, direction, tip,
                           probe, radius)
    return FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                          sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                          next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
