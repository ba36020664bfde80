"""The spike-edge test of docs/model.md §2.2 on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hedgehog as hh
from hedgehog.broadphase import NSquared

LAW = hh.Prandtl(E=100.0, yield_stress=1.0)


def crossings(particles, walls=(), sector=True):
    b = hh.SimulationBuilder().add_particles(particles).allow_overlaps()
    for w in walls:
        b.add_wall(w)
    b.integrator("overdamped_euler", dt=1.0, translational_resistance=1.0, rotational_resistance=1.0)
    sim = b.sector_pruning(sector).build()
    return sim, sim.detect()[3]


@pytest.mark.parametrize("sector", [True, False])
def test_a_spike_aimed_at_a_vertex_crosses_exactly_one_edge(sector: bool) -> None:
    # Square 2 (rotated by pi/4 -> a vertex points at -x) sits on the x-axis, aimed at by spike 0 of 1.
    p1 = hh.Particle.regular(4, 1.0, (0.0, 0.0), LAW)
    p2 = hh.Particle.regular(4, 1.0, (1.9, 0.0), LAW, rotation=0.0)
    sim, cr = crossings([p1, p2], sector=sector)
    assert cr.partner[0] == 1
    assert cr.distance[0] == pytest.approx(0.9, abs=1e-15)
    # The half-open rule counted one edge: the candidate list has one entry for spike 0
    g = sim.detect()[0]
    from hedgehog.geometry.narrowphase import _solve

    e = np.arange(4, 8)
    t = g.tip
    _, _, ok = _solve(np.repeat(g.center[:1] + g.direction[:1], 4, axis=0),
                       np.repeat(g.center[:1], 4, axis=0), t[e], t[g.next_spike[e]])
    assert ok.sum() == 1


def test_parallel_segments_do_not_cross() -> None:
    p = hh.Particle.regular(4, 1.0, (0.0, 0.0), LAW, rotation=0.3)
    u = np.array([math.cos(0.3), math.sin(0.3)])
    collinear = hh.Wall(0.2 * u, 0.9 * u)
    offset = hh.Wall(0.2 * u + (0.0, 1e-9), 0.9 * u + (0.0, 1e-9))
    for wall in (collinear, offset):
        _, cr = crossings([p], [wall])
        assert cr.wall[0] == -1
    _, cr = crossings([p], [hh.Wall(0.5 * u + (0.0, -0.1), 0.5 * u + (0.0, 0.1))])
    assert cr.wall[0] == 0 and cr.distance[0] == pytest.approx(0.5)


def test_the_binding_crossing_is_the_one_nearest_the_spike_centre() -> None:
    p = hh.Particle.regular(4, 1.0, (0.0, 0.0), LAW)
    walls = [hh.Wall((0.8, -1), (0.8, 1), name="far"), hh.Wall((0.6, -1), (0.6, 1), name="near")]
    _, cr = crossings([p], walls)
    assert cr.wall[0] == 1 and cr.distance[0] == pytest.approx(0.6)
    np.testing.assert_allclose(cr.point[0], [0.6, 0.0])
    # ... also against a particle edge closer than a wall
    q = hh.Particle.regular(4, 1.0, (1.2, 0.0), LAW, rotation=math.pi / 4)
    _, cr = crossings([p, q], walls)
    assert cr.partner[0] == 1 and cr.wall[0] == -1
    assert cr.distance[0] == pytest.approx(1.2 - math.cos(math.pi / 4))


def test_probe_uses_the_reference_length_not_the_current_one() -> None:
    # A spike shortened plastically (l = 0.7) still probes with L = 1 (docs/model.md §1).
    eps_p = np.array([0.3, 0, 0, 0])
    p = hh.Particle(center=(0, 0), angles=[0, math.pi / 2, math.pi, 3 * math.pi / 2],
                    ref_lengths=[1, 1, 1, 1], cross_sections=[1, 1, 1, 1], law=LAW, plastic_strain=eps_p)
    sim, cr = crossings([p], [hh.Wall((0.85, -1), (0.85, 1))])
    assert cr.wall[0] == 0 and cr.distance[0] == pytest.approx(0.85)
    sim.step()
    assert sim.spike_force[0] == 0.0 and sim.spike_length[0] == pytest.approx(0.7)
    # A spike lengthened beyond L (eps_p < 0, as a constraint may do) probes with L (1 - eps_p).
    p2 = hh.Particle(center=(0, 0), angles=p.angles, ref_lengths=p.ref_lengths,
                     cross_sections=p.cross_sections, law=LAW, plastic_strain=[-0.2, 0, 0, 0])
    sim, cr = crossings([p2], [hh.Wall((1.1, -1), (1.1, 1))])
    assert cr.wall[0] == 0 and cr.distance[0] == pytest.approx(1.1)


def test_no_spike_crosses_its_own_particle_and_walls_own_no_spikes() -> None:
    p = hh.Particle.random_star(12, 1.0, (0, 0), LAW, seed=3, angle_jitter=0.9, length_jitter=0.6)
    sim, cr = crossings([p], [hh.Wall((-3, 0.0), (3, 0.0))])
    assert np.all(cr.partner == -1)
    crossing = cr.wall >= 0
    assert crossing.any()
    np.testing.assert_allclose(cr.point[crossing, 1], 0.0, atol=1e-15)
    assert isinstance(sim.broad_phase, NSquared)
