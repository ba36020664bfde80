"""The spike update, docs/model.md §2 step 3: every law group evaluated as a trial from the committed state.

A spike with a binding crossing at distance ``d`` has the total strain ``eps = (L - d) / L``.
If ``eps <= eps_p`` it does not reach the edge (no force, state kept, ``l = l_free``:
force-less detachment); otherwise its law maps ``eps`` to a stress ``s`` and a new state,
the force is ``f = A s`` and the spike is indented, ``l = d``. A spike without a crossing
is free: zero force, ``l = l_free``, its law state evolving as the law says for zero stress
(:meth:`SpikeLaw.relax`). Nothing here writes the simulation's state: :meth:`LawUpdate.evaluate`
returns the new plastic strains and law states, and the simulation commits them.

The per-spike bookkeeping (strains, merging the laws' results, forces, work) runs in
compiled kernels (:mod:`hedgehog.geometry.kernels`) for both backends: it is elementwise
and sums in spike order, so its results do not depend on the backend.
"""

from __future__ import annotations

from collections.abc import Sequence

import attrs
import numpy as np

from hedgehog.laws import SpikeLaw, kernels
from hedgehog.step import SpikeUpdate
from hedgehog.topology import Topology

#: Law groups of at least this many spikes evaluate the law on their indented spikes only ...
SUBSET_MIN = 4096
#: ... when those are at most this fraction of the group (else one whole-group call is cheaper).
SUBSET_FRACTION = 0.5


@attrs.frozen(eq=False)
class LawGroup:
    """All spikes that one law instance evaluates together (docs/model.md §3).

    ``law`` carries per-spike parameter arrays in the order of ``index``. The law's state
    other than the plastic strain lives in :attr:`State.law_state <hedgehog.state.State.law_state>`
    (one dict per group); the plastic strain in :attr:`State.plastic_strain`, the one copy.
    """

    law: SpikeLaw
    index: np.ndarray   #: (S_g,) global spike indices of the group
    relaxes: bool       #: the law overrides :meth:`SpikeLaw.relax` (free spikes evolve)
    whole: bool         #: the group holds every spike of the simulation, in order

    @property
    def select(self) -> np.ndarray | slice:
        """``slice(None)`` for a whole group (views, no copies), else the index array."""
        return slice(None) if self.whole else self.index


