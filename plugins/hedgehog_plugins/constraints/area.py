"""Area-preservation constraints (issue 6, ``docs/isochoric.md``): plastic projection and internal pressure.

Both rest on the polygon area of docs/model.md §1,
``A(l) = 1/2 sum_j l_j l_{j+1} sin(g_j)`` with the cyclic gap ``g_j = alpha_{j+1} - alpha_j``,
which is quadratic in the spike lengths. Its gradient is
``dA/dl_i = 1/2 (l_{i+1} sin g_i + l_{i-1} sin g_{i-1})`` (m): the length of the
particle's boundary that spike ``i`` carries, projected normal to the spike.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

import attrs
import numpy as np

from hedgehog._validate import nonnegative_finite, positive_finite
from hedgehog.constraints import Constraint
from hedgehog.errors import ValidationError
from hedgehog.step import Adjustment

if TYPE_CHECKING:
    from hedgehog.constraints import ConstraintInput
    from hedgehog.simulation import Simulation
    from hedgehog.topology import Topology


def _grow(topo: Topology, length: np.ndarray, movable: np.ndarray, deficit: np.ndarray,
          upper: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The lengthening half of :func:`restore_area` (``deficit >= 0``)."""
    new = length.copy()
    mov = movable.copy()
    target = topo.polygon_areas(length) + deficit
    left = deficit.copy()
    while True:
        v = np.where(mov, topo.area_gradient(new), 0.0)
        vv = np.bincount(topo.owner, weights=v * v, minlength=topo.n_particles)
        q = np.bincount(topo.owner, weights=0.5 * v * v[topo.next_spike] * topo.sin_gap,
                        minlength=topo.n_particles)
        fix = (left > 0.0) & (vv > 0.0)
        if not fix.any():
            break
        t = np.zeros(topo.n_particles)
        t[fix] = 2.0 * left[fix] / (vv[fix] + np.sqrt(vv[fix] * vv[fix] + 4.0 * q[fix] * left[fix]))
        moved = fix[topo.owner] & mov
        trial = new.copy()
        trial[moved] = new[moved] + t[topo.owner[moved]] * v[moved]
        over = moved & (trial > upper) if upper is not None else np.zeros_like(moved)
        hit = np.zeros(topo.n_particles, dtype=bool)
        hit[topo.owner[over]] = True
        accept = moved & ~hit[topo.owner]
        new[accept] = trial[accept]
        if upper is not None:
            new[over] = np.maximum(upper[over], new[over])
        mov &= ~over
        left = np.where(fix & ~hit, 0.0, left)
        if not hit.any():
            break
        left = np.where(hit, np.maximum(target - topo.polygon_areas(new), 0.0), left)
    return new, left


