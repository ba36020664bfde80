"""CellList: the conformance kit, equality with NSquared, the skin rule, whole simulations."""

from __future__ import annotations

import attrs
import numpy as np
import pytest
from hedgehog_plugins.broadphase import CellList
from hypothesis import given, settings

import hedgehog as hh
from hedgehog import registry
from hedgehog.broadphase import BroadPhase, NSquared, brute_force_pairs
from hedgehog.errors import SimulationError, ValidationError
from hedgehog.testing.broadphase import (
    check_broad_phase,
    check_sequence,
    configurations,
    moving_configurations,
    uniform,
)


@pytest.mark.parametrize("skin", [0.0, 0.3, 2.0])
def test_kit_passes_cell_list(skin: float) -> None:
    check_broad_phase(lambda: CellList(skin=skin), exact=True)


@pytest.mark.parametrize("block", [7, 2048])
def test_kit_passes_nsquared(block: int) -> None:
    check_broad_phase(lambda: NSquared(block=block), exact=True)


@settings(max_examples=60, deadline=None)
@given(configurations(max_size=80))
def test_cell_list_equals_nsquared(config: tuple[np.ndarray, np.ndarray]) -> None:
    c, r = config
    assert np.array_equal(CellList().particle_pairs(c, r), NSquared().particle_pairs(c, r))


@settings(max_examples=40, deadline=None)
@given(moving_configurations(max_size=60))
def test_cached_cell_list_equals_nsquared_over_frames(frames: list[tuple[np.ndarray, np.ndarray]]) -> None:
    cl = CellList(skin=0.5)
    for c, r in frames:
        assert np.array_equal(cl.particle_pairs(c, r), NSquared().particle_pairs(c, r))