class LawUpdate:
    """Evaluates every law group on the strains of one set of crossings; pure."""

    def __init__(self, groups: Sequence[LawGroup], topology: Topology) -> None:
        self.groups = tuple(groups)
        self.topology = topology
        #: the law's compiled twin of the whole update when one law holds every spike; None: the
        #: numpy path below (the law's vectorised ``stress`` between compiled bookkeeping kernels)
        self.compiled = (groups[0].law.compiled_update(topology.n_spikes)
                         if len(groups) == 1 and groups[0].whole else None)

    def evaluate(self, distance: np.ndarray, plastic_strain: np.ndarray,
                 law_state: Sequence[dict[str, np.ndarray]], old_force: np.ndarray, old_strain: np.ndarray,
                 dt: float) -> SpikeUpdate:
        """The trial spike update for crossing distances ``distance`` (m, inf where none).

        ``plastic_strain``, ``law_state``, ``old_force`` (N/m) and ``old_strain`` are the committed
        values; ``dt`` (s) is what rate-dependent laws see.
        """
        t = self.topology
        if self.compiled is not None:
            return self.compiled(distance, plastic_strain, old_force, old_strain, t.ref_length,
                                 t.cross_section, dt)
        law_strain, active, free = kernels.spike_strains(distance, t.ref_length, plastic_strain)
        stress = np.zeros(t.n_spikes)
        new_eps_p = plastic_strain.copy()
        stored = 0.0
        new_states: list[dict[str, np.ndarray]] = []
        for grp, extra in zip(self.groups, law_state, strict=True):
            state, energy = self._group(grp, extra, law_strain, active, free, plastic_strain, stress,
                                        new_eps_p, dt)
            new_states.append(state)
            stored += energy
        force, increment, length, work = kernels.finish_spikes(
            active, distance, law_strain, stress, t.cross_section, t.ref_length, new_eps_p, plastic_strain,
            old_force, old_strain)
        return SpikeUpdate(active=active, strain=law_strain, strain_increment=increment, force=force,
                           length=length, plastic_strain=new_eps_p, law_state=tuple(new_states),
                           plastic_work=work, elastic_energy=stored)

    def tangent(self, strain: np.ndarray, active: np.ndarray, plastic_strain: np.ndarray,
                law_state: Sequence[dict[str, np.ndarray]], dt: float, step: float = 1e-8) -> np.ndarray:
        """(S,) ``ds/deps`` (Pa) of every indented spike's trial from the committed state; 0 elsewhere.

        A one-sided difference of each law's :meth:`~hedgehog.laws.SpikeLaw.stress` in the
        loading direction (compression): exact for the piecewise-linear return mappings
        (``E`` elastic, ``E (K + H) / (E + K + H)`` plastic), and it needs nothing from a law
        beyond its contract. The quasi-static solver's stiffness (:mod:`hedgehog.stiffness`).
        """
        out = np.zeros(self.topology.n_spikes)
        for grp, extra in zip(self.groups, law_state, strict=True):
            idx = grp.select
            if not np.any(active[idx]):
                continue
            state = {**extra, "plastic_strain": plastic_strain[idx]}
            eps = strain[idx]
            hi, _ = grp.law.stress(eps + step, state, dt)
            lo, _ = grp.law.stress(eps, state, dt)
            out[idx] = np.where(active[idx], (np.asarray(hi) - np.asarray(lo)) / step, 0.0)
        return out

    def trial_energy(self, strain: np.ndarray, active: np.ndarray, plastic_strain: np.ndarray,
                     law_state: Sequence[dict[str, np.ndarray]], dt: float) -> np.ndarray | None:
        """(S,) each indented spike's trial energy density ``psi`` (J/m^3) from the committed state, 0
        elsewhere; None where a law gives none (:meth:`~hedgehog.laws.SpikeLaw.trial_energy_density`)."""
        out = np.zeros(self.topology.n_spikes)
        for grp, extra in zip(self.groups, law_state, strict=True):
            idx = grp.select
            state = {**extra, "plastic_strain": plastic_strain[idx]}
            psi = grp.law.trial_energy_density(strain[idx], state, dt)
            if psi is None:
                return None
            out[idx] = np.where(active[idx], psi, 0.0)
        return out

    def _group(self, grp: LawGroup, extra: dict[str, np.ndarray], law_strain: np.ndarray, active: np.ndarray,
               free: np.ndarray, old_eps_p: np.ndarray, stress: np.ndarray, new_eps_p: np.ndarray, dt: float
               ) -> tuple[dict[str, np.ndarray], float]:
        """One group into ``stress`` and ``new_eps_p`` (in place); its new state and stored energy (J/m)."""
        t = self.topology
        idx = grp.select
        if not grp.relaxes:
            act = active[idx]
            sel = np.flatnonzero(act)
            if not len(sel):
                return extra, 0.0
            if len(grp.index) >= SUBSET_MIN and len(sel) <= SUBSET_FRACTION * len(act):
                return self._subset(grp, extra, sel, law_strain, old_eps_p, stress, new_eps_p, dt)
        old = {**extra, "plastic_strain": old_eps_p[idx]}
        strain = law_strain[idx]
        sig, new = grp.law.stress(strain, old, dt)
        if grp.whole and not grp.relaxes:
            kernels.merge_law_result(active, np.asarray(sig, dtype=np.float64),
                                     np.asarray(new["plastic_strain"], dtype=np.float64), stress, new_eps_p)
            merged = {k: np.where(active, new[k], old[k]) for k in old if k != "plastic_strain"}
            density = grp.law.stored_energy_density(strain, {**merged, "plastic_strain": new_eps_p})
            return merged, kernels.masked_energy(active, np.asarray(density, dtype=np.float64),
                                                 t.cross_section, t.ref_length)
        act = active[idx]
        base = old
        if grp.relaxes:
            relaxed = grp.law.relax(old, dt)
            fr = free[idx]
            base = {k: np.where(fr, relaxed[k], old[k]) for k in old}
        merged = {k: np.where(act, new[k], base[k]) for k in old}
        stress[idx] = np.where(act, sig, 0.0)
        eps_p = merged.pop("plastic_strain")
        new_eps_p[idx] = eps_p
        density = grp.law.stored_energy_density(strain, {**merged, "plastic_strain": eps_p})
        energy = float(np.sum(np.where(act, density * t.cross_section[idx] * t.ref_length[idx], 0.0)))
        return merged, energy

    def _subset(self, grp: LawGroup, extra: dict[str, np.ndarray], sel: np.ndarray,
                law_strain: np.ndarray, old_eps_p: np.ndarray, stress: np.ndarray, new_eps_p: np.ndarray,
                dt: float) -> tuple[dict[str, np.ndarray], float]:
        """A rate-independent law on its indented spikes ``sel`` (positions in the group) only.

        Spike laws act spike by spike, so the law restricted to ``sel`` (:meth:`SpikeLaw.take`)
        gives those spikes the values the whole-group call would, and every other spike keeps
        its state with zero stress, as in the whole-group path.
        """
        t = self.topology
        glob = sel if grp.whole else grp.index[sel]
        law = grp.law.take(sel)
        old = {k: v[sel] for k, v in extra.items()}
        old["plastic_strain"] = old_eps_p[glob]
        strain = law_strain[glob]
        sig, new = law.stress(strain, old, dt)
        stress[glob] = sig
        new_eps_p[glob] = new["plastic_strain"]
        merged = {}
        for k, v in extra.items():
            m = v.copy()
            m[sel] = new[k]
            merged[k] = m
        density = law.stored_energy_density(strain, {**{k: new[k] for k in merged},
                                                     "plastic_strain": new_eps_p[glob]})
        terms = np.ascontiguousarray(density * t.cross_section[glob] * t.ref_length[glob], dtype=np.float64)
        return merged, kernels.ordered_sum(terms, np.ascontiguousarray(glob, dtype=np.int64), t.n_spikes)


