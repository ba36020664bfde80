"""Property tests over random star-shaped particles and configurations (issue 2, test 4)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from tests.scenes import box_around, build, random_particles, transformed, transformed_wall

SETTINGS = settings(max_examples=25, deadline=None)
seeds = st.integers(0, 2**31 - 1)
sizes = st.integers(2, 12)


def shoelace(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def wall_moment(sim: hh.Simulation) -> float:
    """Moment about the origin of the forces the particles exert on the walls."""
    s = sim.state
    on = s.wall >= 0
    f = s.force[on, None] * sim.last.geometry.direction[on]  # directions the step used
    x = s.contact_point[on]
    return float(np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]))


@SETTINGS
@given(seed=seeds, n=sizes, steps=st.integers(0, 4))
def test_polygon_area_is_the_shoelace_area_of_the_tips(seed: int, n: int, steps: int) -> None:
    sim = build(random_particles(seed, n, spacing=1.7))
    sim.run(steps)
    tips = sim.state.tips
    for p in range(sim.n_particles):
        assert np.isclose(sim.area[p], shoelace(tips[sim.spike_slice(p)]), rtol=1e-12, atol=1e-12)


@SETTINGS
@given(seed=seeds, n=sizes)
def test_forces_nonnegative_newton_and_moment_balance_at_every_step(seed: int, n: int) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    sim = build(parts, box_around(parts))
    for _ in range(6):
        sim.step()
        assert np.all(sim.spike_force >= 0.0)
        F, m = sim.last_force, sim.last_moment
        c = sim.last.geometry.center  # the centres the forces acted on (the state has moved on)
        scale = max(1.0, float(np.abs(sim.spike_force).sum()))
        total = F.sum(axis=0) + sim.wall_force.sum(axis=0)
        np.testing.assert_allclose(total, 0.0, atol=1e-12 * scale)
        moment = float(np.sum(c[:, 0] * F[:, 1] - c[:, 1] * F[:, 0]) + m.sum()) + wall_moment(sim)
        assert abs(moment) <= 1e-11 * scale * 10


@SETTINGS
@given(seed=seeds, n=sizes)
def test_particle_particle_forces_sum_to_zero_without_walls(seed: int, n: int) -> None:
    sim = build(random_particles(seed, n, spacing=1.5))
    for _ in range(4):
        sim.step()
        c = sim.last.geometry.center
        F, m = sim.last_force, sim.last_moment
        scale = max(1.0, float(sim.spike_force.sum()))
        np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-12 * scale)
        assert abs(float(np.sum(c[:, 0] * F[:, 1] - c[:, 1] * F[:, 0]) + m.sum())) <= 1e-10 * scale


@SETTINGS
@given(seed=seeds, n=sizes, dx=st.floats(-50, 50), dy=st.floats(-50, 50),
       angle=st.floats(0.0, 2 * np.pi))
def test_translating_and_rotating_the_scene_transforms_the_results(
        seed: int, n: int, dx: float, dy: float, angle: float) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    walls = box_around(parts)
    shift = np.array([dx, dy])
    ref = build(parts, walls)
    moved = build([transformed(p, shift, angle) for p in parts],
                  [transformed_wall(w, shift, angle) for w in walls])
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    for _ in range(4):
        ref.step()
        moved.step()
        scale = 1.0 + float(ref.spike_force.max(initial=0.0))
        np.testing.assert_allclose(moved.spike_force, ref.spike_force, atol=1e-8 * scale)
        np.testing.assert_allclose(moved.centers, ref.centers @ rot.T + shift, atol=1e-9)
        np.testing.assert_allclose(moved.rotations, ref.rotations + angle, atol=1e-9)
        np.testing.assert_allclose(moved.plastic_strain, ref.plastic_strain, atol=1e-9)
        np.testing.assert_allclose(moved.wall_force, ref.wall_force @ rot.T, atol=1e-8 * scale)
        np.testing.assert_array_equal(moved.contact_partner, ref.contact_partner)


@SETTINGS
@given(seed=seeds, n=sizes, perm_seed=seeds)
def test_permuting_the_particle_order_permutes_the_results(seed: int, n: int, perm_seed: int) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    walls = box_around(parts)
    perm = np.random.default_rng(perm_seed).permutation(n)
    ref = build(parts, walls)
    other = build([parts[i] for i in perm], walls)
    inverse = np.argsort(perm)
    for _ in range(4):
        ref.step()
        other.step()
        np.testing.assert_allclose(other.centers, ref.centers[perm], atol=1e-12)
        np.testing.assert_allclose(other.rotations, ref.rotations[perm], atol=1e-12)
        np.testing.assert_allclose(other.area, ref.area[perm], atol=1e-12)
        np.testing.assert_allclose(other.wall_force, ref.wall_force, atol=1e-10)
        for k in range(n):
            mine, theirs = other.spike_slice(k), ref.spike_slice(int(perm[k]))
            np.testing.assert_allclose(other.spike_force[mine], ref.spike_force[theirs], atol=1e-12)
            partner = other.contact_partner[mine]
            mapped = np.where(partner >= 0, perm[np.maximum(partner, 0)], -1)
            np.testing.assert_array_equal(mapped, ref.contact_partner[theirs])
    assert inverse.shape == (n,)


@SETTINGS
@given(seed=seeds, n=sizes)
def test_sector_pruning_gives_the_all_edges_result(seed: int, n: int) -> None:
    parts = random_particles(seed, n, spacing=1.4)
    walls = box_around(parts)
    a = build(parts, walls)
    b = build(parts, walls, sector_pruning=False)
    for _ in range(5):
        da, db = a.step(), b.step()
        assert da.crossings.n_tests <= db.crossings.n_tests
        np.testing.assert_array_equal(a.spike_force, b.spike_force)
        np.testing.assert_array_equal(a.centers, b.centers)
        np.testing.assert_array_equal(a.contact_partner, b.contact_partner)


def test_the_random_scenes_are_in_contact_so_the_properties_are_not_vacuous() -> None:
    touching_walls = 0
    for seed in range(20):
        parts = random_particles(seed, 6, spacing=1.5)
        sim = build(parts, box_around(parts))
        sim.step()
        assert np.count_nonzero(sim.contact_partner >= 0) >= 2
        touching_walls += bool(np.any(sim.contact_wall >= 0))
    assert touching_walls >= 15
