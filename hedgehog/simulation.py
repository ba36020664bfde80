"""The simulation: committed state, boundary and the operations of one step (docs/model.md §2 and §6).

One step is one straight sequence through the interfaces::

    evaluate:  broad phase -> narrow phase     Detection        hedgehog/geometry/detection.py
               -> spike laws                   LawUpdate        hedgehog/laws/update.py
               -> constraint                   Constraint       hedgehog/constraints/
               -> forces                       Assembly         hedgehog/assembly.py
    integrator: evaluations -> Increment       Integrator       hedgehog/integrators/
    commit:    state, boundary, constraint     Simulation.commit (the one writer)

:meth:`Simulation.evaluate` is a trial that commits nothing; the explicit integrator
evaluates once per step, the quasi-static one iterates to equilibrium and commits once.
Each operation's implementation (compiled kernels or the numpy reference) is chosen once,
when the simulation is built.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from hedgehog import parallel
from hedgehog.assembly import make_assembly, with_tangential
from hedgehog.boundary import Boundary
from hedgehog.broadphase import BroadPhase
from hedgehog.callbacks import Callback, as_callbacks
from hedgehog.constraints import Constraint, ConstraintInput
from hedgehog.errors import ValidationError
from hedgehog.friction import FrictionModel
from hedgehog.geometry.detection import BACKENDS, Detected, make_detection
from hedgehog.geometry.polygon import FrozenGeometry
from hedgehog.integrators import Integrator, Problem
from hedgehog.laws.update import LawGroup, LawUpdate
from hedgehog.state import Configuration, State
from hedgehog.step import Evaluation, Increment
from hedgehog.topology import Topology

#: Implementations of the hot path (``builder.narrow_phase``): compiled kernels or the numpy reference.
NARROW_PHASES = BACKENDS


def _per_spike(groups: Sequence[LawGroup], topology: Topology, name: str) -> np.ndarray:
    """(S,) the law parameter ``name`` of every spike."""
    out = np.empty(topology.n_spikes)
    for g in groups:
        out[g.index] = np.broadcast_to(np.asarray(getattr(g.law, name), dtype=float), (len(g.index),))
    return out


def reference_forces(groups: Sequence[LawGroup], topology: Topology) -> np.ndarray:
    """(N,) ``f_ref = sigma_y A`` (N/m) of each particle: the smallest over its spikes (docs/model.md §6)."""
    if topology.n_particles == 0:
        return np.empty(0)
    per_spike = _per_spike(groups, topology, "yield_stress") * topology.cross_section
    return np.minimum.reduceat(per_spike, topology.first[:-1])


def length_scale(groups: Sequence[LawGroup], topology: Topology) -> np.ndarray:
    """(S,) ``(sigma_y / E) L`` (m): the length change that moves a spike's force by ``sigma_y A``."""
    sigma_y = _per_spike(groups, topology, "yield_stress")
    return sigma_y / _per_spike(groups, topology, "E") * topology.ref_length


def spike_stiffness(groups: Sequence[LawGroup], topology: Topology) -> np.ndarray:
    """(S,) initial axial stiffness ``E A / L`` of every spike (N/m per m of indentation)."""
    return _per_spike(groups, topology, "E") * topology.cross_section / topology.ref_length