@settings(max_examples=40, deadline=None)
@given(moving_configurations(max_size=60))
def test_compiled_twin_equals_the_numpy_path_over_frames(frames: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Same pairs and the same rebuild decisions, frame after frame."""
    ref, twin = CellList(skin=0.5), CellList(skin=0.5)
    assert twin.compiled_pairs() == twin.compiled_particle_pairs
    for c, r in frames:
        assert np.array_equal(twin.compiled_particle_pairs(c, r), ref.particle_pairs(c, r))
        assert twin.n_builds == ref.n_builds


@pytest.mark.parametrize("parallel", [False, True])
@settings(max_examples=30, deadline=None)
@given(frames=moving_configurations(max_size=60))
def test_compiled_lists_equal_the_lists_of_the_pairs(frames: list[tuple[np.ndarray, np.ndarray]],
                                                     parallel: bool) -> None:
    """``compiled_particle_lists``: ``compiled_particle_pairs``' array and its ``neighbour_lists``."""
    from hedgehog import compiled
    from hedgehog.geometry.neighbours import neighbour_lists

    old = compiled.PARALLEL_MIN
    compiled.PARALLEL_MIN = 0 if parallel else old
    try:
        ref, twin = CellList(skin=0.5), CellList(skin=0.5)
        assert twin.compiled_lists() == twin.compiled_particle_lists
        for c, r in frames:
            pairs, *lists = twin.compiled_particle_lists(c, r)
            want = ref.compiled_particle_pairs(c, r)
            assert np.array_equal(pairs, want) and pairs.dtype == np.int64
            for got, expected in zip(lists, neighbour_lists(want, len(c)), strict=True):
                assert np.array_equal(got, expected)
            assert twin.n_builds == ref.n_builds
    finally:
        compiled.PARALLEL_MIN = old


def test_rows_sorted_like_nsquared() -> None:
    c, r = uniform(500, np.random.default_rng(1))
    pairs = CellList().particle_pairs(c, r)
    flat = pairs[:, 0] * 500 + pairs[:, 1]
    assert len(pairs) > 500
    assert np.all(np.diff(flat) > 0)


def test_skin_rule_two_largest_displacements() -> None:
    """Only two particles move: the list is kept while their displacements sum to <= s."""
    c, r = uniform(300, np.random.default_rng(2))
    cl = CellList(skin=0.4)
    s = 0.4 * float(r.mean())
    cl.particle_pairs(c, r)
    moved = c.copy()
    moved[5] += np.array([0.49 * s, 0.0])
    moved[9] += np.array([0.0, -0.50 * s])
    cl.particle_pairs(moved, r)
    assert cl.n_builds == 1
    moved[9] += np.array([0.0, -0.1 * s])
    cl.particle_pairs(moved, r)
    assert cl.n_builds == 2


@pytest.mark.parametrize("motion", ["translation", "rotation", "die compaction", "shear"])
def test_affine_motion_keeps_the_list(motion: str) -> None:
    """Affine motion far beyond the skin keeps the list while its stretch stays within the skin."""
    c, r = uniform(400, np.random.default_rng(5))
    mid = c.mean(axis=0)
    maps = {"translation": (np.eye(2), np.array([30.0, -12.0])),
            "rotation": (np.array([[np.cos(1.0), -np.sin(1.0)], [np.sin(1.0), np.cos(1.0)]]), np.zeros(2)),
            "die compaction": (np.diag([1.0, 0.97]), np.zeros(2)),
            "shear": (np.array([[1.0, 0.03], [0.0, 1.0]]), np.zeros(2))}
    a, t = maps[motion]
    moved = mid + (c - mid) @ a.T + t + np.random.default_rng(6).normal(scale=1e-3, size=c.shape)
    cl = CellList(skin=0.5)
    cl.particle_pairs(c, r)
    assert float(np.abs(moved - c).max()) > 0.5 * float(r.mean())
    assert np.array_equal(cl.particle_pairs(moved, r), brute_force_pairs(moved, r))
    assert cl.n_builds == 1


def test_skin_rule_counts_radius_growth() -> None:
    """Radius growth spends the skin like motion; only the two largest changes can meet in a pair."""
    c, r = uniform(300, np.random.default_rng(3))
    cl = CellList(skin=0.4)
    s = 0.4 * float(r.mean())
    cl.particle_pairs(c, r)
    grown = r.copy()
    grown[10] += 0.9 * s
    cl.particle_pairs(c, grown)
    assert cl.n_builds == 1
    grown[20] += 0.2 * s
    cl.particle_pairs(c, grown)
    assert cl.n_builds == 2
    assert np.array_equal(cl.particle_pairs(c, grown), brute_force_pairs(c, grown))


def test_stationary_input_never_rebuilds_and_reset_forces_it() -> None:
    c, r = uniform(200, np.random.default_rng(4))
    cl = CellList()
    for _ in range(5):
        cl.particle_pairs(c, r)
    assert cl.n_builds == 1
    cl.reset()
    cl.particle_pairs(c, r)
    assert cl.n_builds == 2


def _jostled(c: np.ndarray, r: np.ndarray, k: int, amplitude: float) -> np.ndarray:
    """``c`` with every particle moved ``amplitude`` (m) in a direction that changes with ``k``."""
    angle = np.random.default_rng(k).uniform(0.0, 2.0 * np.pi, len(c))
    return c + amplitude * np.column_stack([np.cos(angle), np.sin(angle)])


def test_skin_grows_where_lists_are_rebuilt_early_and_pairs_stay_exact() -> None:
    """Jostling by 0.2 mean radii a call: each list of skin 0.3 lasts one call, so the skin grows by
    1.5 a build (0.3, 0.45, 0.675, 1.0125) until a list lasts ``min_reuse`` calls; the pairs are
    NSquared's at every call, and ``reset()`` returns to ``skin``."""
    c, r = uniform(300, np.random.default_rng(11))
    amplitude = 0.2 * float(r.mean())
    grown, fixed = CellList(min_reuse=3), CellList(max_skin=0.3, min_reuse=3)
    skins = []
    for k in range(40):
        ck = _jostled(c, r, k, amplitude)
        expected = brute_force_pairs(ck, r)
        assert np.array_equal(grown.particle_pairs(ck, r), expected)
        assert np.array_equal(fixed.particle_pairs(ck, r), expected)
        skins.append(grown.current_skin)
    assert skins[0] == 0.3
    assert sorted(set(skins)) == pytest.approx([0.3, 0.45, 0.675, 1.0125])
    assert fixed.current_skin == 0.3 and fixed.n_builds == 40
    assert grown.n_builds == 4
    grown.reset()
    assert grown.current_skin == 0.3


def test_skin_growth_stops_at_max_skin() -> None:
    c, r = uniform(200, np.random.default_rng(12))
    cl = CellList(skin=0.2, max_skin=0.25)
    for k in range(10):
        cl.particle_pairs(_jostled(c, r, k, 0.5 * float(r.mean())), r)
    assert cl.current_skin == 0.25


@pytest.mark.parametrize(("field", "kwargs", "message"), [
    ("max_skin", {"skin": 0.5, "max_skin": 0.4}, ">= skin = 0.5"),
    ("max_skin", {"max_skin": float("inf")}, "finite"),
    ("min_reuse", {"min_reuse": 0}, ">= 1"),
    ("min_reuse", {"min_reuse": 2.5}, "integer"),
])
def test_skin_growth_validation(field: str, kwargs: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=f"broad_phase.{field}.*{message}"):
        CellList(**kwargs)


def test_registered_name_and_validation() -> None:
    assert isinstance(registry.create("broad_phase", "cell_list", skin=0.5), CellList)
    with pytest.raises(ValidationError, match="skin"):
        CellList(skin=-0.1)
    with pytest.raises(ValidationError, match="skin"):
        CellList(skin=float("nan"))
    c = np.array([[0.0, 0.0], [1.0, np.nan]])
    with pytest.raises(SimulationError, match="particle 1"):
        CellList().particle_pairs(c, np.ones(2))
    c, r = uniform(50, np.random.default_rng(7))
    cl = CellList()
    cl.particle_pairs(c, r)
    r[7] = np.inf
    with pytest.raises(SimulationError, match="particle 7"):
        cl.particle_pairs(c, r)


# -- the kit must catch broken broad phases -----------------------------------------------
@attrs.define
class DropsOnePair(BroadPhase):
    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        return brute_force_pairs(centers, radii)[1:]


@attrs.define
class DuplicatesRows(BroadPhase):
    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        p = brute_force_pairs(centers, radii)
        return np.concatenate([p, p[:1]])


@attrs.define
class ReversedRows(BroadPhase):
    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        return brute_force_pairs(centers, radii)[:, ::-1].copy()


@attrs.define
class NeverRebuilds(BroadPhase):
    """Builds a skin list once and keeps it forever."""

    cache: np.ndarray | None = None

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        if self.cache is None or (len(self.cache) and self.cache.max() >= len(centers)):
            self.cache = brute_force_pairs(centers, radii + 0.3)
        i, j = self.cache[:, 0], self.cache[:, 1]
        keep = np.sum((centers[i] - centers[j]) ** 2, axis=1) <= (radii[i] + radii[j]) ** 2
        return self.cache[keep]

    def reset(self) -> None:
        self.cache = None


@attrs.define
class MeasuresSinceLastCall(CellList):
    """The classic skin bug: displacement measured from the previous call, not from the build."""

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        out = super().particle_pairs(centers, radii)
        if self._ref_center is not None and self._ref_center.shape == centers.shape:
            self._ref_center = centers.copy()
            self._ref_radius = radii.copy()
        return out


@attrs.define
class IgnoresRadii(CellList):
    """Rebuilds on motion only: misses pairs brought into reach by growing radii."""

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        if self._ref_radius is not None and self._ref_radius.shape == radii.shape:
            self._ref_radius = radii.copy()
        return super().particle_pairs(centers, radii)


@attrs.define
class GridFixedAtStart(BroadPhase):
    """Only sees particles inside the bounding box of the first call."""

    box: np.ndarray | None = None

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        if self.box is None and len(centers):
            self.box = np.array([centers.min(axis=0), centers.max(axis=0)])
        pairs = brute_force_pairs(centers, radii)
        if self.box is None:
            return pairs
        inside = np.all((centers >= self.box[0]) & (centers <= self.box[1]), axis=1)
        return pairs[inside[pairs[:, 0]] & inside[pairs[:, 1]]]

    def reset(self) -> None:
        self.box = None


@pytest.mark.parametrize("broken", [DropsOnePair, DuplicatesRows, ReversedRows, NeverRebuilds,
                                    MeasuresSinceLastCall, IgnoresRadii, GridFixedAtStart])
def test_kit_catches_broken_broad_phase(broken: type[BroadPhase]) -> None:
    with pytest.raises(AssertionError):
        check_broad_phase(broken)


def test_kit_catches_input_mutation() -> None:
    @attrs.define
    class Mutates(BroadPhase):
        def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
            out = brute_force_pairs(centers, radii)
            radii *= 1.0 + 1e-9
            return out

    with pytest.raises(AssertionError, match="modified"):
        check_sequence(Mutates(), [uniform(20, np.random.default_rng(0))])


# -- whole simulations --------------------------------------------------------------------
def _die_simulation(bp: BroadPhase | str) -> hh.Simulation:
    """49 random 16-spike stars of mixed size on a grid in a die whose punch compacts them."""
    law = hh.Prandtl(E=100.0, yield_stress=2.0)
    rng = np.random.default_rng(3)
    parts = [hh.Particle.random_star(16, 0.8 + 0.2 * rng.random(), (1.3 + 2.6 * i, 1.3 + 2.6 * j), law,
                                     seed=int(rng.integers(1 << 30)))
             for i in range(7) for j in range(7)]
    return (hh.SimulationBuilder().add_particles(parts)
            .add_die(hh.Die(18.2, 18.2, punch_velocity=2.0, overhang=0.5))
            .broad_phase(bp)
            .integrator("overdamped_euler", dt=0.01, translational_resistance=20.0,
                        rotational_resistance=20.0, background="die")
            .build())


def test_die_compaction_identical_to_nsquared() -> None:
    a, b = _die_simulation(CellList()), _die_simulation("nsquared")
    particle_contacts = 0
    for _ in range(400):
        a.step()
        b.step()
        particle_contacts = max(particle_contacts, int(np.sum(a.contact_partner >= 0)))
    assert particle_contacts > 100
    assert float(a.plastic_strain.max()) > 0.1
    assert a.broad_phase.n_builds in range(2, 400)
    for name in ("centers", "rotations", "spike_length", "plastic_strain", "spike_force",
                 "contact_partner", "contact_wall", "wall_force"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