def _shrink(topo: Topology, length: np.ndarray, movable: np.ndarray, surplus: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """The shortening half of :func:`restore_area` (``surplus >= 0`` to remove, m^2)."""
    v = np.where(movable, topo.area_gradient(length), 0.0)
    vv = np.bincount(topo.owner, weights=v * v, minlength=topo.n_particles)
    q = np.bincount(topo.owner, weights=0.5 * v * v[topo.next_spike] * topo.sin_gap,
                    minlength=topo.n_particles)
    disc = vv * vv - 4.0 * q * surplus
    fix = (surplus > 0.0) & (vv > 0.0) & (disc >= 0.0)
    t = np.zeros(topo.n_particles)
    t[fix] = 2.0 * surplus[fix] / (vv[fix] + np.sqrt(disc[fix]))
    trial = length - t[topo.owner] * v
    positive = np.bincount(topo.owner, weights=(trial <= 0.0).astype(float), minlength=topo.n_particles) == 0
    fix &= positive
    moved = fix[topo.owner] & movable
    new = length.copy()
    new[moved] = trial[moved]
    return new, np.where(fix, 0.0, surplus)


def restore_area(topo: Topology, length: np.ndarray, movable: np.ndarray, deficit: np.ndarray,
                 upper: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Move the ``movable`` spikes along ``dA/dl`` so each particle's area changes by ``deficit`` (m^2).

    With ``v = dA/dl`` restricted to the movable spikes, ``A(l + t v) - A(l) = t |v|^2 + t^2 Q(v)``
    with ``Q(v) = 1/2 sum_j v_j v_{j+1} sin g_j >= 0``. A deficit ``D > 0`` is gained by the
    smallest ``t > 0``, ``t = 2 D / (|v|^2 + sqrt(|v|^4 + 4 Q D))`` (the cancellation-free root);
    spikes this would carry past their bound ``upper`` (m) are set to the bound and the rest
    re-solved for what is still missing (an active-set loop over all particles at once; it
    ends after at most as many rounds as a particle has spikes). A surplus (``D < 0``) is
    removed by the ``t < 0`` of smallest magnitude, where one exists with every length > 0.
    Particles with ``D = 0`` or without a movable spike are left exactly as they are.

    Returns the new lengths (m) and the signed per-particle deficit left over (m^2): 0 where
    restored, the rest where the movable spikes reached their bounds or none could move.
    """
    new, left = _grow(topo, length, movable, np.maximum(deficit, 0.0), upper)
    if np.any(deficit < 0.0):
        new, rest = _shrink(topo, new, movable, np.maximum(-deficit, 0.0))
        left = left - rest
    return new, left


def growth_bound(trial: ConstraintInput, max_growth: float) -> np.ndarray:
    """(S,) largest length (m) a free spike may take in this trial.

    The crossing distance ``d`` where the spike has one (a detached spike may reach its
    edge, not pass it), else its probe length ``max(L, l_free)`` (nothing lies within it)
    plus ``max_growth L``: beyond the probe the step has not looked, so the growth into
    the unknown is capped (the next step's indentation strain is at most ``max_growth``).
    """
    d = trial.crossings.distance
    return np.where(np.isfinite(d), d, trial.geometry.probe_length + max_growth * trial.topology.ref_length)


def _free_lengths(trial: ConstraintInput, spikes: np.ndarray, new_length: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Trial lengths and plastic strains, ``new_length`` (m) the free and current length of ``spikes``.

    ``eps_p = 1 - l / L``; the laws' arrays are copied, not changed.
    """
    sp = trial.spikes
    eps_p = sp.plastic_strain.copy()
    length = sp.length.copy()
    eps_p[spikes] = 1.0 - new_length[spikes] / trial.topology.ref_length[spikes]
    length[spikes] = new_length[spikes]
    return length, eps_p


def _check_tolerance(instance: object, attribute: attrs.Attribute, value: float) -> None:
    nonnegative_finite(f"constraint.{attribute.name}", value)
    if value >= 1e-3:
        raise ValidationError(f"constraint.{attribute.name}", f"must be in [0, 1e-3), got {value!r}")


def _check_growth(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (value >= 0.0):
        raise ValidationError(f"constraint.{attribute.name}", f"must be >= 0 (inf allowed), got {value!r}")


@attrs.define(eq=False)
class PlasticAreaConstraint(Constraint):
    """Exact isochoric plastic flow: free spikes lengthen plastically until the area is back.

    After each step's spike update, a particle whose area has fallen below its initial
    value ``A0`` by ``D`` gets ``D`` back through the exact quadratic projection of
    :func:`restore_area` applied to its free spikes (those not indented and loaded this
    step, ``~trial.spikes.active``). The new length of a free spike becomes its free length,
    ``eps_p = 1 - l / L`` (negative where ``l > L``, docs/model.md §1). A particle with no
    free spike keeps its deficit, reported in :attr:`deficit`, and gets it back as soon
    as a spike frees up (the target stays ``A0``).

    Attributes:
        measure: ``"free"`` (default) conserves the stress-free area, lengths
            ``L (1 - eps_p)``: plastic flow is isochoric, elastic indentation is not
            (it compresses the area by about ``eps_y`` of the contacting spikes' share).
            ``"current"`` conserves the current polygon area (indented spikes at ``l = d``).
        tolerance: relative deficit ``|D| / A0`` below which a particle is left alone
            (dimensionless, [0, 1e-3)); 0 acts on any non-zero deficit.
        max_growth: per-step lengthening of a free spike beyond its probe length, in units
            of ``L`` (dimensionless, >= 0, ``inf`` for none); a detached spike never passes its
            crossing. What the bounds leave missing is carried to the next step.

    A surplus (area above ``A0``, which only the ``"current"`` measure meets, where an
    indented spike unloads elastically) is removed the same way by shortening free spikes.

    Run-time outputs (per particle, updated by every step):
        target: ``A0`` (m^2); deficit: signed area still missing after the step (m^2),
        non-zero only where no spike was free or the growth bounds stopped them;
        confined: the particle still misses area after the step.
    """

    measure: Literal["free", "current"] = attrs.field(default="free")
    tolerance: float = attrs.field(default=1e-12, converter=float, validator=_check_tolerance)
    max_growth: float = attrs.field(default=0.1, converter=float, validator=_check_growth)

    units: ClassVar[dict[str, str]] = {"measure": "", "tolerance": "1", "max_growth": "1"}

    target: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0))
    deficit: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0))
    confined: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0, dtype=bool))
    _topo: Topology | None = attrs.field(init=False, default=None)

    @measure.validator
    def _check_measure(self, attribute: attrs.Attribute, value: str) -> None:
        if value not in ("free", "current"):
            raise ValidationError("constraint.measure", f"must be 'free' or 'current', got {value!r}")

    def bind(self, sim: Simulation) -> None:
        self._topo = sim.topology
        self.target = (sim.free_area if self.measure == "free" else sim.area).copy()
        self.deficit = np.zeros(sim.n_particles)
        self.confined = np.zeros(sim.n_particles, dtype=bool)

    def adjust(self, trial: ConstraintInput) -> Adjustment:
        topo = self._topo
        if topo is None:
            raise ValidationError("constraint", "PlasticAreaConstraint used before bind(sim)")
        sp = trial.spikes
        length = topo.ref_length * (1.0 - sp.plastic_strain) if self.measure == "free" else sp.length.copy()
        deficit = self.target - topo.polygon_areas(length)
        deficit = np.where(np.abs(deficit) > self.tolerance * self.target, deficit, 0.0)
        free = ~sp.active
        new, left = restore_area(topo, length, free, deficit, growth_bound(trial, self.max_growth))
        changed = np.flatnonzero(free & (new != length))
        lengths, eps_p = _free_lengths(trial, changed, new)
        return Adjustment(length=lengths, plastic_strain=eps_p,
                          state={"deficit": left, "confined": left > 0.0})

    def commit(self, state: dict[str, np.ndarray]) -> None:
        self.deficit = state["deficit"]
        self.confined = state["confined"]

    def get_state(self) -> dict[str, np.ndarray | float]:
        """Target areas (m^2), deficits (m^2) and the confined flags, for a checkpoint."""
        return {"target": self.target.copy(), "deficit": self.deficit.copy(),
                "confined": self.confined.copy()}

    def set_state(self, state: dict[str, np.ndarray | float]) -> None:
        self.target = np.array(state["target"], dtype=float)
        self.deficit = np.array(state["deficit"], dtype=float)
        self.confined = np.array(state["confined"], dtype=bool)