class Simulation:
    """A hedgehog simulation: committed state, boundary and the operations that advance them.

    Build it with :class:`hedgehog.SimulationBuilder`. :meth:`step` advances one step;
    :meth:`evaluate` and :meth:`commit` are its two halves.
    """

    def __init__(self, topology: Topology, state: State, boundary: Boundary, groups: Sequence[LawGroup],
                 broad_phase: BroadPhase, integrator: Integrator, constraint: Constraint,
                 external_force: np.ndarray | None = None, sector_pruning: bool = True,
                 metadata: dict[str, Any] | None = None, narrow_phase: str = "numba",
                 friction: FrictionModel | None = None, threads: int | None = None) -> None:
        if narrow_phase not in NARROW_PHASES:
            raise ValidationError("narrow_phase", f"must be one of {NARROW_PHASES}, got {narrow_phase!r}")
        self.topology = topology
        self.state = state
        self.boundary = boundary
        self.groups = tuple(groups)
        self.broad_phase = broad_phase
        self.integrator = integrator
        self.constraint = constraint
        self.external_force = external_force
        #: Coulomb friction at spike contacts (docs/model.md §7), None for the frictionless model
        self.friction = friction
        #: "numba": compiled kernels for geometry, narrow phase and assembly; "numpy": the reference.
        self.narrow_phase = narrow_phase
        self.sector_pruning = sector_pruning
        #: threads of the compiled kernels (:mod:`hedgehog.parallel`); results do not depend on it
        self.threads = parallel.resolve(threads)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.detection = make_detection(broad_phase, narrow_phase, sector_pruning)
        self.laws = LawUpdate(self.groups, topology)
        self.assembly = make_assembly(narrow_phase)
        self._no_force = np.zeros((topology.n_particles, 2))
        self._no_moment = np.zeros(topology.n_particles)
        self._no_force.flags.writeable = False
        self._no_moment.flags.writeable = False
        #: what an integrator may use: the committed state, the boundary, and :meth:`evaluate`
        self.problem = Problem(topology=topology, state=state, boundary=boundary, evaluate=self.evaluate,
                               external_force=external_force,
                               reference_force=reference_forces(self.groups, topology),
                               spike_stiffness=spike_stiffness(self.groups, topology),
                               length_tolerance=length_scale(self.groups, topology), tangent=self.tangent,
                               trial_energy=self.trial_energy)
        #: the last committed evaluation (None before the first step)
        self.last: Evaluation | None = None
        #: the last committed increment (None before the first step)
        self.last_increment: Increment | None = None
        self.initial_area = self.area.copy()
        constraint.bind(self)

    # -- read-only views of the state --------------------------------------------------
    @property
    def walls(self) -> Boundary:
        """The boundary (walls, their forces, the die's roles)."""
        return self.boundary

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
        return self.boundary.force

    @property
    def last_force(self) -> np.ndarray | None:
        """(N, 2) net force on each particle in the last committed evaluation (N/m)."""
        return None if self.last is None else self.last.particle_force

    @property
    def last_moment(self) -> np.ndarray | None:
        """(N,) net moment on each particle in the last committed evaluation (N)."""
        return None if self.last is None else self.last.moment

    @property
    def elastic_energy(self) -> float:
        """Stored elastic energy of the last step's contacts (J per unit depth), docs/model.md §3."""
        return self.state.elastic_energy

    @property
    def plastic_work(self) -> float:
        """Dissipated plastic work so far, ``sum A L s d(eps_p)`` (J per unit depth), docs/model.md §3."""
        return self.state.plastic_work

    @property
    def area(self) -> np.ndarray:
        """(N,) polygon area of every particle (m^2), docs/model.md §1."""
        return self.topology.polygon_areas(self.state.length)

    @property
    def free_area(self) -> np.ndarray:
        """(N,) area of every particle's stress-free shape, lengths ``L (1 - eps_p)`` (m^2)."""
        return self.topology.polygon_areas(self.state.free_length)

    def law_state(self, group: int) -> dict[str, np.ndarray]:
        """The full law state of law group ``group`` (its spikes in group order), plastic strain included."""
        g = self.groups[group]
        return {**self.state.law_state[group], "plastic_strain": self.state.plastic_strain[g.index]}

    def spike_slice(self, p: int) -> slice:
        """The spikes of particle ``p`` in the spike arrays."""
        return self.topology.spike_slice(p)

    @property
    def compiled(self) -> bool:
        """Whether the step runs the compiled kernels (``narrow_phase == "numba"``)."""
        return self.narrow_phase == "numba"

    @property
    def configuration(self) -> Configuration:
        """The committed configuration: centres, rotations, spike lengths and wall positions."""
        return self.problem.configuration

    # -- the step ----------------------------------------------------------------------
    def geometry(self, cfg: Configuration | None = None) -> FrozenGeometry:
        """The frozen geometry at ``cfg`` (default: the committed configuration)."""
        parallel.activate(self.threads)
        return self.detection.geometry(self.topology, cfg or self.configuration, self.state.plastic_strain)

    def detect(self, cfg: Configuration | None = None) -> Detected:
        """Steps 1-2 at ``cfg`` (default: committed) without changing anything: geometry, pairs, crossings."""
        parallel.activate(self.threads)
        return self.detection.detect(self.topology, cfg or self.configuration, self.state.plastic_strain)

    def evaluate(self, cfg: Configuration | None = None, dt: float | None = None) -> Evaluation:
        """The trial of docs/model.md §2 steps 1-4 at ``cfg`` over ``dt`` (s), from the committed state.

        Defaults: the committed configuration and the integrator's ``dt``. Nothing is written:
        the laws' new states, lengths and forces are in the returned evaluation.
        """
        cfg = cfg or self.configuration
        s, t = self.state, self.topology
        parallel.activate(self.threads)
        g, pairs, wall_pairs, cr = self.detection.detect(t, cfg, s.plastic_strain)
        spikes = self.laws.evaluate(cr.distance, s.plastic_strain, s.law_state, s.force, s.strain,
                                    self.dt if dt is None else dt)
        adj = self.constraint.adjust(ConstraintInput(topology=t, geometry=g, crossings=cr, spikes=spikes))
        f = spikes.force if adj.spike_force is None else spikes.force + adj.spike_force
        forces = self.assembly.assemble(
            t, g.center, g.direction, f, cr, len(self.boundary),
            self._no_force if adj.force is None else adj.force,
            self._no_moment if adj.moment is None else adj.moment, self.external_force)
        fr = None
        if self.friction is not None:
            fr = self.friction.evaluate(t, g, cr, f, cfg, s)
            forces = with_tangential(forces, t, g.center, cr, fr.force[:, None] * fr.tangent)
        return Evaluation(configuration=cfg, geometry=g, pairs=pairs, wall_pairs=wall_pairs, crossings=cr,
                          spikes=spikes, adjustment=adj, force=f,
                          length=spikes.length if adj.length is None else adj.length,
                          plastic_strain=spikes.plastic_strain if adj.plastic_strain is None
                          else adj.plastic_strain, forces=forces, friction=fr)

    def tangent(self, ev: Evaluation, dt: float | None = None) -> np.ndarray:
        """(S,) the spike laws' tangent ``ds/deps`` (Pa) at ``ev``'s strains, from the committed state."""
        s = self.state
        return self.laws.tangent(ev.strain, ev.active, s.plastic_strain, s.law_state,
                                 self.dt if dt is None else dt)

    def trial_energy(self, ev: Evaluation, dt: float | None = None) -> float | None:
        """``U = sum A L psi`` (J/m) of ``ev``'s trial strains from the committed state, or None where a
        law gives no ``psi`` (the potential whose gradient, lengths held, is
        :func:`hedgehog.stiffness.energy_drive`)."""
        s, t = self.state, self.topology
        psi = self.laws.trial_energy(ev.strain, ev.active, s.plastic_strain, s.law_state,
                                     self.dt if dt is None else dt)
        return None if psi is None else float(np.sum(t.cross_section * t.ref_length * psi))

    def commit(self, inc: Increment) -> None:
        """Write an increment: the one place where the state, the boundary's positions and forces change."""
        ev = inc.evaluation
        s = self.state
        s.center, s.rotation = inc.center, inc.rotation
        s.length = ev.length if inc.length is None else inc.length
        s.plastic_strain = ev.plastic_strain
        s.law_state = ev.spikes.law_state
        s.force = ev.force
        s.partner, s.wall, s.contact_point = ev.forces.partner, ev.forces.wall, ev.forces.contact_point
        s.strain = ev.spikes.strain
        s.plastic_work += ev.spikes.plastic_work
        s.elastic_energy = ev.spikes.elastic_energy
        cfg = ev.configuration
        s.ref_center, s.ref_rotation, s.ref_wall_p0 = cfg.center, cfg.rotation, cfg.wall_p0
        if ev.friction is not None:
            s.xi = ev.friction.xi
            s.friction_work += ev.friction.work
        s.time += inc.dt
        s.timestep += 1
        s.increment_level, s.increment_streak = inc.level, inc.streak
        b = self.boundary
        b.p0, b.p1 = inc.wall_p0, inc.wall_p1
        b.force = ev.forces.wall_force
        if ev.adjustment.state:
            self.constraint.commit(ev.adjustment.state)
        self.last = ev
        self.last_increment = inc

    def step(self) -> Evaluation:
        """Advance one step: the integrator's increment (one or more evaluations), then commit it."""
        inc = self.integrator.increment(self.problem)
        self.commit(inc)
        return inc.evaluation

    def run(self, n_steps: int, callbacks: Iterable[Callback | Callable[[Simulation], Any]] = ()
            ) -> None:
        """Advance ``n_steps`` steps, calling each callback on its period (after the step).

        A callback returning ``True`` (or raising :class:`StopIteration`) ends the run early.
        ``n_steps`` must be an integer >= 0 (:class:`~hedgehog.errors.ValidationError` otherwise).
        """
        from hedgehog._validate import integer_at_least

        n_steps = integer_at_least("n_steps", n_steps, 0)
        cbs = as_callbacks(callbacks)
        for _ in range(n_steps):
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
