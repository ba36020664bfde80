"""hedgehog.stress: the Love-Weber particle stress against closed forms, its sum against the boundary, the
moment in its skew part, and the scalars (pressure, von Mises) of known stresses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog import stress
from tests.scenes import box_around, build, random_particles

E, SIGMA_Y = 100.0, 1e6  # elastic throughout


def squeezed_particle(r: float = 1.0, gap: float = 0.95) -> hh.Simulation:
    """A regular 4-spike particle (spikes along +-x, +-y) between two walls at y = +-gap r."""
    law = hh.Prandtl(E=E, yield_stress=SIGMA_Y)
    p = hh.Particle.regular(4, r, (0.0, 0.0), law)
    walls = [hh.Wall((-2.0, -gap * r), (2.0, -gap * r), name="bottom"),
             hh.Wall((2.0, gap * r), (-2.0, gap * r), name="top")]
    sim = build([p], walls)
    sim.step()
    return sim


def test_a_particle_squeezed_between_two_walls_has_the_closed_form_stress() -> None:
    r, gap = 1.0, 0.95
    sim = squeezed_particle(r, gap)
    a_spike = sim.topology.cross_section[1]
    f = E * a_spike * (1.0 - gap)  # strain (L - d) / L with d = gap r, L = r
    np.testing.assert_allclose(sim.state.force, [0.0, f, 0.0, f], rtol=1e-12)
    area = 2.0 * r * gap * r  # four right triangles of legs r (free) and gap r (indented)
    np.testing.assert_allclose(sim.area, [area], rtol=1e-12)
    c = stress.contacts(sim)
    assert sorted(c.wall.tolist()) == [0, 1] and np.all(c.partner == -1)
    sigma = stress.particle_stress(c, sim.last.configuration.center, sim.area)[0]
    np.testing.assert_allclose(sigma, [[0.0, 0.0], [0.0, -2.0 * gap * r * f / area]], atol=1e-15)
    assert stress.pressure(sigma) == pytest.approx(gap * r * f / area, rel=1e-12)
    assert stress.von_mises(sigma) == pytest.approx(np.sqrt(3.0) * gap * r * f / area, rel=1e-12)
    np.testing.assert_allclose(stress.boundary_moment(c), sigma * area, atol=1e-15)
    np.testing.assert_allclose(stress.contact_force(c, 1), [[0.0, 0.0]], atol=1e-15)
    assert stress.coordination(c, 1, 2).tolist() == [2]
    assert stress.contact_count(c, 1).tolist() == [2]


def test_scalars_of_known_stresses() -> None:
    s, p, tau = 3.0, 2.0, 1.5
    uniaxial = np.array([[0.0, 0.0], [0.0, -s]])
    hydrostatic = -p * np.eye(2)
    shear = np.array([[0.0, tau], [tau, 0.0]])
    skew = np.array([[0.0, tau], [-tau, 0.0]])
    got = np.stack([uniaxial, hydrostatic, shear, skew])
    np.testing.assert_allclose(stress.pressure(got), [s / 2, p, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(stress.von_mises(got), [np.sqrt(3.0) / 2 * s, 0.0, np.sqrt(3.0) * tau, 0.0],
                               atol=1e-15)
    # von Mises is sqrt(3 J2) of the deviator in the plane: invariant under rotation, blind to pressure
    rot = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    turned = rot @ got @ rot.T
    np.testing.assert_allclose(stress.von_mises(turned), stress.von_mises(got), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(stress.pressure(turned), stress.pressure(got), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(stress.von_mises(got - 7.0 * np.eye(2)), stress.von_mises(got), rtol=1e-14)
    dev = got - np.trace(got, axis1=1, axis2=2)[:, None, None] / 2 * np.eye(2)
    sym = 0.5 * (dev + dev.transpose(0, 2, 1))
    np.testing.assert_allclose(stress.von_mises(got), np.sqrt(1.5 * np.sum(sym * sym, axis=(1, 2))),
                               rtol=1e-14)


def dense_scene(seed: int, n: int) -> hh.Simulation:
    """Random overlapping stars in a box with a moving lid, a few steps in: contacts between particles
    and with the walls."""
    parts = random_particles(seed, n, spacing=1.6)
    sim = build(parts, box_around(parts, reach=1.0, speed=0.5))
    sim.run(3)
    return sim


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 9))
def test_particle_stresses_add_up_to_the_boundary(seed: int, n: int) -> None:
    sim = dense_scene(seed, n)
    c = stress.contacts(sim)
    assert len(c) > 0
    center = sim.state.center
    f_p = stress.contact_force(c, n)
    np.testing.assert_allclose(f_p, sim.last.particle_force, rtol=1e-12, atol=1e-12 * np.abs(f_p).max())
    total = np.sum(sim.area[:, None, None] * stress.particle_stress(c, center, sim.area), axis=0)
    lhs = total + np.einsum("pi,pj->ij", center, f_p)
    rhs = stress.boundary_moment(c)
    scale = np.abs(c.point).max() * np.abs(c.force).max() * len(c)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-13 * scale)
    # the walls' recorded forces are the sums of their spikes' contact forces
    on = c.wall >= 0
    wall_force = np.zeros((len(sim.boundary), 2))
    np.add.at(wall_force, c.wall[on], c.force[on])
    np.testing.assert_allclose(wall_force, sim.boundary.force, rtol=1e-12, atol=1e-14 * scale)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 9))
def test_the_skew_part_is_the_contact_moment_about_the_evaluated_centres(seed: int, n: int) -> None:
    sim = dense_scene(seed, n)
    c = stress.contacts(sim)
    m = stress.first_moment(c, sim.last.configuration.center)
    scale = max(float(np.abs(m).max()), 1e-300)
    np.testing.assert_allclose(m[:, 0, 1] - m[:, 1, 0], sim.last.moment, rtol=0, atol=1e-12 * scale)
    # and a shift dc of the centres changes A sigma by -dc (x) F_p
    dc = np.random.default_rng(seed).normal(size=(n, 2))
    shifted = stress.first_moment(c, sim.last.configuration.center + dc)
    f_p = stress.contact_force(c, n)
    np.testing.assert_allclose(shifted, m - dc[:, :, None] * f_p[:, None, :], rtol=0, atol=1e-12 * scale)


def test_own_spikes_give_a_symmetric_stress_about_the_evaluated_centre() -> None:
    sim = squeezed_particle(gap=0.9)
    sim.run(5)
    c = stress.contacts(sim)
    m = stress.first_moment(c, sim.last.configuration.center)[0]
    assert m[0, 1] == pytest.approx(m[1, 0], abs=1e-15 * np.abs(m).max())


def test_no_contacts_no_stress() -> None:
    law = hh.Prandtl(E=E, yield_stress=1.0)
    sim = build([hh.Particle.regular(6, 1.0, (0.0, 0.0), law), hh.Particle.regular(6, 1.0, (5.0, 0.0), law)])
    sim.step()
    c = stress.contacts(sim)
    assert len(c) == 0
    np.testing.assert_array_equal(stress.particle_stress(c, sim.state.center, sim.area), 0.0)
    np.testing.assert_array_equal(stress.boundary_moment(c), 0.0)
    assert stress.coordination(c, 2, 0).tolist() == [0, 0]
