"""The compiled kernels give the numpy reference's results (docs/model.md §2.1-2.4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog.geometry.kernels import compiled_crossings
from hedgehog.geometry.narrowphase import Crossings, binding_crossings

LAW = hh.Prandtl(E=1.0, yield_stress=0.02)


def _builder() -> hh.SimulationBuilder:
    return (hh.SimulationBuilder().allow_overlaps()
            .integrator("overdamped_euler", dt=0.02, translational_resistance=1.0,
                        rotational_resistance=1.0))


def _random_sim(seed: int, n: int, max_spikes: int, prepared: bool, walls: bool,
                spacing: float = 1.6) -> hh.Simulation:
    """``n`` random (often non-convex) stars with 3..max_spikes spikes, overlapping, in a box."""
    rng = np.random.default_rng(seed)
    b = _builder()
    side = spacing * np.sqrt(n) + 1.0
    if walls:
        b.add_die(hh.Die(side, side))
    for _ in range(n):
        ns = int(rng.integers(3, max_spikes + 1))
        p = hh.Particle.random_star(ns, 1.0, tuple(rng.uniform(0.0, side, 2)), LAW, seed=rng,
                                    angle_jitter=0.6, length_jitter=0.5)
        if prepared:
            eps_p = rng.uniform(-0.3, 0.5, ns)
            lengths = p.ref_lengths * (1.0 - eps_p) * rng.uniform(0.85, 1.0, ns)
            p = hh.Particle(center=p.center, angles=p.angles, ref_lengths=p.ref_lengths,
                            cross_sections=p.cross_sections, law=LAW, rotation=p.rotation,
                            plastic_strain=eps_p, lengths=lengths)
        b.add_particle(p)
    return b.build()


def _lattice_sim(rows: int, cols: int, spikes: int, seed: int) -> hh.Simulation:
    """A dense die: jittered hexagonal lattice of stars whose enveloping circles overlap."""
    rng = np.random.default_rng(seed)
    a = 1.8
    b = _builder().add_die(hh.Die(cols * a + 0.5 * a, rows * a * np.sqrt(3) / 2 + 0.4))
    for r in range(rows):
        for c in range(cols):
            x = (c + 0.5 + 0.5 * (r % 2)) * a + rng.uniform(-0.05, 0.05)
            y = (r + 0.6) * a * np.sqrt(3) / 2 + rng.uniform(-0.05, 0.05)
            b.add_particle(hh.Particle.random_star(spikes, 1.0, (x, y), LAW, seed=rng,
                                                   angle_jitter=0.4, length_jitter=0.15))
    return b.build()


def _inputs(sim: hh.Simulation) -> tuple:
    g = sim.geometry()
    bp = hh.NSquared()
    pairs = bp.particle_pairs(g.center, g.radius)
    wall_pairs = bp.wall_pairs(g.center, g.radius, sim.walls.p0, sim.walls.p1)
    return g, pairs, wall_pairs, sim.walls.p0, sim.walls.p1


def _assert_same(c: Crossings, ref: Crossings) -> None:
    np.testing.assert_array_equal(c.partner, ref.partner)
    np.testing.assert_array_equal(c.wall, ref.wall)
    np.testing.assert_array_equal(c.edge, ref.edge)
    np.testing.assert_allclose(c.distance, ref.distance, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(c.point, ref.point, rtol=0.0, atol=1e-12)


def _assert_on_edge(g, cr: Crossings) -> None:
    """Every particle crossing lies on its recorded edge ``T_e T_next(e)`` of the partner; walls: no edge."""
    on = cr.partner >= 0
    assert np.all(cr.edge[~on] == -1) and np.all(cr.edge[on] >= 0)
    e = cr.edge[on]
    assert np.all(g.owner[e] == cr.partner[on])
    t1, t2 = g.tip[e], g.tip[g.next_spike[e]]
    x = cr.point[on]
    side = (t2 - t1)[:, 0] * (x - t1)[:, 1] - (t2 - t1)[:, 1] * (x - t1)[:, 0]
    scale = np.linalg.norm(t2 - t1, axis=1) * (1.0 + np.linalg.norm(x, axis=1))
    assert np.all(np.abs(side) <= 1e-9 * scale)


def _check_all_modes(sim: hh.Simulation) -> tuple[Crossings, Crossings]:
    args = _inputs(sim)
    ref = binding_crossings(*args, sector=False)
    _assert_on_edge(args[0], ref)
    ref_sector = binding_crossings(*args, sector=True)
    _assert_same(ref_sector, ref)
    full = compiled_crossings(*args, sector=False)
    pruned = compiled_crossings(*args, sector=True)
    _assert_same(full, ref)
    _assert_same(pruned, ref)
    assert full.n_tests == ref.n_tests
    assert pruned.n_tests <= full.n_tests
    return ref, pruned


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 30), max_spikes=st.integers(3, 40),
       prepared=st.booleans(), walls=st.booleans(), spacing=st.floats(0.8, 2.0))
def test_compiled_equals_reference_random(seed: int, n: int, max_spikes: int, prepared: bool,
                                          walls: bool, spacing: float) -> None:
    _check_all_modes(_random_sim(seed, n, max_spikes, prepared, walls, spacing))


def test_compiled_equals_reference_dense_states() -> None:
    for spikes, seed in ((16, 0), (32, 1), (7, 2)):
        ref, pruned = _check_all_modes(_lattice_sim(8, 9, spikes, seed))
        bound = np.isfinite(ref.distance)
        assert bound.mean() > 0.3
        assert (ref.wall[bound] >= 0).any() and (ref.partner[bound] >= 0).any()
        assert pruned.n_tests < 0.5 * (ref.n_tests)


def _square(center: tuple[float, float], length: float = 1.0, rotation: float = 0.0) -> hh.Particle:
    return hh.Particle(center=center, angles=[0.0, np.pi / 2, np.pi, 3 * np.pi / 2],
                       ref_lengths=np.full(4, length), cross_sections=np.ones(4), law=LAW,
                       rotation=rotation)


def test_vertex_hit_and_spike_through_partner_centre() -> None:
    """A spike along the x-axis through b's centre meets b's vertex (-1, 0): one crossing, d = 1.5."""
    sim = _builder().add_particle(_square((-2.5, 0.0), length=2.0)).add_particle(
        _square((-2.0, 0.0))).build()
    ref, _ = _check_all_modes(sim)
    assert ref.partner[0] == 1
    assert abs(ref.distance[0] - 1.5) < 1e-12


def test_parallel_spike_and_wall_do_not_cross() -> None:
    """A spike lying on a wall's line (denominator 0) does not cross it; the others do."""
    b = _builder().add_particle(_square((0.0, 0.0))).add_wall(hh.Wall((-5.0, 0.0), (5.0, 0.0)))
    ref, _ = _check_all_modes(b.build())
    assert ref.wall[0] == -1
    assert ref.wall[1] == 0 and ref.wall[3] == 0


