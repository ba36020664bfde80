"""Assemble particles, walls and operations into a :class:`~hedgehog.simulation.Simulation`."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import attrs
import numpy as np

from hedgehog import registry
from hedgehog._validate import numeric_array
from hedgehog.boundary import Boundary, DieRoles, die_roles_from_names
from hedgehog.broadphase import BroadPhase
from hedgehog.constraints import Constraint, NoConstraint
from hedgehog.errors import ValidationError
from hedgehog.friction import Friction
from hedgehog.integrators import Integrator
from hedgehog.laws import SpikeLaw
from hedgehog.laws.update import make_groups
from hedgehog.particles import Particle
from hedgehog.simulation import Simulation
from hedgehog.state import State
from hedgehog.topology import Topology
from hedgehog.walls import Die, Wall

TWO_PI = 2.0 * np.pi


def _flag(field: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValidationError(field, f"must be True or False, got {value!r}")
    return value


def _check_particle(i: int, p: Particle, law: SpikeLaw | None) -> None:
    """Raise a ValidationError naming particle ``i``, the spike and the field."""
    pre = f"particle[{i}]"
    n = p.n_spikes
    if n < 3:
        raise ValidationError(f"{pre}.angles", f"needs at least 3 spikes, got {n}")
    for name in ("ref_lengths", "cross_sections"):
        arr = getattr(p, name)
        if len(arr) != n:
            raise ValidationError(f"{pre}.{name}", f"has {len(arr)} values for {n} spikes")
        bad = ~(np.isfinite(arr) & (arr > 0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"{pre}.spike[{k}].{name}",
                                  f"must be finite and > 0, got {arr[k]!r}")
    a = p.angles
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a >= TWO_PI):
        k = int(np.flatnonzero(~(np.isfinite(a) & (a >= 0) & (a < TWO_PI)))[0])
        raise ValidationError(f"{pre}.spike[{k}].angles", f"must be in [0, 2 pi), got {a[k]!r}")
    gaps = np.diff(np.append(a, a[0] + TWO_PI))
    if np.any(gaps[:-1] <= 0):
        k = int(np.flatnonzero(gaps[:-1] <= 0)[0])
        raise ValidationError(f"{pre}.spike[{k + 1}].angles", "must be strictly increasing")
    if np.any(gaps >= np.pi):
        k = int(np.flatnonzero(gaps >= np.pi)[0])
        raise ValidationError(f"{pre}.spike[{k}].angles",
                              f"gap to the next spike is {gaps[k]:.6g} rad >= pi: the particle "
                              "is not star-shaped about its centre (every gap must be < pi)")
    if not (np.all(np.isfinite(p.center)) and len(p.center) == 2):
        raise ValidationError(f"{pre}.center", f"must be 2 finite numbers, got {p.center!r}")
    if not np.isfinite(p.rotation):
        raise ValidationError(f"{pre}.rotation", f"must be finite, got {p.rotation!r}")
    if law is None:
        raise ValidationError(f"{pre}.law", "no spike law: give one to the particle or the builder")
    law.validate(f"{pre}.law")
    nv = law.n_values()
    if nv is not None and nv != n:
        raise ValidationError(f"{pre}.law", f"per-spike parameters have {nv} values for {n} spikes")
    if p.plastic_strain is not None:
        e = p.plastic_strain
        if len(e) != n or not np.all(np.isfinite(e)) or np.any(e >= 1.0):
            raise ValidationError(f"{pre}.plastic_strain",
                                  f"must be {n} finite values < 1, got {e!r}")
    if p.lengths is not None:
        ln = p.lengths
        if len(ln) != n or not np.all(np.isfinite(ln)) or np.any(ln <= 0):
            raise ValidationError(f"{pre}.lengths", f"must be {n} finite values > 0, got {ln!r}")


def _check_operation(kind: str, interface: type, obj: Any, params: dict[str, Any], field: str) -> None:
    """An operation is an instance of ``interface`` (no parameters) or a registered name with parameters.

    Parameters of a named class are checked against its attrs fields' declared types: a
    string where a number is declared (``dt="0.1"``) is refused, not converted.
    """
    if isinstance(obj, interface):
        if params:
            raise ValidationError(field, f"parameters {sorted(params)} given with a {interface.__name__} "
                                         "instance; give the instance alone or a registered name "
                                         "with parameters")
        return
    if not isinstance(obj, str):
        raise ValidationError(field, f"must be a {interface.__name__} instance or a registered name "
                                     "(a string), "
                                     f"got {type(obj).__name__} {obj!r}")
    cls = registry.load_class(kind, obj)
    if not attrs.has(cls):
        return
    declared = {f.alias or f.name: (f.type if isinstance(f.type, str) else getattr(f.type, "__name__", ""))
                for f in attrs.fields(cls)}
    for key, value in params.items():
        t = str(declared.get(key, "")).replace(" ", "")
        if t in ("float", "int") or key in getattr(cls, "parameters", ()):
            if isinstance(value, str | bytes | bool) or value is None:
                raise ValidationError(f"{field}.{key}", "must be a number, got "
                                                        f"{type(value).__name__} {value!r}")


class SimulationBuilder:
    """Collects particles, walls and operations, validates everything, builds a Simulation.

    Every operation is an instance or a registered name with parameters, e.g.
    ``builder.broad_phase("cell_list")`` or ``builder.integrator("overdamped_euler", dt=1e-3,
    translational_resistance=1.0, rotational_resistance=1.0)``.
    """

    def __init__(self) -> None:
        self._particles: list[Particle] = []
        self._walls: list[Wall] = []
        self._die: DieRoles | None = None
        self._friction: Friction | None = None
        self._law: SpikeLaw | None = None
        self._broad_phase: Any = ("nsquared", {})
        self._integrator: Any = None
        self._constraint: Any = ("none", {})
        self._allow_overlaps = False
        self._external: np.ndarray | None = None
        self._sector = True
        self._narrow = "numba"
        self._threads: int | None = None
        self._metadata: dict[str, Any] = {}

    # -- content -----------------------------------------------------------------------
    def add_particle(self, particle: Particle) -> SimulationBuilder:
        if not isinstance(particle, Particle):
            raise ValidationError(f"particle[{len(self._particles)}]", f"must be a hedgehog.Particle, got "
                                                                       f"{type(particle).__name__} "
                                                                       f"{particle!r}")
        self._particles.append(particle)
        return self

    def add_particles(self, particles: Iterable[Particle]) -> SimulationBuilder:
        if isinstance(particles, Particle):
            particles = [particles]
        try:
            items = list(particles)
        except TypeError:
            raise ValidationError("particles", f"must be an iterable of hedgehog.Particle, got "
                                               f"{type(particles).__name__} {particles!r}") from None
        for p in items:
            self.add_particle(p)
        return self

    def add_wall(self, wall: Wall) -> SimulationBuilder:
        if not isinstance(wall, Wall):
            raise ValidationError(f"wall[{len(self._walls)}]", f"must be a hedgehog.Wall, got "
                                                               f"{type(wall).__name__} {wall!r}")
        self._walls.append(wall)
        return self

    def add_die(self, die: Die) -> SimulationBuilder:
        """The four walls of a rectangular die (bottom, right, top = punch, left), with these roles."""
        if not isinstance(die, Die):
            raise ValidationError("die", f"must be a hedgehog.Die, got {type(die).__name__} {die!r}",
                                  suggestion="give e.g. hedgehog.Die(width=5.0, height=5.0)")
        k = len(self._walls)
        self._walls.extend(die.walls())
        self._die = DieRoles(bottom=k, right=k + 1, top=k + 2, left=k + 3)
        return self

    # -- operations --------------------------------------------------------------------
    def spike_law(self, law: SpikeLaw | str, **params: Any) -> SimulationBuilder:
        """Default law of particles built without one."""
        _check_operation("spike_law", SpikeLaw, law, params, "spike_law")
        self._law = registry.create("spike_law", law, **params)
        return self

    def broad_phase(self, bp: BroadPhase | str, **params: Any) -> SimulationBuilder:
        _check_operation("broad_phase", BroadPhase, bp, params, "broad_phase")
        self._broad_phase = (bp, params)
        return self

    def integrator(self, integ: Integrator | str, **params: Any) -> SimulationBuilder:
        _check_operation("integrator", Integrator, integ, params, "integrator")
        self._integrator = (integ, params)
        return self

    def constraint(self, c: Constraint | str, **params: Any) -> SimulationBuilder:
        _check_operation("constraint", Constraint, c, params, "constraint")
        self._constraint = (c, params)
        return self

    def allow_overlaps(self, allow: bool = True) -> SimulationBuilder:
        """Accept initial overlaps between particles or with walls (rejected by default)."""
        self._allow_overlaps = _flag("allow_overlaps", allow)
        return self

    def friction(self, friction: Friction | None = None, **params: Any) -> SimulationBuilder:
        """Coulomb friction at spike contacts (docs/model.md §7): a :class:`~hedgehog.friction.Friction`
        or its parameters (``particle``, ``wall``, ``walls``, ``stiffness_ratio``); all coefficients 0
        is the frictionless model (no friction operation at all)."""
        if friction is not None and params:
            raise ValidationError("friction", "give a Friction or its parameters, not both")
        if friction is not None and not isinstance(friction, Friction):
            raise ValidationError("friction", f"must be a hedgehog.friction.Friction, got {friction!r}")
        self._friction = friction if friction is not None else Friction(**params)
        return self

    def external_force(self, force: np.ndarray) -> SimulationBuilder:
        """A constant per-particle force (N/m), shape (N, 2) or (2,), added before motion."""
        arr = numeric_array("external_force", force)
        if not (arr.shape == (2,) or (arr.ndim == 2 and arr.shape[1] == 2)):
            raise ValidationError("external_force", f"must have shape (N, 2) or (2,) (N/m), got {arr.shape}")
        self._external = arr
        return self

    def sector_pruning(self, on: bool = True) -> SimulationBuilder:
        """Test only the edges in the spike's angular sector (default; off is the reference path)."""
        self._sector = _flag("sector_pruning", on)
        return self

    def narrow_phase(self, kind: str = "numba") -> SimulationBuilder:
        """Implementation of the hot path: ``"numba"`` (compiled kernels, default) or ``"numpy"``.

        Both give the same crossings, forces and motion (to rounding); ``"numpy"`` is the
        vectorised reference the compiled kernels are tested against.
        """
        from hedgehog.simulation import NARROW_PHASES

        if kind not in NARROW_PHASES:
            raise ValidationError("narrow_phase", f"must be one of {NARROW_PHASES}, got {kind!r}")
        self._narrow = kind
        return self

    def threads(self, n: int | None) -> SimulationBuilder:
        """Threads of the compiled step (``n >= 1``; None: ``HEDGEHOG_THREADS``, else every core).

        Chosen once, when the simulation is built; the results are the same for every count
        (docs/performance.md).
        """
        from hedgehog import parallel

        self._threads = None if n is None else parallel.check("threads", n)
        return self

    def metadata(self, **items: Any) -> SimulationBuilder:
        self._metadata.update(items)
        return self

    # -- build -------------------------------------------------------------------------
    def build(self) -> Simulation:
        """Validate all input, pack the arrays and return the simulation."""
        if not self._particles:
            raise ValidationError("particles", "at least one particle is needed")
        if self._integrator is None:
            raise ValidationError("integrator", "no integrator: call builder.integrator(...)")
        integrator = registry.create("integrator", self._integrator[0], **self._integrator[1])
        broad = registry.create("broad_phase", self._broad_phase[0], **self._broad_phase[1])
        constraint = registry.create("constraint", self._constraint[0], **self._constraint[1])
        if getattr(integrator, "length_mixing", 1.0) != 1.0 and not isinstance(constraint, NoConstraint):
            raise ValidationError("integrator.length_mixing", f"must be 1 with the constraint "
                                  f"{type(constraint).__name__}, which sets the spike lengths itself (got "
                                  f"{integrator.length_mixing!r})")
        laws = [p.law if p.law is not None else self._law for p in self._particles]
        for i, (p, law) in enumerate(zip(self._particles, laws, strict=True)):
            _check_particle(i, p, law)
        boundary = self._boundary()
        topology = self._topology()
        groups, law_state = make_groups(laws, topology.first)
        state = self._state(topology, law_state, boundary)
        ext = None
        if self._external is not None:
            if self._external.ndim == 2 and self._external.shape[0] != state.n_particles:
                raise ValidationError("external_force", f"has {self._external.shape[0]} rows for "
                                                        f"{state.n_particles} particles (shape (N, "
                                                        "2) or (2,))")
            ext = np.broadcast_to(self._external, (state.n_particles, 2)).copy()
            if not np.all(np.isfinite(ext)):
                raise ValidationError("external_force", "must be finite")
        friction = None
        if self._friction is not None and not self._friction.frictionless:
            from hedgehog.simulation import spike_stiffness

            friction = self._friction.bind(topology, boundary,
                                           np.array([p.material for p in self._particles]),
                                           spike_stiffness(groups, topology))
        sim = Simulation(topology, state, boundary, groups, broad, integrator, constraint, external_force=ext,
                         sector_pruning=self._sector, metadata=self._metadata, narrow_phase=self._narrow,
                         friction=friction, threads=self._threads)
        if not self._allow_overlaps:
            self._check_overlaps(sim)
        return sim

    def _boundary(self) -> Boundary:
        ws = self._walls
        for k, w in enumerate(ws):
            for name in ("p0", "p1", "velocity"):
                if not np.all(np.isfinite(getattr(w, name))):
                    raise ValidationError(f"wall[{k}].{name}", "must be finite")
            if np.allclose(w.p0, w.p1):
                raise ValidationError(f"wall[{k}]", "has zero length (p0 == p1)")
        names = [w.name for w in ws]
        return Boundary(p0=np.array([w.p0 for w in ws]).reshape(-1, 2),
                        p1=np.array([w.p1 for w in ws]).reshape(-1, 2),
                        velocity=np.array([w.velocity for w in ws]).reshape(-1, 2),
                        names=names, force=np.zeros((len(ws), 2)),
                        die=self._die if self._die is not None else die_roles_from_names(names))

    def _topology(self) -> Topology:
        ps = self._particles
        counts = np.array([p.n_spikes for p in ps], dtype=np.int64)
        first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return Topology.of(first, np.concatenate([p.angles for p in ps]),
                           np.concatenate([p.ref_lengths for p in ps]),
                           np.concatenate([p.cross_sections for p in ps]))

    def _state(self, topology: Topology, law_state: list[dict[str, np.ndarray]], boundary: Boundary) -> State:
        ps = self._particles
        eps_p = np.concatenate([p.plastic_strain if p.plastic_strain is not None
                                else np.zeros(p.n_spikes) for p in ps])
        length = np.concatenate([p.lengths if p.lengths is not None
                                 else p.ref_lengths * (1.0 - (p.plastic_strain if p.plastic_strain
                                                              is not None else 0.0)) for p in ps])
        s = topology.n_spikes
        center = np.array([p.center for p in ps])
        rotation = np.array([p.rotation for p in ps])
        return State(topology=topology, center=center, rotation=rotation, length=length, plastic_strain=eps_p,
                     law_state=tuple(law_state), force=np.zeros(s), partner=np.full(s, -1, dtype=np.int64),
                     wall=np.full(s, -1, dtype=np.int64), contact_point=np.full((s, 2), np.nan),
                     strain=eps_p.copy(), xi=np.zeros(s), ref_center=center.copy(),
                     ref_rotation=rotation.copy(), ref_wall_p0=boundary.p0.copy())

    def _check_overlaps(self, sim: Simulation) -> None:
        s = sim.state
        g, pairs, _, cr = sim.detect()
        same = np.flatnonzero(np.all(g.center[pairs[:, 0]] == g.center[pairs[:, 1]], axis=1))
        if len(same):
            p, q = (int(k) for k in pairs[same[0]])
            raise ValidationError(f"particle[{p}].center",
                                  f"coincides with particle[{q}]'s centre {g.center[p].tolist()} (the "
                                  "particles overlap entirely); move the particles apart")
        overlap = np.isfinite(cr.distance) & (cr.distance < s.free_length)
        if overlap.any():
            k = int(np.flatnonzero(overlap)[0])
            p = int(s.owner[k])
            spike = k - int(s.first[p])
            other = (f"particle[{int(cr.partner[k])}]" if cr.partner[k] >= 0
                     else f"wall[{int(cr.wall[k])}] ({sim.walls.names[int(cr.wall[k])]!r})")
            raise ValidationError(
                f"particle[{p}].spike[{spike}]",
                f"overlaps {other} initially ({int(overlap.sum())} overlapping spikes in all); "
                "move the particles apart or call builder.allow_overlaps()")
        sim.broad_phase.reset()
