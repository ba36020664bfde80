"""The simulation: one frozen step of MODEL.md section 2, vectorised over all spikes."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import attrs
import numpy as np

from hedgehog.broadphase import BroadPhase, NSquared
from hedgehog.callbacks import Callback, as_callback
from hedgehog.constraints import Constraint, NoConstraint
from hedgehog.errors import ValidationError
from hedgehog.geometry import kernels
from hedgehog.geometry.narrowphase import Crossings, binding_crossings
from hedgehog.geometry.polygon import FrozenGeometry, frozen_geometry, polygon_areas
from hedgehog.integrators import Integrator
from hedgehog.integrators.euler import OverdampedEuler
from hedgehog.laws import SpikeLaw
from hedgehog.state import State, WallArrays
from hedgehog.step import StepData


@attrs.define(eq=False)
class LawGroup:
    """All spikes that one law instance evaluates together.

    ``law`` carries per-spike parameter arrays in the order of ``index``;
    ``extra`` holds the law's state arrays other than the plastic strain (which
    lives in :attr:`State.plastic_strain`, the one authoritative copy).
    """

    law: SpikeLaw
    index: np.ndarray
    extra: dict[str, np.ndarray]
    relaxes: bool

    def state(self, plastic_strain: np.ndarray) -> dict[str, np.ndarray]:
        return {**self.extra, "plastic_strain": plastic_strain[self.index]}


NARROW_PHASES = ("numba", "numpy")
#: Law groups of at least this many spikes evaluate the law on their indented spikes only ...
_SUBSET_MIN = 4096
#: ... when those are at most this fraction of the group (else one whole-group call is cheaper).
_SUBSET_FRACTION = 0.5


def _spike_array(a: Any, n: int) -> np.ndarray:
    """``a`` as a contiguous float64 array of ``n`` values (no copy when it already is one)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)))