def make_groups(laws: Sequence[SpikeLaw], first: np.ndarray
                ) -> tuple[list[LawGroup], list[dict[str, np.ndarray]]]:
    """Group the particles' laws (one per particle) by :meth:`SpikeLaw.group_key`; initial law states.

    Each group's law is the concatenation of its members' laws (per-spike parameter arrays in
    spike order); returns the groups and, per group, the law's initial state other than eps_p.
    """
    from hedgehog.errors import ValidationError

    buckets: dict[object, list[int]] = {}
    for i, law in enumerate(laws):
        buckets.setdefault(law.group_key(), []).append(i)
    n_spikes = int(first[-1])
    groups, states = [], []
    for members in buckets.values():
        member_laws = [laws[i] for i in members]
        sizes = [int(first[i + 1] - first[i]) for i in members]
        cls = type(member_laws[0])
        law = cls.concatenate(member_laws, sizes)
        index = np.concatenate([np.arange(first[i], first[i + 1]) for i in members]).astype(np.int64)
        init = law.initial_state(len(index))
        if "plastic_strain" not in init:
            raise ValidationError(f"{cls.__name__}.initial_state", "must contain 'plastic_strain'")
        whole = len(index) == n_spikes and bool(np.array_equal(index, np.arange(n_spikes)))
        relaxes = type(law).relax is not SpikeLaw.relax
        groups.append(LawGroup(law=law, index=index, relaxes=relaxes, whole=whole))
        states.append({k: np.asarray(v, dtype=float) for k, v in init.items() if k != "plastic_strain"})
    return groups, states
