"""``OverdampedEuler.length_mixing``: the explicit step commits ``l + alpha (l_new - l)`` as the edge lengths
(docs/model.md §5, the jitter; docs/quasistatic.md 4.5.14, the frozen step's period-2 oscillation)."""

from __future__ import annotations

import numpy as np
import pytest

import hedgehog as hh
from hedgehog.diagnostics import Monitor
from tests import scenes

LAW = hh.Prandtl(E=100.0, yield_stress=5.0)


def boxed(alpha: float, seed: int = 1, dt: float = 0.04) -> hh.Simulation:
    """36 overlapping random stars of 12-16 spikes in a fixed box (kappa about 0.5)."""
    ps = scenes.random_particles(seed, 36, spikes=(12, 16), spacing=1.5, law=LAW)
    lo = np.min([p.center for p in ps], axis=0) - 1.3
    hi = np.max([p.center for p in ps], axis=0) + 1.3
    b = hh.SimulationBuilder().add_particles(ps)
    for w in scenes.box_walls(lo[0], lo[1], hi[0], hi[1]):
        b.add_wall(w)
    b.integrator("overdamped_euler", dt=dt, translational_resistance=50.0, rotational_resistance=50.0,
                 length_mixing=alpha)
    return b.broad_phase("nsquared").allow_overlaps().build()


def test_a_step_commits_the_mixed_lengths_and_moves_as_the_frozen_step() -> None:
    plain, mixed = boxed(1.0), boxed(0.5)
    before = mixed.state.length.copy()
    plain.step()
    mixed.step()
    np.testing.assert_array_equal(mixed.state.center, plain.state.center)
    np.testing.assert_array_equal(mixed.state.rotation, plain.state.rotation)
    np.testing.assert_array_equal(mixed.state.force, plain.state.force)
    np.testing.assert_array_equal(mixed.state.length, before + 0.5 * (plain.state.length - before))
    assert np.any(mixed.state.length != plain.state.length)


def test_the_default_is_the_papers_frozen_step() -> None:
    sim = boxed(1.0)
    assert sim.integrator.length_mixing == 1.0
    inc = sim.integrator.increment(sim.problem)
    assert inc.length is None  # the commit takes the evaluation's lengths, as before


def test_mixing_damps_the_period_two_oscillation_of_the_lengths() -> None:
    counts = {}
    for alpha in (1.0, 0.5):
        sim, mon = boxed(alpha), Monitor()
        sim.run(300, [mon])
        counts[alpha] = mon.alternating_steps
    assert counts[1.0] >= 20
    assert counts[0.5] <= counts[1.0] / 10


@pytest.mark.parametrize("alpha", [0.0, -0.5, 1.5, float("nan")])
def test_length_mixing_outside_its_range_is_refused(alpha: float) -> None:
    with pytest.raises(hh.ValidationError, match=r"integrator.length_mixing: must be in \(0, 1\]"):
        boxed(alpha)


def test_length_mixing_is_refused_with_a_constraint_that_sets_the_lengths() -> None:
    ps = scenes.random_particles(1, 4, spacing=2.5, law=LAW)
    b = (hh.SimulationBuilder().add_particles(ps)
         .integrator("overdamped_euler", dt=0.01, translational_resistance=50.0, rotational_resistance=50.0,
                     length_mixing=0.5)
         .constraint("area_plastic"))
    with pytest.raises(hh.ValidationError, match=r"integrator.length_mixing: must be 1 with the constraint"):
        b.build()
