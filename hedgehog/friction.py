"""Coulomb friction at spike contacts, with history per spike (docs/model.md §7).

A spike ``i`` of ``a`` bound at ``X`` to the edge ``T_j T_{j+1}`` of ``b`` (or to a wall) uses
that edge's unit tangent ``t`` (from ``T_j`` to ``T_{j+1}``, or the wall's direction ``p0 -> p1``)
and normal ``n``; its axial force ``f u`` is unchanged and its normal part is
``N = f |u . n|``. The spike keeps a tangential elastic displacement ``xi`` (m): over a step
(or from the committed state to a trial), ``xi += dS``, the displacement of ``a``'s material
point at ``X`` relative to ``b``'s (rigid motions of both particles, or the wall's
translation) projected on ``t``. Trial ``F_t = -k_t xi``; where ``|F_t| > mu N`` the contact
slips: ``F_t = -mu N sign(xi)`` and ``xi = mu N sign(xi) / k_t`` (Cundall and Strack 1979).
``xi`` restarts from 0 when the spike was not bound (loaded) or bound to another partner
(particle or wall) before; when only the edge of the same partner changed, ``xi`` carries
over. ``F_t t`` acts on ``a`` at ``X`` and ``-F_t t`` on ``b`` (or the wall) at ``X``: equal,
opposite, on one point, so Newton's third law and the moment balance stay exact.

**Choices** (docs/model.md §7 leaves them open): ``k_t = stiffness_ratio E A / L`` with
``E`` the spike law's Young's modulus (default ratio 0.5); ``dS`` from the exact rigid motions
(no small-rotation approximation); the dissipated friction work is ``sum mu N |slip|``, the
slipped part of ``xi`` (J per unit depth).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import attrs
import numpy as np

from hedgehog.errors import ValidationError

if TYPE_CHECKING:
    from hedgehog.boundary import Boundary
    from hedgehog.geometry.narrowphase import Crossings
    from hedgehog.geometry.polygon import FrozenGeometry
    from hedgehog.state import Configuration, State
    from hedgehog.topology import Topology


def _coefficient(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValidationError(field, f"must be a number >= 0 (a friction coefficient), got {value!r}")
    v = float(value)
    if not (np.isfinite(v) and v >= 0.0):
        raise ValidationError(field, f"must be a finite number >= 0, got {value!r}")
    return v


def _matrix(value: Any) -> tuple[tuple[float, ...], ...]:
    """``mu`` between particles: a number, or a symmetric matrix (list of lists) per pair of materials."""
    if isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool):
        return ((_coefficient("friction.particle", value),),)
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        raise ValidationError("friction.particle",
                              f"must be a number >= 0 or a square matrix of them (one row "
                                                   f"per material), got {value!r}")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, Sequence) or isinstance(row, str) or len(row) != len(value):
            raise ValidationError(f"friction.particle[{i}]",
                                  f"must be a row of {len(value)} numbers, got {row!r}")
        rows.append(tuple(_coefficient(f"friction.particle[{i}][{j}]", x) for j, x in enumerate(row)))
    for i, row in enumerate(rows):
        for j, x in enumerate(row):
            if x != rows[j][i]:
                raise ValidationError(f"friction.particle[{i}][{j}]",
                                      f"is {x:g} but [{j}][{i}] is {rows[j][i]:g}: mu between two materials "
                                      "is one number (the matrix must be symmetric)")
    return tuple(rows)


def _walls(value: Mapping[str, Any]) -> Mapping[str, float]:
    if not isinstance(value, Mapping):
        raise ValidationError("friction.walls",
                              f"must be a table of wall names to coefficients, got {value!r}")
    return {str(k): _coefficient(f"friction.walls.{k}", v) for k, v in value.items()}


def _ratio(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (np.isfinite(value) and value > 0.0):
        raise ValidationError(f"friction.{attribute.name}", f"must be a finite number > 0, got {value!r}")


@attrs.frozen
class Friction:  # type: ignore[no-untyped-def]
    """Coulomb friction parameters (docs/model.md §7).

    Attributes:
        particle: ``mu`` between particles (dimensionless); with several materials a symmetric
            matrix, ``particle[i][j]`` between materials ``i`` and ``j``.
        wall: ``mu_wall`` of every wall (dimensionless).
        walls: per-wall ``mu_wall`` by wall name, overriding ``wall``.
        stiffness_ratio: ``k_t`` over the spike's axial stiffness ``E A / L`` (dimensionless, > 0).
    """

    particle: tuple[tuple[float, ...], ...] = attrs.field(default=0.0, converter=_matrix)
    wall: float = attrs.field(default=0.0, converter=lambda v: _coefficient("friction.wall", v))  # type: ignore[var-annotated]
    walls: Mapping[str, float] = attrs.field(factory=dict, converter=_walls)
    stiffness_ratio: float = attrs.field(default=0.5, converter=float, validator=_ratio)

    units: ClassVar[dict[str, str]] = {"particle": "1", "wall": "1", "walls": "1", "stiffness_ratio": "1"}

    @property
    def frictionless(self) -> bool:
        """Every coefficient is 0: the model of docs/model.md §2-6 exactly (the builder then drops
        friction)."""
        return (all(x == 0.0 for row in self.particle for x in row) and self.wall == 0.0
                and all(v == 0.0 for v in self.walls.values()))

    def bind(self, topology: Topology, boundary: Boundary, material: np.ndarray,
             stiffness: np.ndarray) -> FrictionModel:
        """The per-spike arrays of a simulation: ``material`` (N,) of each particle, ``stiffness``
        (S,) E A / L."""
        mu = np.asarray(self.particle, dtype=float)
        m = np.asarray(material, dtype=np.int64)
        if len(m) and (m.min() < 0 or (mu.shape[0] > 1 and m.max() >= mu.shape[0])):
            raise ValidationError("friction.particle", f"has {mu.shape[0]} rows but particles use materials "
                                                       f"0-{int(m.max())}: give one row per material")
        for name in self.walls:
            if name not in boundary.names:
                raise ValidationError(f"friction.walls.{name}", f"names no wall (walls: {boundary.names})")
        wall_mu = np.array([self.walls.get(name, self.wall) for name in boundary.names], dtype=float)
        return FrictionModel(mu=mu if mu.shape[0] > 1 else np.full((1, 1), mu[0, 0]),
                             material=m if mu.shape[0] > 1 else np.zeros(len(m), dtype=np.int64),
                             wall_mu=wall_mu, k_t=self.stiffness_ratio * np.asarray(stiffness, dtype=float))


@attrs.frozen(eq=False)
class FrictionUpdate:
    """The trial friction state of every spike (docs/model.md §7)."""

    xi: np.ndarray          #: (S,) new tangential displacement (m); 0 for spikes not bound
    force: np.ndarray       #: (S,) tangential force F_t along t (N/m): on the owner ``F_t t``
    tangent: np.ndarray     #: (S, 2) unit tangent t of the crossed edge or wall (0 where not bound)
    slip: np.ndarray        #: (S,) bool: the contact slips (|k_t xi_trial| > mu N)
    work: float             #: friction work dissipated by the trial, sum mu N |slip| (J per unit depth)


@attrs.frozen(eq=False)
class FrictionModel:
    """Friction bound to one simulation: per-spike ``k_t``, per-pair and per-wall ``mu``."""

    mu: np.ndarray        #: (M, M) mu between materials
    material: np.ndarray  #: (N,) material of each particle
    wall_mu: np.ndarray   #: (W,) mu of each wall
    k_t: np.ndarray       #: (S,) tangential stiffness (N/m per m)

    def evaluate(self, topology: Topology, geometry: FrozenGeometry, crossings: Crossings, f: np.ndarray,
                 cfg: Configuration, state: State) -> FrictionUpdate:
        """The trial at ``cfg``: slip and stick of every loaded spike from the committed ``state``.

        ``f`` (S,) are the final axial spike forces (N/m); the relative displacement is taken
        from the configuration of the committed evaluation (``state.ref_*``) to ``cfg``.
        """
        t, cr = topology, crossings
        s = t.n_spikes
        xi = np.zeros(s)
        force = np.zeros(s)
        tangent = np.zeros((s, 2))
        slip = np.zeros(s, dtype=bool)
        bound = np.flatnonzero((f > 0.0) & ((cr.partner >= 0) | (cr.wall >= 0)))
        if not len(bound):
            return FrictionUpdate(xi=xi, force=force, tangent=tangent, slip=slip, work=0.0)
        a = t.owner[bound]
        b = cr.partner[bound]
        w = cr.wall[bound]
        on_b = b >= 0
        bb = np.maximum(b, 0)
        ww = np.maximum(w, 0)
        e = cr.edge[bound]
        ee = np.maximum(e, 0)
        walls = len(cfg.wall_p0) > 0
        t1 = np.where(on_b[:, None], geometry.tip[ee], cfg.wall_p0[ww] if walls else 0.0)
        t2 = np.where(on_b[:, None], geometry.tip[t.next_spike[ee]], cfg.wall_p1[ww] if walls else 0.0)
        tv = t2 - t1
        tv /= np.hypot(tv[:, 0], tv[:, 1])[:, None]
        u = geometry.direction[bound]
        normal = np.abs(u[:, 0] * tv[:, 1] - u[:, 1] * tv[:, 0])
        n_force = f[bound] * normal
        x = cr.point[bound]
        rel = _displacement(x, a, cfg, state) - np.where(on_b[:, None], _displacement(x, bb, cfg, state),
                                                         _wall_shift(ww, cfg, state))
        ds = rel[:, 0] * tv[:, 0] + rel[:, 1] * tv[:, 1]
        same = np.where(on_b, state.partner[bound] == b, state.wall[bound] == w) & (state.force[bound] > 0.0)
        trial = np.where(same, state.xi[bound], 0.0) + ds
        mu = self.mu[self.material[a], self.material[bb]]
        if len(self.wall_mu):
            mu = np.where(on_b, mu, self.wall_mu[ww])
        k = self.k_t[bound]
        limit = mu * n_force
        slips = k * np.abs(trial) > limit
        new = np.where(slips, np.sign(trial) * limit / k, trial)
        xi[bound] = new
        force[bound] = -k * new
        tangent[bound] = tv
        slip[bound] = slips
        work = float(np.sum(limit * np.abs(trial - new)))
        return FrictionUpdate(xi=xi, force=force, tangent=tangent, slip=slip, work=work)


def _displacement(x: np.ndarray, p: np.ndarray, cfg: Configuration, state: State) -> np.ndarray:
    """(K, 2) how far the material point of particle ``p[k]`` now at ``x[k]`` moved since the committed
    evaluation's configuration: ``x - (c_ref + R(phi_ref - phi) (x - c))`` (m), an exact rigid motion."""
    c, c0 = cfg.center[p], state.ref_center[p]
    turn = state.ref_rotation[p] - cfg.rotation[p]
    cs, sn = np.cos(turn), np.sin(turn)
    r = x - c
    back = np.column_stack([cs * r[:, 0] - sn * r[:, 1], sn * r[:, 0] + cs * r[:, 1]])
    return x - (c0 + back)


def _wall_shift(w: np.ndarray, cfg: Configuration, state: State) -> np.ndarray:
    """(K, 2) how far walls ``w`` moved since the committed evaluation's configuration (m)."""
    if not len(cfg.wall_p0):
        return np.zeros((len(w), 2))
    return cfg.wall_p0[w] - state.ref_wall_p0[w]


__all__ = ["Friction", "FrictionModel", "FrictionUpdate"]