def _broad(g: FrozenGeometry, bp: BroadPhase, walls: WallArrays, compiled: bool = False
           ) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: candidate particle pairs and particle-wall pairs.

    With ``compiled``, the exact NSquared and the default wall test run as compiled twins that
    return the same arrays (same tests, same order).
    """
    if compiled and type(bp) is NSquared:
        pairs = kernels.all_pairs(g.center, g.radius)
    else:
        pairs = bp.particle_pairs(g.center, g.radius)
    if compiled and type(bp).wall_pairs is BroadPhase.wall_pairs:
        wall_pairs = kernels.wall_pairs(g.center, g.radius, walls.p0, walls.p1)
    else:
        wall_pairs = bp.wall_pairs(g.center, g.radius, walls.p0, walls.p1)
    return pairs, wall_pairs


def _narrow(g: FrozenGeometry, pairs: np.ndarray, wall_pairs: np.ndarray, walls: WallArrays,
            sector: bool, compiled: bool = False) -> Crossings:
    """Step 2: the binding crossing of every spike (compiled kernel or the numpy reference)."""
    find = kernels.compiled_crossings if compiled else binding_crossings
    return find(g, pairs, wall_pairs, walls.p0, walls.p1, sector=sector)


def _crossings(g: FrozenGeometry, bp: BroadPhase, walls: WallArrays, sector: bool,
               compiled: bool = False) -> tuple[np.ndarray, np.ndarray, Crossings]:
    """Steps 1-2: pairs, wall pairs and crossings."""
    pairs, wall_pairs = _broad(g, bp, walls, compiled)
    return pairs, wall_pairs, _narrow(g, pairs, wall_pairs, walls, sector, compiled)


class Simulation:
    """A hedgehog simulation: state arrays, walls and the operations that advance them.

    Build it with :class:`hedgehog.SimulationBuilder`. ``step()`` performs one
    frozen step (MODEL.md section 2): broad phase -> narrow phase -> spike laws
    -> constraint -> forces -> integrator -> wall motion.
    """

    def __init__(self, state: State, walls: WallArrays, groups: list[LawGroup],
                 broad_phase: BroadPhase, integrator: Integrator, constraint: Constraint,
                 external_force: np.ndarray | None = None, sector_pruning: bool = True,
                 metadata: dict[str, Any] | None = None, narrow_phase: str = "numba") -> None:
        if narrow_phase not in NARROW_PHASES:
            raise ValidationError("narrow_phase", f"must be one of {NARROW_PHASES}, got {narrow_phase!r}")
        #: "numba": compiled kernels for geometry, narrow phase and assembly; "numpy": the reference.
        self.narrow_phase = narrow_phase
        self.state = state
        self.walls = walls
        self.groups = groups
        self.broad_phase = broad_phase
        self.integrator = integrator
        self.constraint = constraint
        self.external_force = external_force
        self.sector_pruning = sector_pruning
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.last: StepData | None = None
        self.initial_area = self.area.copy()
        self.elastic_energy = 0.0
        constraint.bind(self)

    # -- read-only views of the state --------------------------------------------------
    @property
    def dt(self) -> float:
        """Time step (s), owned by the integrator."""
        return self.integrator.dt

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self.state.time

    @property
    def timestep(self) -> int:
        """Number of steps done."""
        return self.state.timestep

    @property
    def n_particles(self) -> int:
        return self.state.n_particles

    @property
    def centers(self) -> np.ndarray:
        """(N, 2) particle centres (m)."""
        return self.state.center

    @property
    def rotations(self) -> np.ndarray:
        """(N,) particle rotations (rad)."""
        return self.state.rotation

    @property
    def spike_length(self) -> np.ndarray:
        """(S,) current spike lengths (m)."""
        return self.state.length

    @property
    def plastic_strain(self) -> np.ndarray:
        """(S,) plastic strain of every spike (compression positive)."""
        return self.state.plastic_strain

    @property
    def spike_force(self) -> np.ndarray:
        """(S,) spike forces of the last step (N/m)."""
        return self.state.force

    @property
    def contact_partner(self) -> np.ndarray:
        """(S,) particle whose edge bound each spike in the last step, or -1."""
        return self.state.partner

    @property
    def contact_wall(self) -> np.ndarray:
        """(S,) wall that bound each spike in the last step, or -1."""
        return self.state.wall

    @property
    def wall_force(self) -> np.ndarray:
        """(W, 2) force the particles exerted on each wall in the last step (N/m)."""
        return self.walls.force

    @property
    def plastic_work(self) -> float:
        """Dissipated plastic work so far, ``sum A L s d(eps_p)`` (J per unit depth), MODEL.md section 3."""
        return self.state.plastic_work

    @property
    def area(self) -> np.ndarray:
        """(N,) polygon area of every particle (m^2), MODEL.md section 1."""
        s = self.state
        return polygon_areas(s.length, s.angle, s.owner, s.next_spike, s.n_particles)

    @property
    def free_area(self) -> np.ndarray:
        """(N,) area of every particle's stress-free shape, lengths ``L (1 - eps_p)`` (m^2)."""
        s = self.state
        return polygon_areas(s.free_length, s.angle, s.owner, s.next_spike, s.n_particles)

    def spike_slice(self, p: int) -> slice:
        """The spikes of particle ``p`` in the spike arrays."""
        return slice(int(self.state.first[p]), int(self.state.first[p + 1]))

    # -- the step ----------------------------------------------------------------------
    @property
    def compiled(self) -> bool:
        """Whether the step runs the compiled kernels (``narrow_phase == "numba"``)."""
        return self.narrow_phase == "numba"

    def _angle_trig(self) -> tuple[np.ndarray, np.ndarray]:
        """``cos`` and ``sin`` of the reference angles, kept while ``state.angle`` is the same array."""
        s = self.state
        trig = self.__dict__.get("_angle_trig_cache")
        if trig is None or trig[0] is not s.angle:
            trig = (s.angle, np.cos(s.angle), np.sin(s.angle))
            self.__dict__["_angle_trig_cache"] = trig
        return trig[1], trig[2]

    def _angle_trig_rows(self) -> np.ndarray:
        """(2, S) ``cos`` and ``sin`` of the reference angles in one array (the compiled step's input)."""
        hit = self.__dict__.get("_angle_trig_rows_cache")
        ca, sa = self._angle_trig()
        if hit is None or hit[0] is not ca:
            hit = (ca, np.stack([ca, sa]))
            self.__dict__["_angle_trig_rows_cache"] = hit
        return hit[1]

    def geometry(self) -> FrozenGeometry:
        """The frozen geometry the next step will read."""
        s = self.state
        make = kernels.compiled_geometry if self.compiled else frozen_geometry
        return make(s.center, s.rotation, s.first, s.owner, s.angle, s.sector_key,
                    s.next_spike, s.ref_length, s.plastic_strain, s.length, angle_trig=self._angle_trig())

    def detect(self) -> tuple[FrozenGeometry, np.ndarray, np.ndarray, Crossings]:
        """Steps 1-2 on the current state without changing it: geometry, pairs, crossings."""
        bp = self.broad_phase
        if self.compiled and type(bp) is NSquared and type(bp).wall_pairs is BroadPhase.wall_pairs:
            s = self.state
            return kernels.detect_all_pairs(s.center, s.rotation, s.first, s.owner, s.angle, s.sector_key,
                                            s.next_spike, s.ref_length, s.plastic_strain, s.length,
                                            self._angle_trig(), self.walls.p0, self.walls.p1,
                                            self.sector_pruning)
        g = self.geometry()
        pairs, wall_pairs, cr = _crossings(g, self.broad_phase, self.walls, self.sector_pruning,
                                           self.compiled)
        return g, pairs, wall_pairs, cr

    def _group_slice(self, grp: LawGroup) -> np.ndarray | slice:
        """``slice(None)`` for a group holding every spike in order (views, no copies), else its index."""
        cache = self.__dict__.setdefault("_full_groups", {})
        hit = cache.get(id(grp))
        if hit is None or hit[0] is not grp.index:
            idx = grp.index
            full = len(idx) == self.state.n_spikes and bool(
                np.array_equal(idx, np.arange(len(idx))))
            hit = (idx, full)
            cache[id(grp)] = hit
        return slice(None) if hit[1] else grp.index

    def _update_subset(self, grp: LawGroup, idx: np.ndarray | slice, sel: np.ndarray,
                       law_strain: np.ndarray, old_eps_p: np.ndarray, stress: np.ndarray, dt: float
                       ) -> float:
        """Evaluate a rate-independent law only on its indented spikes ``sel`` (local positions).

        Spike laws act spike by spike, so the law restricted to ``sel`` (:meth:`SpikeLaw.take`)
        gives those spikes the values the whole-group call would, and every other spike keeps
        its state with zero stress, as in the whole-group path. Returns the stored energy (J/m).
        """
        s = self.state
        glob = sel if type(idx) is slice else idx[sel]
        law = grp.law.take(sel)
        old = {k: v[sel] for k, v in grp.extra.items()}
        old["plastic_strain"] = old_eps_p[glob]
        strain = law_strain[glob]
        sig, new = law.stress(strain, old, dt)
        stress[glob] = sig
        s.plastic_strain[glob] = new["plastic_strain"]
        merged = {}
        for k, v in grp.extra.items():
            m = v.copy()
            m[sel] = new[k]
            merged[k] = m
        grp.extra = merged
        density = law.stored_energy_density(strain, {**{k: new[k] for k in merged},
                                                     "plastic_strain": s.plastic_strain[glob]})
        return float(np.sum(density * s.cross_section[glob] * s.ref_length[glob]))

    def _update_spikes(self, cr: Crossings) -> StepData:
        s = self.state
        dt = self.dt
        law_strain, active, free = kernels.spike_strains(cr.distance, s.ref_length, s.plastic_strain)
        stress = np.zeros(s.n_spikes)
        old_eps_p = s.plastic_strain.copy()
        stored = 0.0
        for grp in self.groups:
            idx = self._group_slice(grp)
            if not grp.relaxes and len(grp.index) >= _SUBSET_MIN:
                act = active[idx]
                sel = np.flatnonzero(act)
                if len(sel) <= _SUBSET_FRACTION * len(act):
                    stored += self._update_subset(grp, idx, sel, law_strain, old_eps_p, stress, dt)
                    continue
            old = {**grp.extra, "plastic_strain": old_eps_p[idx]}
            strain = law_strain[idx]
            sig, new = grp.law.stress(strain, old, dt)
            if type(idx) is slice and not grp.relaxes:
                # Every spike in one law without relaxation: merge, clamp and sum in one compiled pass.
                kernels.merge_law_result(active, np.asarray(sig, dtype=np.float64),
                                         np.asarray(new["plastic_strain"], dtype=np.float64),
                                         stress, s.plastic_strain)
                merged = {k: np.where(active, new[k], old[k]) for k in old if k != "plastic_strain"}
                grp.extra = merged
                density = grp.law.stored_energy_density(strain, {**merged,
                                                                 "plastic_strain": s.plastic_strain})
                stored += kernels.masked_energy(active, np.asarray(density, dtype=np.float64),
                                                s.cross_section, s.ref_length)
                continue
            act = active[idx]
            base = old
            if grp.relaxes:
                relaxed = grp.law.relax(old, dt)
                fr = free[idx]
                base = {k: np.where(fr, relaxed[k], old[k]) for k in old}
            merged = {k: np.where(act, new[k], base[k]) for k in old}
            stress[idx] = np.where(act, sig, 0.0)
            eps_p = merged.pop("plastic_strain")
            s.plastic_strain[idx] = eps_p
            grp.extra = merged
            density = grp.law.stored_energy_density(strain, {**merged, "plastic_strain": eps_p})
            stored += float(np.sum(np.where(act, density * s.cross_section[idx] * s.ref_length[idx],
                                            0.0)))
        force, increment, length, work = kernels.finish_spikes(
            active, cr.distance, law_strain, stress, s.cross_section, s.ref_length, s.plastic_strain,
            old_eps_p, s.force, s.strain)
        s.plastic_work += work
        self.elastic_energy = stored
        s.length = length
        s.strain = law_strain
        return StepData(geometry=None, pairs=None, wall_pairs=None, crossings=cr,  # type: ignore[arg-type]
                        active=active, strain=law_strain, strain_increment=increment,
                        force=force, extra_force=np.zeros((s.n_particles, 2)),
                        extra_moment=np.zeros(s.n_particles))

    def _assemble(self, g: FrozenGeometry, data: StepData) -> tuple[np.ndarray, np.ndarray]:
        s = self.state
        cr = data.crossings
        f = data.force
        if self.compiled:
            contact = kernels.buffer((s.n_spikes, 2))
            force, moment, wall_force, partner, wall = kernels.assemble(
                s.owner, s.first, g.direction, f, cr.partner, cr.wall, cr.point, g.center,
                data.extra_force, data.extra_moment, len(self.walls), contact)
            self.walls.force = wall_force
            if self.external_force is not None:
                force += self.external_force
            s.force = f
            s.partner, s.wall, s.contact_point = partner, wall, contact
            return force, moment
        n = s.n_particles
        loaded = f > 0.0
        fvec = f[:, None] * g.direction
        force = np.empty((n, 2))
        force[:, 0] = -np.bincount(s.owner, weights=fvec[:, 0], minlength=n)
        force[:, 1] = -np.bincount(s.owner, weights=fvec[:, 1], minlength=n)
        on_p = loaded & (cr.partner >= 0)
        b = cr.partner[on_p]
        fb = fvec[on_p]
        force[:, 0] += np.bincount(b, weights=fb[:, 0], minlength=n)
        force[:, 1] += np.bincount(b, weights=fb[:, 1], minlength=n)
        arm = cr.point[on_p] - g.center[b]
        moment = np.bincount(b, weights=arm[:, 0] * fb[:, 1] - arm[:, 1] * fb[:, 0], minlength=n)
        on_w = loaded & (cr.wall >= 0)
        nw = len(self.walls)
        w = cr.wall[on_w]
        fw = fvec[on_w]
        wall_force = np.zeros((nw, 2))
        if len(w):
            wall_force[:, 0] = np.bincount(w, weights=fw[:, 0], minlength=nw)
            wall_force[:, 1] = np.bincount(w, weights=fw[:, 1], minlength=nw)
        self.walls.force = wall_force
        force += data.extra_force
        moment = moment + data.extra_moment
        if self.external_force is not None:
            force += self.external_force
        s.force = f
        s.partner = np.where(loaded, cr.partner, -1)
        s.wall = np.where(loaded, cr.wall, -1)
        s.contact_point = np.where(loaded[:, None], cr.point, np.nan)
        return force, moment

    def _fast_plan(self) -> tuple[LawGroup, np.ndarray] | None:
        """The law group and per-spike ``E`` (Pa) when :meth:`_fast_step` applies, else None.

        It applies to the compiled NSquared detection with one rate-independent law over every
        spike (fewer than ``_SUBSET_MIN``, and (S, 2) arrays too small for the buffer pool), the
        default stored energy and no constraint: the case where per-call overhead, not arithmetic,
        dominates the step.
        """
        if self.narrow_phase != "numba" or len(self.groups) != 1:
            return None
        grp = self.groups[0]
        bp = self.broad_phase
        if (grp.relaxes or type(bp) is not NSquared or type(bp).wall_pairs is not BroadPhase.wall_pairs
                or type(self.constraint) is not NoConstraint or len(grp.index) >= _SUBSET_MIN
                or len(grp.index) * 16 >= kernels._POOL_MIN_BYTES):
            return None
        law = grp.law
        if type(law).stored_energy_density is not SpikeLaw.stored_energy_density:
            return None
        hit = self.__dict__.get("_fast_modulus")
        if hit is None or hit[0] is not law or hit[1] is not grp.index:
            modulus = None
            if type(self._group_slice(grp)) is slice:
                e = law.E
                if isinstance(e, float):
                    modulus = np.full(len(grp.index), e)
                elif (type(e) is np.ndarray and e.dtype == np.float64 and e.shape == (len(grp.index),)
                      and e.flags.c_contiguous):
                    modulus = e
            hit = (law, grp.index, modulus)
            self.__dict__["_fast_modulus"] = hit
        return None if hit[2] is None else (grp, hit[2])

    def _fast_step(self, grp: LawGroup, modulus: np.ndarray) -> StepData:
        """:meth:`step` for the case of :meth:`_fast_plan`: one or two compiled calls and the law's call.

        The same operations as the general step in the same order, so the same results bit for bit.
        The law is not called in a step with no indented spike: all its results would be masked.
        """
        s = self.state
        walls = self.walls
        n, n_s = len(s.rotation), len(s.angle)
        p0, p1 = kernels._point_rows(walls.p0), kernels._point_rows(walls.p1)
        n_w = p0.shape[0]
        integ = self.integrator
        dt = integ.dt
        integrate = (type(integ) is OverdampedEuler and integ.background == "none"
                     and self.external_force is None)
        r_t, r_r = (integ.translational_resistance, integ.rotational_resistance) if integrate else (1.0, 1.0)
        velocity = walls.velocity
        # The walls move after the integrator, which may read them (a background flow): in the
        # kernel only if the kernel integrates too.
        move_walls = (integrate and type(walls).move is WallArrays.move and p0 is walls.p0 and p1 is walls.p1
                      and type(velocity) is np.ndarray and velocity.dtype == np.float64
                      and velocity.shape == p0.shape and velocity.flags.c_contiguous)
        if not move_walls:
            velocity = p0
        # Fresh arrays every step (the state and StepData keep them), as rows of a few blocks:
        # one allocation per block instead of one per array.
        spike_f = np.empty((6, n_s))
        spike_v = np.empty((4, n_s, 2))
        spike_i = np.empty((4, n_s), dtype=np.int64)
        particle_f = np.empty((4, n))
        particle_v = np.empty((3, n, 2))
        trig = np.empty((2, n))
        cr, sr = trig
        np.cos(s.rotation, out=cr)
        np.sin(s.rotation, out=sr)
        off = n * (n - 1) // 2
        pair_rows = np.empty((off + n * n_w, 2), dtype=np.int64)
        active = np.empty(n_s, dtype=np.bool_)
        wall_force = np.empty((n_w, 2))
        center, rotation = s.center, s.rotation
        n_pairs, n_wp, n_tests, n_active, work, energy = kernels.step_detect(
            center, rotation, trig, s.first, s.owner, s.angle, self._angle_trig_rows(), s.ref_length,
            s.cross_section, s.plastic_strain, s.length, s.next_spike, s.force, s.strain, modulus, p0, p1,
            velocity, spike_f, spike_v, spike_i, particle_f, particle_v, pair_rows, active, wall_force,
            bool(self.sector_pruning), integrate, r_t, r_r, dt, move_walls)
        if n_active:
            old_eps_p = s.plastic_strain.copy()
            sig, new = grp.law.stress(spike_f[2], {**grp.extra, "plastic_strain": old_eps_p}, dt)
            sig = _spike_array(sig, n_s)
            new_eps_p = _spike_array(new["plastic_strain"], n_s)
            grp.extra = {k: np.where(active, new[k], v) for k, v in grp.extra.items()}
            work, energy = kernels.step_finish(
                active, sig, new_eps_p, modulus, s.cross_section, s.ref_length, s.plastic_strain, old_eps_p,
                s.force, s.strain, s.owner, s.first, center, rotation, spike_f, spike_v, spike_i,
                particle_f, particle_v, wall_force, integrate, r_t, r_r, dt, move_walls, p0, p1, velocity)
        probe, dist, law_strain, f, increment, length = spike_f
        direction, tip, point, contact = spike_v
        partner, wall, s_partner, s_wall = spike_i
        radius, moment, new_rotation, extra_moment = particle_f
        force, new_center, extra_force = particle_v
        g = FrozenGeometry(center=center, rotation=rotation, first=s.first, owner=s.owner, angle=s.angle,
                           sector_key=s.sector_key, direction=direction, probe_length=probe, tip=tip,
                           next_spike=s.next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
        crossings = Crossings(distance=dist, partner=partner, wall=wall, point=point, n_tests=int(n_tests))
        s.plastic_work += work
        self.elastic_energy = 0.0 + energy
        s.length = length
        s.strain = law_strain
        walls.force = wall_force
        s.force = f
        s.partner, s.wall, s.contact_point = s_partner, s_wall, contact
        if integrate:
            s.center, s.rotation = new_center, new_rotation
        else:
            if self.external_force is not None:
                force += self.external_force
            s.center, s.rotation = integ.advance(center, rotation, force, moment, walls)
        if not move_walls:
            walls.move(dt)
        s.time += dt
        s.timestep += 1
        data = StepData(geometry=g, pairs=pair_rows[:n_pairs], wall_pairs=pair_rows[off:off + n_wp],
                        crossings=crossings, active=active, strain=law_strain, strain_increment=increment,
                        force=f, extra_force=extra_force, extra_moment=extra_moment)
        self.last = data
        self.last_force, self.last_moment = force, moment
        return data

    def step(self) -> StepData:
        """Advance one step (MODEL.md section 2); returns what the step computed."""
        plan = self._fast_plan()
        if plan is not None:
            return self._fast_step(*plan)
        g, pairs, wall_pairs, cr = self.detect()
        data = self._update_spikes(cr)
        data.geometry, data.pairs, data.wall_pairs = g, pairs, wall_pairs
        self.constraint.apply(self, data)
        force, moment = self._assemble(g, data)
        s = self.state
        s.center, s.rotation = self.integrator.advance(s.center, s.rotation, force, moment,
                                                       self.walls)
        self.walls.move(self.dt)
        s.time += self.dt
        s.timestep += 1
        self.last = data
        self.last_force, self.last_moment = force, moment
        return data

    def run(self, n_steps: int, callbacks: Iterable[Callback | Callable[[Simulation], Any]] = ()
            ) -> None:
        """Advance ``n_steps`` steps, calling each callback on its period (after the step).

        A callback returning ``True`` (or raising :class:`StopIteration`) ends the run early.
        """
        cbs = [as_callback(c) for c in callbacks]
        for _ in range(int(n_steps)):
            self.step()
            stop = False
            for cb in cbs:
                if self.state.timestep % cb.period == 0:
                    try:
                        stop |= bool(cb(self))
                    except StopIteration:
                        stop = True
            if stop:
                break