def test_result_does_not_depend_on_particle_order() -> None:
    sim = _random_sim(7, 25, 20, True, True)
    g, pairs, wall_pairs, p0, p1 = _inputs(sim)
    base = compiled_crossings(g, pairs, wall_pairs, p0, p1)
    rng = np.random.default_rng(3)
    for _ in range(3):
        c = compiled_crossings(g, rng.permutation(pairs[:, ::-1]), rng.permutation(wall_pairs),
                               p0, p1)
        _assert_same(c, base)


def _die_run(narrow_phase: str, sector: bool, background: str, steps: int) -> hh.Simulation:
    """A die of 24 mixed stars (5..24 spikes, some prepared) compacted by the punch for ``steps``."""
    rng = np.random.default_rng(11)
    b = (hh.SimulationBuilder().allow_overlaps().narrow_phase(narrow_phase).sector_pruning(sector)
         .integrator("overdamped_euler", dt=0.05, translational_resistance=1.0,
                     rotational_resistance=1.0, background=background)
         .add_die(hh.Die(11.0, 8.2, punch_velocity=0.1, overhang=0.5)))
    for k in range(24):
        x, y = 1.2 + 1.8 * (k % 6) + 0.3 * ((k // 6) % 2), 1.2 + 2.0 * (k // 6)
        ns = int(rng.integers(5, 25))
        p = hh.Particle.random_star(ns, 1.0, (x, y), LAW, seed=rng, angle_jitter=0.5, length_jitter=0.3)
        if k % 3 == 0:
            eps_p = rng.uniform(-0.1, 0.2, ns)
            p = hh.Particle(center=p.center, angles=p.angles, ref_lengths=p.ref_lengths,
                            cross_sections=p.cross_sections, law=LAW, rotation=p.rotation,
                            plastic_strain=eps_p)
        b.add_particle(p)
    sim = b.build()
    sim.metadata["loaded_spike_steps"] = 0

    def count(sim: hh.Simulation) -> None:
        sim.metadata["loaded_spike_steps"] += int((sim.state.force > 0).sum())

    sim.run(steps, [count])
    return sim


def test_whole_simulation_compiled_equals_numpy() -> None:
    """300 steps of a die compaction with NSquared: compiled == numpy reference, both sector modes."""
    for background in ("none", "die"):
        ref = _die_run("numpy", False, background, 300)
        s0 = ref.state
        assert ref.metadata["loaded_spike_steps"] > 3000 and s0.plastic_work > 0
        for sector in (False, True):
            sim = _die_run("numba", sector, background, 300)
            s = sim.state
            for name in ("center", "rotation", "length", "plastic_strain", "force", "strain"):
                np.testing.assert_allclose(getattr(s, name), getattr(s0, name), rtol=1e-12, atol=1e-12,
                                           err_msg=name)
            np.testing.assert_array_equal(s.partner, s0.partner)
            np.testing.assert_array_equal(s.wall, s0.wall)
            np.testing.assert_allclose(sim.wall_force, ref.wall_force, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(sim.last_moment, ref.last_moment, rtol=1e-12, atol=1e-12)
            assert sim.elastic_energy == np.float64(ref.elastic_energy)
            assert abs(s.plastic_work - s0.plastic_work) <= 1e-12 * max(1.0, abs(s0.plastic_work))


def test_compiled_geometry_and_assembly_equal_numpy() -> None:
    from hedgehog.geometry.kernels import compiled_geometry
    from hedgehog.geometry.polygon import frozen_geometry

    sim = _random_sim(5, 30, 30, True, True)
    s = sim.state
    args = (s.center, s.rotation, s.first, s.owner, s.angle, s.sector_key, s.next_spike, s.ref_length,
            s.plastic_strain, s.length)
    g0, g1 = frozen_geometry(*args), compiled_geometry(*args)
    for name in ("direction", "probe_length", "tip", "radius"):
        np.testing.assert_array_equal(getattr(g1, name), getattr(g0, name), err_msg=name)


@pytest.mark.parametrize("parallel", [False, True])
def test_geometry_with_walls_equals_the_separate_passes(monkeypatch: pytest.MonkeyPatch,
                                                        parallel: bool) -> None:
    """The wall test in the geometry's pass gives ``wall_pairs``' rows and lists; cos and sin are numpy's."""
    from hedgehog import compiled
    from hedgehog.geometry import neighbours, shape

    if parallel:
        monkeypatch.setattr(compiled, "PARALLEL_MIN", 0)
    sim = _random_sim(7, 40, 24, True, True)
    s, b = sim.state, sim.walls
    args = (s.center, s.rotation, s.first, s.owner, s.angle, s.sector_key, s.next_spike, s.ref_length,
            s.plastic_strain, s.length, None, None)
    g, walls = shape.geometry_and_walls(*args, b.p0, b.p1)
    g0 = shape.compiled_geometry(*args[:-2])
    for name in ("direction", "probe_length", "tip", "radius"):
        np.testing.assert_array_equal(getattr(g, name), getattr(g0, name), err_msg=name)
    np.testing.assert_array_equal(g.cos_rotation, np.cos(s.rotation))
    np.testing.assert_array_equal(g.sin_rotation, np.sin(s.rotation))
    rows, first, wl = walls
    expected = neighbours.wall_pairs(g.center, g.radius, b.p0, b.p1)
    assert len(expected) > 0
    np.testing.assert_array_equal(rows, expected)
    for got, want in zip((first, wl), neighbours.wall_lists(expected, len(s.center)), strict=True):
        np.testing.assert_array_equal(got, want)
    assert shape.geometry_and_walls(*args, b.p0[:0], b.p1[:0])[1] is None


def test_numba_cos_and_sin_are_numpys() -> None:
    """The geometry takes the rotations' cosines and sines in numba: the same bits as numpy's, here."""
    from hedgehog.geometry import shape

    rng = np.random.default_rng(3)
    phi = np.concatenate([rng.normal(size=20_000) * scale for scale in (1e-3, 1.0, 30.0, 1e4)])
    n = len(phi)
    first = np.arange(n + 1, dtype=np.int64)
    one = np.ones(n)
    out = [np.empty((n, 2)), np.empty((n, 2)), np.empty(n), np.empty(n), np.empty(n), np.empty(n)]
    shape.geometry_serial(np.zeros((n, 2)), phi, first, one, 0 * one, one, 0 * one, one, np.empty((0, 2)),
                          np.empty((0, 2)), *out, np.empty(0, dtype=np.int64))
    np.testing.assert_array_equal(out[4], np.cos(phi))
    np.testing.assert_array_equal(out[5], np.sin(phi))


@settings(max_examples=200, deadline=None)
@given(t1=st.floats(0.0, 2 * np.pi, exclude_max=True), t2=st.floats(0.0, 2 * np.pi, exclude_max=True),
       r=st.floats(1e-3, 1e3))
def test_pseudo_angle_is_monotone_in_the_angle(t1: float, t2: float, r: float) -> None:
    """The narrow phase's sector bounds use a pseudo-angle; it must order directions as the angle does."""
    from hedgehog.geometry.crossing import pseudo_angle

    p1 = pseudo_angle.py_func(r * np.sin(t1), r * np.cos(t1))
    p2 = pseudo_angle.py_func(r * np.sin(t2), r * np.cos(t2))
    assert 0.0 <= p1 <= 4.0 and 0.0 <= p2 <= 4.0
    if t2 - t1 > 1e-12:
        assert p2 >= p1 or (p1 >= 4.0 - 1e-12 and t2 < 1e-12)
    if abs(t2 - t1) > 1e-9:
        slope = abs(p2 - p1) / abs(t2 - t1)
        assert 0.5 - 1e-6 <= slope <= 1.0 + 1e-6


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 40))
def test_cone_lookup_is_cyclic_searchsorted(seed: int, n: int) -> None:
    from hedgehog.geometry.crossing import cone, pseudo_angle

    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    pa = np.array([pseudo_angle.py_func(np.sin(a), np.cos(a)) for a in angles])
    padded = np.concatenate([rng.uniform(0, 4, 5), pa])
    for x in np.concatenate([rng.uniform(0.0, 4.0, 20), pa]):
        expected = int(np.searchsorted(pa, x, side="right")) - 1
        expected = n - 1 if expected < 0 else expected
        assert cone.py_func(padded, 5, n, float(x)) == expected


def test_law_on_indented_spikes_only_equals_whole_group(monkeypatch: pytest.MonkeyPatch) -> None:
    """Evaluating the law on the indented spikes only (large groups) changes nothing beyond rounding."""
    import hedgehog.laws.update as update

    def run(subset: bool) -> hh.Simulation:
        monkeypatch.setattr(update, "SUBSET_MIN", 1 if subset else 10**12)
        monkeypatch.setattr(update, "SUBSET_FRACTION", 1.0)
        rng = np.random.default_rng(5)
        b = (_builder().add_die(hh.Die(9.0, 7.0, punch_velocity=0.1))
             .integrator("overdamped_euler", dt=0.05, translational_resistance=1.0,
                         rotational_resistance=1.0, background="die"))
        for k in range(16):
            law = hh.Prandtl(E=rng.uniform(0.5, 2.0, 12), yield_stress=0.02 * (1 + k % 3))
            b.add_particle(hh.Particle.random_star(12, 1.0, (1.2 + 2.1 * (k % 4), 1.2 + 1.8 * (k // 4)), law,
                                                   seed=rng))
        sim = b.build()
        sim.run(200)
        return sim

    whole, subset = run(False), run(True)
    assert subset.state.plastic_work > 0
    for name in ("center", "rotation", "length", "plastic_strain", "force"):
        np.testing.assert_allclose(getattr(subset.state, name), getattr(whole.state, name), rtol=1e-12,
                                   atol=1e-12, err_msg=name)
    assert subset.elastic_energy == pytest.approx(whole.elastic_energy, rel=1e-12)


def test_pool_never_reuses_an_array_still_referenced(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pooled outputs are reused only once nothing but the pool holds them."""
    from hedgehog.geometry import pool

    monkeypatch.setattr(pool, "MIN_BYTES", 0)
    sim = _die_run("numba", True, "none", 5)
    sim.detection.pool.clear()
    sim.run(3)
    kept = sim.last
    snapshot = {name: getattr(kept.geometry, name).copy() for name in ("direction", "tip", "probe_length")}
    point, dist = kept.crossings.point.copy(), kept.crossings.distance.copy()
    sim.run(20)
    for name, value in snapshot.items():
        np.testing.assert_array_equal(getattr(kept.geometry, name), value)
    np.testing.assert_array_equal(kept.crossings.point, point)
    np.testing.assert_array_equal(kept.crossings.distance, dist)
    held = sim.detection.pool.n_arrays
    assert held <= 40, held
    ids = {id(a) for v in sim.detection.pool._arrays.values() for a in v}
    sim.run(20)
    assert sim.detection.pool.n_arrays == held, "released arrays are reused, not replaced"
    assert {id(a) for v in sim.detection.pool._arrays.values() for a in v} == ids


def test_whole_simulation_does_not_depend_on_particle_order() -> None:
    """The same die with its particles listed in another order: same motion (docs/model.md §2)."""
    rng = np.random.default_rng(21)
    parts = [hh.Particle.random_star(int(rng.integers(6, 20)), 1.0,
                                     (1.2 + 2.0 * (k % 5), 1.2 + 1.9 * (k // 5)), LAW, seed=rng)
             for k in range(20)]

    def run(order: np.ndarray) -> hh.Simulation:
        b = (_builder().add_die(hh.Die(10.2, 7.9, punch_velocity=0.1))
             .add_particles([parts[i] for i in order]))
        sim = b.build()
        sim.run(150)
        return sim

    base = run(np.arange(20))
    assert base.state.plastic_work > 0
    order = rng.permutation(20)
    other = run(order)
    np.testing.assert_allclose(other.state.center, base.state.center[order], rtol=0, atol=1e-10)
    np.testing.assert_allclose(other.state.rotation, base.state.rotation[order], rtol=0, atol=1e-10)
    np.testing.assert_allclose(other.wall_force, base.wall_force, rtol=1e-9, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40), max_spikes=st.integers(3, 30),
       walls=st.booleans(), spacing=st.floats(0.8, 1.6))
def test_gathering_assembly_equals_the_scattering_kernel(seed: int, n: int, max_spikes: int, walls: bool,
                                                         spacing: float) -> None:
    """Forces gathered particle by particle over the partner lists: the serial scatter's, to rounding.

    The gather groups each partner's spikes before adding them (a fixed order, whatever the
    threads); the recorded contacts and the wall forces are the scatter's bits.
    """
    from hedgehog.geometry import kernels

    sim = _random_sim(seed, n, max_spikes, True, walls, spacing)
    g, _, _, cr = sim.detect()
    assert cr.lists is not None
    rng = np.random.default_rng(seed)
    f = np.where(rng.random(len(cr.distance)) < 0.8, rng.uniform(0.0, 1.0, len(cr.distance)), 0.0)
    f[np.isinf(cr.distance)] = 0.0
    t, w = sim.topology, len(sim.walls)
    extra_f, extra_m = rng.normal(size=(t.n_particles, 2)), rng.normal(size=t.n_particles)
    c1 = np.empty((t.n_spikes, 2))
    ref = kernels.assemble(t.owner, t.first, g.direction, f, cr.partner, cr.wall, cr.point, g.center, extra_f,
                           extra_m, w, c1)
    c2 = np.empty((t.n_spikes, 2))
    sp, sw = np.empty(t.n_spikes, dtype=np.int64), np.empty(t.n_spikes, dtype=np.int64)
    force, moment, wall_force = kernels.assemble_gather(t.first, g.direction, f, cr.partner, cr.wall,
                                                        cr.distance, g.center, extra_f, extra_m, w, cr.lists,
                                                        c2, sp, sw)
    for got, want in ((wall_force, ref[2]), (sp, ref[3]), (sw, ref[4]), (c2, c1)):
        np.testing.assert_array_equal(got, want)
    scale = 1.0 + np.abs(ref[0]).max() + np.abs(extra_f).max()
    np.testing.assert_allclose(force, ref[0], rtol=0, atol=1e-14 * scale)
    np.testing.assert_allclose(moment, ref[1], rtol=0, atol=1e-14 * (1.0 + np.abs(ref[1]).max()))


@pytest.mark.parametrize("parallel", [False, True])
def test_compiled_euler_advance_equals_numpy(monkeypatch: pytest.MonkeyPatch, parallel: bool) -> None:
    """The compiled Euler move (no background flow): numpy's ``c + (F / r_t) dt`` bit for bit."""
    from hedgehog import compiled
    from hedgehog.integrators import euler

    if parallel:
        monkeypatch.setattr(compiled, "PARALLEL_MIN", 0)
    rng = np.random.default_rng(8)
    n = 500
    c, f = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)) * 1e3
    phi, m = rng.normal(size=n), rng.normal(size=n) * 10.0
    integ = hh.OverdampedEuler(dt=1.3e-3, translational_resistance=7.0, rotational_resistance=0.3)
    sim = _random_sim(1, 5, 8, True, True)
    assert euler._plain(c, phi, f, m)
    got = integ.advance(c, phi, f, m, sim.walls)
    np.testing.assert_array_equal(got[0], c + f / 7.0 * 1.3e-3)
    np.testing.assert_array_equal(got[1], phi + m * (1.3e-3 / 0.3))
