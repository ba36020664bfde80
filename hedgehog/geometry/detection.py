"""Contact detection, docs/model.md §2 steps 1-2: frozen geometry, broad phase, binding crossings.

The interface
-------------
A :class:`Detection` maps a :class:`~hedgehog.state.Configuration` and the committed
plastic strains (which set the probe lengths) to the frozen geometry, the candidate pairs
and the binding crossing of every spike. It is pure: it writes no state (a broad phase
may update its own neighbour cache).

Two implementations of one contract, chosen once when the simulation is built
(:func:`make_detection`, as HOOMD-blue pairs a CPU class with its GPU class):
:class:`NumpyDetection`, the vectorised reference, and :class:`CompiledDetection`, the
numba twin, equal to it bit for bit. For a broad phase whose compiled twin is the exact
all-pairs test, the compiled detection runs geometry, pairs, wall pairs and crossings in
one kernel call (what dominates small systems is per-call overhead, not arithmetic).
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import numpy as np

from hedgehog.broadphase import BroadPhase
from hedgehog.geometry import crossing, fused, neighbours, shape
from hedgehog.geometry.narrowphase import Crossings, binding_crossings
from hedgehog.geometry.polygon import FrozenGeometry, frozen_geometry
from hedgehog.geometry.pool import Pool
from hedgehog.state import Configuration
from hedgehog.topology import Topology

Detected = tuple[FrozenGeometry, np.ndarray, np.ndarray, Crossings]


class Detection(abc.ABC):
    """Interface of contact detection (docs/model.md §2, steps 1-2)."""

    def __init__(self, broad_phase: BroadPhase, sector: bool) -> None:
        self.broad_phase = broad_phase
        #: test only the edges in each spike's angular sector (never changes the result)
        self.sector = bool(sector)

    @abc.abstractmethod
    def geometry(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> FrozenGeometry:
        """Directions, probe lengths, tips and enveloping radii at ``cfg`` (docs/model.md §1)."""

    @abc.abstractmethod
    def detect(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> Detected:
        """Frozen geometry, particle pairs, (particle, wall) pairs and the binding crossings at ``cfg``."""


class NumpyDetection(Detection):
    """The numpy reference (:mod:`~hedgehog.geometry.polygon`, :mod:`~hedgehog.geometry.narrowphase`)."""

    def geometry(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> FrozenGeometry:
        t = topology
        return frozen_geometry(cfg.center, cfg.rotation, t.first, t.owner, t.angle, t.sector_key,
                               t.next_spike, t.ref_length, plastic_strain, cfg.length,
                               angle_trig=t.angle_trig)

    def detect(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> Detected:
        g = self.geometry(topology, cfg, plastic_strain)
        bp = self.broad_phase
        pairs = bp.particle_pairs(g.center, g.radius)
        wall_pairs = bp.wall_pairs(g.center, g.radius, cfg.wall_p0, cfg.wall_p1)
        cr = binding_crossings(g, pairs, wall_pairs, cfg.wall_p0, cfg.wall_p1, sector=self.sector)
        return g, pairs, wall_pairs, cr


class CompiledDetection(Detection):
    """The compiled twin (:mod:`~hedgehog.geometry.shape`, :mod:`~hedgehog.geometry.crossing`): equal results.

    Owns the pool its (S,)-sized outputs come from and the per-topology constants of the
    narrow phase (the spikes' reference pseudo-angles, the most spikes of a particle).
    """

    def __init__(self, broad_phase: BroadPhase, sector: bool) -> None:
        super().__init__(broad_phase, sector)
        compiled_pairs = broad_phase.compiled_pairs()
        compiled_walls = broad_phase.compiled_wall_pairs()
        self._pairs: Callable[[np.ndarray, np.ndarray], np.ndarray] = (
            compiled_pairs if compiled_pairs is not None else broad_phase.particle_pairs)
        self._wall_pairs: Callable[..., np.ndarray] = (
            compiled_walls if compiled_walls is not None else broad_phase.wall_pairs)
        #: geometry, all pairs, wall pairs and crossings in one kernel call
        self.fused = compiled_pairs is neighbours.all_pairs and compiled_walls is neighbours.wall_pairs
        #: the default wall test runs in the geometry's pass (:func:`.shape.geometry_and_walls`)
        self.walls_in_geometry = compiled_walls is neighbours.wall_pairs
        #: the broad phase's pairs with their per-particle lists (None: the lists from the pairs)
        self._lists = broad_phase.compiled_lists()
        self.pool = Pool()
        self._constants: tuple[Topology, np.ndarray, int] | None = None

    def constants(self, topology: Topology) -> tuple[np.ndarray, int]:
        """``(pseudo_angles, max_spikes)`` of ``topology`` (computed once per topology)."""
        c = self._constants
        if c is None or c[0] is not topology:
            pa = crossing.reference_pseudo_angles(topology.angle_trig[0], topology.angle_trig[1])
            most = int(topology.count.max()) if topology.n_particles else 0
            c = self._constants = (topology, pa, most)
        return c[1], c[2]

    def geometry(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> FrozenGeometry:
        t = topology
        return shape.compiled_geometry(cfg.center, cfg.rotation, t.first, t.owner, t.angle, t.sector_key,
                                       t.next_spike, t.ref_length, plastic_strain, cfg.length,
                                       angle_trig=t.angle_trig, pool=self.pool)

    def detect(self, topology: Topology, cfg: Configuration, plastic_strain: np.ndarray) -> Detected:
        t = topology
        pa, most = self.constants(t)
        if self.fused:
            return fused.detect_all_pairs(cfg.center, cfg.rotation, t.first, t.owner, t.angle, t.sector_key,
                                          t.next_spike, t.ref_length, plastic_strain, cfg.length,
                                          t.angle_trig, cfg.wall_p0, cfg.wall_p1, self.sector, pa, most)
        g, walls = shape.geometry_and_walls(
            cfg.center, cfg.rotation, t.first, t.owner, t.angle, t.sector_key, t.next_spike, t.ref_length,
            plastic_strain, cfg.length, t.angle_trig, self.pool,
            *((cfg.wall_p0, cfg.wall_p1) if self.walls_in_geometry else (None, None)))
        lists: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if self._lists is not None:
            pairs, first, count, partners = self._lists(g.center, g.radius)
            lists = (first, count, partners)
        else:
            pairs = self._pairs(g.center, g.radius)
        walls_of: tuple[np.ndarray, np.ndarray] | None = None
        if walls is not None:
            wall_pairs, first_wall, wall_count = walls
            walls_of = (first_wall, wall_count)
        else:
            wall_pairs = self._wall_pairs(g.center, g.radius, cfg.wall_p0, cfg.wall_p1)
        cr = crossing.compiled_crossings(g, pairs, wall_pairs, cfg.wall_p0, cfg.wall_p1, sector=self.sector,
                                         pseudo_angles=pa, max_spikes=most, pool=self.pool, lists=lists,
                                         walls_of=walls_of)
        return g, pairs, wall_pairs, cr


#: Implementations of the hot path: the compiled kernels (default) or the numpy reference.
BACKENDS = ("numba", "numpy")


def make_detection(broad_phase: BroadPhase, backend: str, sector: bool) -> Detection:
    """The detection of ``backend`` (``"numba"`` or ``"numpy"``) around ``broad_phase``."""
    return (CompiledDetection if backend == "numba" else NumpyDetection)(broad_phase, sector)
