"""Stress measures of a packing: the Love-Weber stress of every particle and its boundary counterpart.

The contact forces are those of the last committed evaluation (docs/model.md §2.4): a spike
``i`` of particle ``a`` with force ``f_i > 0`` touches a partner ``b`` or a wall at the
crossing point ``X_i``, and exerts on it the contact force ``F_i = f_i u_i`` (N/m), while
``a`` receives ``-F_i``. Both act on one line through ``c_a`` and ``X_i`` (so the force on
``a`` has no moment about ``c_a``, as §2.4 says) and, for the stress, at the one point
``X_i``. With friction (docs/model.md §7.3) the spike also carries ``F_t t`` on ``a`` and
``-F_t t`` on ``b``, at ``X_i``: :func:`spike_contact_force` includes it in ``F_i``, and
everything below is written for any ``F_i``.

Love-Weber particle stress (Pa; tension positive, the continuum sign)::

    sigma_p = (1 / A_p) sum_{c on p} (X_c - c_p) (x) F_c^p

over every contact force ``F_c^p`` acting on ``p`` at ``X_c`` (its own spikes' ``-F_i``
and the partners' ``+F_j``), ``A_p`` the polygon area of docs/model.md §1, ``(x)`` the
dyadic product (``[i, j] = (X - c)_i F_j``). Summed over the particles, the forces between
particles cancel pairwise (equal, opposite, at one point), which leaves the boundary::

    sum_p A_p sigma_p + sum_p c_p (x) F_p = - sum_{wall contacts} X_i (x) F_i

with ``F_p`` the particle's net contact force; the second term vanishes at equilibrium
(docs/model.md §6). :func:`boundary_moment` is the right-hand side, the "stress times area"
the walls impose. The centres ``c_p`` are the caller's (the writer uses the committed ones
shown in its frame): the identity holds for any ``c_p``, and moving ``c_p`` by ``dc``
changes ``A_p sigma_p`` by ``-dc (x) F_p``, zero at equilibrium too.

Scalars of a stress (docs/output.md), both invariants of the plane: the pressure
``p = -(sigma_xx + sigma_yy) / 2`` (compression positive) and the von Mises stress
``sqrt(3 J2)`` of the in-plane deviator ``s = sym(sigma) - (tr sigma / 2) I``,
``J2 = s:s / 2``, i.e. ``sqrt(3) tau_max`` with ``tau_max = sqrt(((sxx - syy) / 2)^2 + sxy^2)``
the largest in-plane shear stress: zero under an in-plane hydrostatic load whatever its
magnitude, ``sqrt(3)/2 s`` under a uniaxial one ``s``. (The model has no ``sigma_zz``: the
plane-stress formula with ``sigma_zz = 0`` would count an in-plane pressure as shear.) The
skew part of ``A_p sigma_p`` is the moment of the contact forces about ``c_p``
(``[0, 1] - [1, 0]``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


@attrs.frozen(eq=False)
class Contacts:
    """The loaded spike contacts of the last evaluation, one entry per spike carrying force."""

    spike: np.ndarray    #: (K,) int64 spike index i
    owner: np.ndarray    #: (K,) int64 particle a owning the spike
    partner: np.ndarray  #: (K,) int64 particle b whose edge the spike touches, or -1
    wall: np.ndarray     #: (K,) int64 wall the spike touches, or -1
    point: np.ndarray    #: (K, 2) contact point X_i (m)
    force: np.ndarray    #: (K, 2) F_i, the force the spike exerts on b or the wall (N/m); a gets -F_i

    def __len__(self) -> int:
        return len(self.spike)


def spike_directions(sim: Simulation) -> np.ndarray:
    """(S, 2) the unit directions ``u_i`` the last evaluation assembled its forces with.

    Those of the committed rotations before the first step (or right after a restore, when
    no evaluation is kept: exact again after the next step).
    """
    return sim.last.geometry.direction if sim.last is not None else sim.state.direction


def spike_contact_force(sim: Simulation) -> np.ndarray:
    """(S, 2) force each spike exerts on what it touches (N/m): ``F_i = f_i u_i - F_t t`` (§2.4, §7.3).

    ``F_t t`` is the friction the spike's owner receives (0 without friction); 0 if free.
    """
    f = sim.state.force
    out = np.where((f > 0.0)[:, None], f[:, None] * spike_directions(sim), 0.0)
    fr = sim.last.friction if sim.last is not None else None
    if fr is not None:
        out = out - fr.force[:, None] * fr.tangent
    return out


def contacts(sim: Simulation) -> Contacts:
    """The contacts of the committed state: spikes with ``f > 0`` bound to a partner or a wall."""
    s = sim.state
    on = np.flatnonzero((s.force > 0.0) & ((s.partner >= 0) | (s.wall >= 0)))
    return Contacts(spike=on, owner=s.owner[on], partner=s.partner[on], wall=s.wall[on],
                    point=s.contact_point[on], force=spike_contact_force(sim)[on])


def _scatter(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``out[k] = sum of values[j] with index[j] == k`` for (K, ...) values; shape (n, ...)."""
    flat = values.reshape(len(values), int(np.prod(values.shape[1:])))
    out = np.empty((n, flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.bincount(index, weights=flat[:, c], minlength=n)
    return out.reshape((n, *values.shape[1:]))


def _on_particles(c: Contacts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every contact force acting on a particle: (particle, point X (m), force (N/m)).

    The owner's ``-F_i`` and, where the partner is a particle, the partner's ``+F_i``, both at ``X_i``.
    """
    to_b = c.partner >= 0
    particle = np.concatenate([c.owner, c.partner[to_b]])
    point = np.concatenate([c.point, c.point[to_b]])
    force = np.concatenate([-c.force, c.force[to_b]])
    return particle, point, force


def contact_force(c: Contacts, n: int) -> np.ndarray:
    """(n, 2) net contact force ``F_p`` on every particle (N/m): the sum of its contacts' forces."""
    particle, _, force = _on_particles(c)
    return _scatter(particle, force, n)


def first_moment(c: Contacts, center: np.ndarray) -> np.ndarray:
    """(N, 2, 2) ``A_p sigma_p = sum_c (X_c - c_p) (x) F_c^p`` (N = Pa m^2) about ``center`` (m)."""
    particle, point, force = _on_particles(c)
    arm = point - center[particle]
    return _scatter(particle, arm[:, :, None] * force[:, None, :], len(center))


def particle_stress(c: Contacts, center: np.ndarray, area: np.ndarray) -> np.ndarray:
    """(N, 2, 2) Love-Weber stress ``sigma_p`` (Pa): :func:`first_moment` over the areas ``A_p`` (m^2)."""
    return first_moment(c, center) / area[:, None, None]


def boundary_moment(c: Contacts) -> np.ndarray:
    """(2, 2) ``- sum over wall contacts of X_i (x) F_i`` (N): what the walls impose on the packing.

    Equal to ``sum_p A_p sigma_p + sum_p c_p (x) F_p`` (module docstring).
    """
    w = c.wall >= 0
    return -np.einsum("ki,kj->ij", c.point[w], c.force[w])


def pressure(sigma: np.ndarray) -> np.ndarray:
    """(...) mean compressive stress ``-(sigma_xx + sigma_yy) / 2`` (Pa) of (..., 2, 2) stresses."""
    return -0.5 * (sigma[..., 0, 0] + sigma[..., 1, 1])


def von_mises(sigma: np.ndarray) -> np.ndarray:
    """(...) von Mises stress ``sqrt(3 J2)`` (Pa) of the in-plane deviator of (..., 2, 2) stresses.

    ``sqrt(3) sqrt(((sxx - syy) / 2)^2 + sxy^2)`` with ``sxy = (sigma_xy + sigma_yx) / 2``:
    ``sqrt(3)`` times the largest in-plane shear stress (module docstring).
    """
    half_diff = 0.5 * (sigma[..., 0, 0] - sigma[..., 1, 1])
    sxy = 0.5 * (sigma[..., 0, 1] + sigma[..., 1, 0])
    return np.sqrt(3.0) * np.hypot(half_diff, sxy)


def coordination(c: Contacts, n: int, n_walls: int) -> np.ndarray:
    """(n,) int32 number of distinct neighbours (particles and walls) each particle touches.

    A neighbour counts once however many spikes, of either particle, carry force between them.
    """
    to_b = c.partner >= 0
    a = np.concatenate([c.owner[to_b], c.partner[to_b], c.owner[~to_b]])
    other = np.concatenate([c.partner[to_b], c.owner[to_b], n + c.wall[~to_b]])
    pairs = np.unique(a * (n + n_walls) + other)
    return np.bincount(pairs // (n + n_walls), minlength=n).astype(np.int32)


def contact_count(c: Contacts, n: int) -> np.ndarray:
    """(n,) int32 number of loaded spike contacts acting on each particle (its spikes and its partners')."""
    particle, _, _ = _on_particles(c)
    return np.bincount(particle, minlength=n).astype(np.int32)