def _check_modulus(instance: object, attribute: attrs.Attribute, value: float) -> None:
    positive_finite(f"constraint.{attribute.name}", value)


def _check_fraction(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (np.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValidationError(f"constraint.{attribute.name}", f"must be in [0, 1], got {value!r}")


@attrs.define(eq=False)
class PressureAreaConstraint(Constraint):
    """Internal pressure from the area deficit: a bulk modulus for every particle.

    With the current polygon area ``A`` (indented spikes at ``l = d``) and the initial
    area ``A0``, the particle carries the pressure ``p = K max(A0 - A, 0) / A0`` (Pa).

    1. Free spikes (``~trial.spikes.active``) are pushed out first: they lengthen plastically by
       the exact projection of :func:`restore_area`, removing the fraction ``relaxation``
       of the deficit (1: all of it; a free boundary carries no pressure in a quasi-static
       model). Their new length becomes their free length, ``eps_p = 1 - l / L``.
    2. The remaining deficit sets ``p``, which adds ``p dA/dl_i`` (N/m) to the force of
       each indented spike, i.e. the pressure on the spike's projected share of the
       boundary; it is the force of the potential ``U = K (A0 - A)^2 / (2 A0)``. It goes
       through the adjustment's ``spike_force``, so its reaction acts on the partner at the crossing point
       like any spike force (Newton's third law and the moment balance hold exactly).

    A fully confined particle thus resists further compression with ``K`` instead of
    losing area. Limits: an explicit step is stable only while the pressure stiffness
    ``K (dA/dl)^2 / A0`` per spike stays of the order of the spike stiffness ``E A / L``
    (``kappa`` of docs/model.md §5); the pressure is never tensile.

    Attributes:
        bulk_modulus: ``K`` (Pa, > 0).
        relaxation: fraction of the deficit the free spikes remove per step ([0, 1]).
        max_growth: per-step lengthening of a free spike beyond its probe length (units of
            ``L``, >= 0), as in :class:`PlasticAreaConstraint`.

    A surplus is removed by shortening free spikes (step 1 with the sign reversed).

    Run-time outputs (per particle): target ``A0`` (m^2), pressure ``p`` (Pa), signed deficit
    ``A0 - A`` left after step 1 (m^2), energy ``sum U`` (J per unit depth).
    """

    bulk_modulus: float = attrs.field(converter=float, validator=_check_modulus)
    relaxation: float = attrs.field(default=1.0, converter=float, validator=_check_fraction)
    max_growth: float = attrs.field(default=0.1, converter=float, validator=_check_growth)

    units: ClassVar[dict[str, str]] = {"bulk_modulus": "Pa", "relaxation": "1", "max_growth": "1"}

    target: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0))
    pressure: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0))
    deficit: np.ndarray = attrs.field(init=False, factory=lambda: np.empty(0))
    energy: float = attrs.field(init=False, default=0.0)
    _topo: Topology | None = attrs.field(init=False, default=None)

    def bind(self, sim: Simulation) -> None:
        self._topo = sim.topology
        self.target = sim.area.copy()
        self.pressure = np.zeros(sim.n_particles)
        self.deficit = np.zeros(sim.n_particles)

    def adjust(self, trial: ConstraintInput) -> Adjustment:
        topo = self._topo
        if topo is None:
            raise ValidationError("constraint", "PressureAreaConstraint used before bind(sim)")
        sp = trial.spikes
        length = sp.length
        lengths, eps_p = None, None
        deficit = self.target - topo.polygon_areas(length)
        free = ~sp.active
        if self.relaxation > 0.0:
            new, _ = restore_area(topo, length, free, self.relaxation * deficit,
                                  growth_bound(trial, self.max_growth))
            changed = np.flatnonzero(free & (new != length))
            lengths, eps_p = _free_lengths(trial, changed, new)
            length = new
            deficit = self.target - topo.polygon_areas(length)
        p = self.bulk_modulus * np.maximum(deficit, 0.0) / self.target
        loaded = sp.active & (sp.force > 0.0) & (p[topo.owner] > 0.0)
        extra = np.zeros(topo.n_spikes)
        extra[loaded] = p[topo.owner[loaded]] * topo.area_gradient(length)[loaded]
        return Adjustment(length=lengths, plastic_strain=eps_p, spike_force=extra,
                          state={"pressure": p, "deficit": deficit,
                                 "energy": float(np.sum(0.5 * p * np.maximum(deficit, 0.0)))})

    def commit(self, state: dict[str, np.ndarray | float]) -> None:
        self.pressure = np.asarray(state["pressure"])
        self.deficit = np.asarray(state["deficit"])
        self.energy = float(state["energy"])

    def get_state(self) -> dict[str, np.ndarray | float]:
        """Target areas (m^2), pressures (Pa), deficits (m^2) and the energy (J/m), for a checkpoint."""
        return {"target": self.target.copy(), "pressure": self.pressure.copy(),
                "deficit": self.deficit.copy(), "energy": float(self.energy)}

    def set_state(self, state: dict[str, np.ndarray | float]) -> None:
        self.target = np.array(state["target"], dtype=float)
        self.pressure = np.array(state["pressure"], dtype=float)
        self.deficit = np.array(state["deficit"], dtype=float)
        self.energy = float(state["energy"])


__all__ = ["PlasticAreaConstraint", "PressureAreaConstraint", "growth_bound", "restore_area"]
