"""The public strategies draw what they promise: star-shaped particles, configurations without overlap."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings

import hedgehog.testing as kit
from hedgehog import OverdampedEuler, SimulationBuilder
from hedgehog.broadphase import brute_force_pairs
from hedgehog.testing.strategies import MAX_GAP, dense_configurations, envelope_radius, star_particles

EULER = OverdampedEuler(dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0)


@settings(max_examples=40, deadline=None)
@given(star_particles(plastic_strain=0.2))
def test_star_particles_are_star_shaped_and_build(p) -> None:
    a = p.angles
    gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
    assert a[0] >= 0 and a[-1] < 2 * np.pi and np.all(gaps > 0) and np.all(gaps < MAX_GAP * np.pi + 1e-12)
    np.testing.assert_allclose(gaps.sum(), 2 * np.pi, rtol=1e-12)
    assert np.all(p.plastic_strain >= 0) and np.all(p.plastic_strain <= 0.2)
    sim = SimulationBuilder().add_particle(p).integrator(EULER).build()
    assert sim.area[0] > 0


@settings(max_examples=30, deadline=None)
@given(dense_configurations(die=True, punch_velocity=0.1))
def test_dense_configurations_do_not_overlap_each_other_or_the_die(config) -> None:
    ps = config.particles
    c = np.array([p.center for p in ps])
    r = np.array([envelope_radius(p) for p in ps])
    assert len(brute_force_pairs(c, r)) == 0
    lo = c - r[:, None]
    hi = c + r[:, None]
    assert np.all(lo > 0) and hi[:, 0].max() < config.die.width and hi[:, 1].max() < config.die.height
    sim = config.builder().integrator(EULER).build()
    sim.step()
    assert np.all(sim.spike_force == 0)


def test_package_reexports_every_kit() -> None:
    for name in ("check_spike_law", "check_broad_phase", "check_integrator", "check_constraint",
                 "star_particles", "dense_configurations", "strain_paths"):
        assert callable(getattr(kit, name)), name
    assert {"check_integrator", "check_constraint"} <= set(kit.__all__)
