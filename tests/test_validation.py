"""The builder rejects bad input before any work, naming particle, spike and field (issue 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hedgehog as hh

LAW = hh.Prandtl(E=100.0, yield_stress=1.0)
ANGLES = [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]


def make(**changes):
    fields = dict(center=(0.0, 0.0), angles=ANGLES, ref_lengths=[1.0] * 4, cross_sections=[1.0] * 4,
                  law=LAW)
    fields.update(changes)
    return hh.Particle(**fields)


def build(*particles, walls=(), allow=False):
    b = hh.SimulationBuilder()
    b.add_particles(particles)
    for w in walls:
        b.add_wall(w)
    b.integrator("overdamped_euler", dt=0.1, translational_resistance=1.0, rotational_resistance=1.0)
    if allow:
        b.allow_overlaps()
    return b.build()


@pytest.mark.parametrize(("changes", "field", "text"), [
    (dict(angles=[0.0, 1.0], ref_lengths=[1, 1], cross_sections=[1, 1]), "particle[1].angles",
     "at least 3 spikes"),
    (dict(angles=[0.0, 0.5, 1.0, 1.5]), "particle[1].spike[3].angles", "not star-shaped"),
    (dict(angles=[0.0, 2.0, 1.0, 4.0]), "particle[1].spike[2].angles", "strictly increasing"),
    (dict(angles=[0.0, 1.5, 3.0, 7.0]), "particle[1].spike[3].angles", "[0, 2 pi)"),
    (dict(ref_lengths=[1.0, 0.0, 1.0, 1.0]), "particle[1].spike[1].ref_lengths", "> 0"),
    (dict(ref_lengths=[1.0, 1.0, np.nan, 1.0]), "particle[1].spike[2].ref_lengths", "finite"),
    (dict(cross_sections=[1.0, 1.0, 1.0, -2.0]), "particle[1].spike[3].cross_sections", "> 0"),
    (dict(cross_sections=[1.0, np.inf, 1.0, 1.0]), "particle[1].spike[1].cross_sections", "finite"),
    (dict(ref_lengths=[1.0, 1.0, 1.0]), "particle[1].ref_lengths", "3 values for 4 spikes"),
    (dict(law=hh.Prandtl(E=0.0, yield_stress=1.0)), "particle[1].law.E", "> 0"),
    (dict(law=hh.Prandtl(E=1.0, yield_stress=-1.0)), "particle[1].law.yield_stress", "> 0"),
    (dict(law=hh.Prandtl(E=math.inf, yield_stress=1.0)), "particle[1].law.E", "finite"),
    (dict(law=hh.Prandtl(E=[1.0, 2.0], yield_stress=1.0)), "particle[1].law", "2 values for 4"),
    (dict(center=(np.nan, 0.0)), "particle[1].center", "finite"),
    (dict(plastic_strain=[0.0, 1.0, 0.0, 0.0]), "particle[1].plastic_strain", "< 1"),
    (dict(lengths=[1.0, 1.0, 0.0, 1.0]), "particle[1].lengths", "> 0"),
])
def test_bad_particles_are_rejected_with_their_field(changes, field, text) -> None:
    good = make(center=(-5.0, 0.0))
    bad = make(**{"center": (5.0, 0.0), **changes})
    with pytest.raises(hh.ValidationError) as info:
        build(good, bad)
    assert info.value.field == field
    assert text in str(info.value)


@pytest.mark.parametrize(("params", "field"), [
    (dict(dt=0.0, translational_resistance=1.0, rotational_resistance=1.0), "integrator.dt"),
    (dict(dt=-1.0, translational_resistance=1.0, rotational_resistance=1.0), "integrator.dt"),
    (dict(dt=math.nan, translational_resistance=1.0, rotational_resistance=1.0), "integrator.dt"),
    (dict(dt=1.0, translational_resistance=0.0, rotational_resistance=1.0),
     "integrator.translational_resistance"),
    (dict(dt=1.0, translational_resistance=1.0, rotational_resistance=math.inf),
     "integrator.rotational_resistance"),
    (dict(dt=1.0, translational_resistance=1.0, rotational_resistance=1.0, background="affine"),
     "integrator.background"),
])
def test_bad_integrator_parameters_are_rejected(params, field) -> None:
    with pytest.raises(hh.ValidationError) as info:
        hh.SimulationBuilder().add_particle(make()).integrator("overdamped_euler", **params).build()
    assert info.value.field == field


def test_initial_overlap_between_particles_is_rejected_unless_allowed() -> None:
    a, b = make(center=(0.0, 0.0)), make(center=(1.5, 0.0), rotation=math.pi / 4)
    with pytest.raises(hh.ValidationError) as info:
        build(a, b)
    assert info.value.field == "particle[0].spike[0]"
    assert "overlaps particle[1]" in str(info.value)
    sim = build(a, b, allow=True)
    assert sim.n_particles == 2


def test_initial_overlap_with_a_wall_is_rejected_unless_allowed() -> None:
    wall = hh.Wall((0.9, -2.0), (0.9, 2.0), name="right")
    with pytest.raises(hh.ValidationError, match=r"overlaps wall\[0\] \('right'\)"):
        build(make(), walls=[wall])
    build(make(), walls=[wall], allow=True)


def test_touching_is_not_overlapping_and_a_prepared_state_is_accepted() -> None:
    # A spike plastically shortened to 0.8 may sit 0.85 from a wall: the probe crosses but no overlap.
    p = make(plastic_strain=[0.2, 0.0, 0.0, 0.0])
    sim = build(p, walls=[hh.Wall((0.85, -2.0), (0.85, 2.0))])
    assert sim.spike_length[0] == pytest.approx(0.8)


def test_missing_pieces_are_named() -> None:
    with pytest.raises(hh.ValidationError, match="particles"):
        hh.SimulationBuilder().integrator("overdamped_euler", dt=1, translational_resistance=1,
                                          rotational_resistance=1).build()
    with pytest.raises(hh.ValidationError, match="integrator"):
        hh.SimulationBuilder().add_particle(make()).build()
    with pytest.raises(hh.ValidationError, match=r"particle\[0\]\.law"):
        build(make(law=None))
    with pytest.raises(hh.ValidationError, match="n_spikes"):
        hh.Particle.random_star(2, 1.0, (0, 0), LAW, seed=1)
    with pytest.raises(hh.ValidationError, match=r"die\.width"):
        hh.SimulationBuilder().add_die(hh.Die(width=-1.0, height=1.0))
