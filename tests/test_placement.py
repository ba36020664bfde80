"""Random placement: no overlaps, the packing fraction reached, reproducible from the seed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog.config import parse_config
from hedgehog.errors import ConfigError
from hedgehog.placement import assign_materials, particles_from_config, place, random_shapes, star_area
from hedgehog.runner import build_simulation


def config(count: int, packing: float, width: float, seed: int = 0, **particles: Any) -> Any:
    return parse_config({
        "particles": {"count": count, "spikes": 16, "radius": 1.0, "seed": seed,
                      "packing_fraction": packing, **particles},
        "material": {"E": 100.0, "yield_stress": 5.0},
        "die": {"width": width, "stages": [{"kind": "compact", "velocity": 0.01, "until_density": 0.8}]},
        "broad_phase": {"name": "nsquared"},
    })


def overlapping_spikes(sim: Any) -> int:
    """Spikes whose probe crosses another polygon or a wall inside their stress-free length."""
    _, _, _, cr = sim.detect()
    return int(np.count_nonzero(np.isfinite(cr.distance) & (cr.distance < sim.state.free_length)))


def inside(sim: Any, width: float, height: float) -> bool:
    tips = sim.state.tips
    return bool(np.all((tips >= 0) & (tips <= [width, height])))


@settings(max_examples=15, deadline=None)
@given(count=st.integers(1, 40), packing=st.floats(0.05, 0.5), seed=st.integers(0, 2**31),
       aspect=st.floats(0.3, 3.0))
def test_random_placement_has_no_overlap_and_the_packing_fraction(count: int, packing: float, seed: int,
                                                                  aspect: float) -> None:
    width = math.sqrt(count * math.pi / packing * aspect)
    cfg = config(count, packing, width, seed)
    try:
        particles, height = particles_from_config(cfg)
    except ConfigError as exc:  # a die narrower than one particle is reported, not placed
        assert exc.field in ("die.width", "die.height", "particles.packing_fraction")
        return
    area = sum(star_area(p) for p in particles)
    assert area / (width * height) == pytest.approx(packing, rel=1e-12)
    sim = build_simulation(cfg)  # the builder's own overlap check passes too
    assert overlapping_spikes(sim) == 0
    assert inside(sim, width, height)
    assert np.sum(sim.area) / (width * height) == pytest.approx(packing, rel=1e-12)


def test_placement_is_reproducible_from_the_seed() -> None:
    a, _ = particles_from_config(config(30, 0.4, 12.0, seed=5))
    b, _ = particles_from_config(config(30, 0.4, 12.0, seed=5))
    c, _ = particles_from_config(config(30, 0.4, 12.0, seed=6))
    assert all(np.array_equal(p.center, q.center) and p.rotation == q.rotation
               and np.array_equal(p.angles, q.angles) and np.array_equal(p.ref_lengths, q.ref_lengths)
               for p, q in zip(a, b, strict=True))
    assert not all(np.array_equal(p.center, q.center) for p, q in zip(a, c, strict=True))


@pytest.mark.parametrize("packing", [0.5, 0.6])
def test_thousand_particles_at_dense_packing(packing: float) -> None:
    """The issue's case: 1,000 particles at packing 0.5-0.6 (the dense one needs polygon-level repair)."""
    cfg = config(1000, packing, 60.0, seed=2, spikes=24)
    particles, height = particles_from_config(cfg)
    assert len(particles) == 1000
    assert sum(star_area(p) for p in particles) / (60.0 * height) == pytest.approx(packing)
    sim = build_simulation(cfg)
    assert overlapping_spikes(sim) == 0
    assert inside(sim, 60.0, height)


def test_impossible_packing_is_a_config_error() -> None:
    cfg = config(200, 0.8, 20.0, seed=1)
    with pytest.raises(ConfigError, match=r"particles\.packing_fraction: could not place 200 particles"):
        particles_from_config(cfg)


def test_die_narrower_than_a_particle_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"die\.width: .*narrower than the largest particle"):
        particles_from_config(config(1, 0.01, 1.5))


def test_place_keeps_shapes_and_only_moves_them() -> None:
    rng = np.random.default_rng(0)
    from hedgehog.laws import Prandtl

    law = Prandtl(E=1.0, yield_stress=0.1)
    shapes = random_shapes(np.full(10, 1.0), np.full(10, 12), [law] * 10, angle_jitter=0.3,
                           length_jitter=0.2, rng=rng)
    placed = place(shapes, 12.0, 12.0, rng, sweeps=0)
    for s, p in zip(shapes, placed, strict=True):
        assert np.array_equal(s.angles, p.angles) and np.array_equal(s.ref_lengths, p.ref_lengths)
        r = float(np.max(p.ref_lengths))
        assert r <= p.center[0] <= 12.0 - r and r <= p.center[1] <= 12.0 - r
    centres = np.array([p.center for p in placed])
    radii = np.array([np.max(p.ref_lengths) for p in placed])
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(10) * 1e9
    assert np.all(d >= radii[:, None] + radii[None]), "lattice keeps enveloping circles apart"
    shaken = place(shapes, 12.0, 12.0, np.random.default_rng(1), sweeps=30)
    moved = np.array([p.center for p in shaken]) - np.array([p.center for p in placed])
    assert np.any(np.abs(moved) > 0)
    for s, p in zip(shapes, shaken, strict=True):
        assert np.array_equal(s.angles, p.angles) and np.array_equal(s.ref_lengths, p.ref_lengths)
    from hedgehog import Die, SimulationBuilder

    sim = (SimulationBuilder().add_particles(shaken).add_die(Die(12.0, 12.0))
           .integrator("overdamped_euler", dt=1.0, translational_resistance=1.0, rotational_resistance=1.0)
           .build())
    assert overlapping_spikes(sim) == 0 and inside(sim, 12.0, 12.0)


@settings(max_examples=30, deadline=None)
@given(fr=st.lists(st.floats(0.01, 1.0), min_size=1, max_size=5), n=st.integers(0, 300))
def test_material_assignment_matches_fractions(fr: list[float], n: int) -> None:
    f = np.array(fr) / np.sum(fr)
    idx = assign_materials(f, n, np.random.default_rng(1))
    counts = np.bincount(idx, minlength=len(f))
    assert counts.sum() == n
    assert np.all(np.abs(counts - f * n) < 1.0)


def test_mixture_and_size_distribution_reach_the_particles() -> None:
    cfg = parse_config({
        "particles": {"count": 40, "spikes": 12, "seed": 4, "packing_fraction": 0.3,
                      "radius": {"distribution": "uniform", "min": 0.5, "max": 1.0}},
        "material": {"mixture": [{"fraction": 0.25, "E": 100.0, "yield_stress": 5.0},
                                 {"fraction": 0.75, "E": 50.0, "yield_stress": 2.0}]},
        "die": {"width": 15.0, "stages": [{"kind": "compact", "velocity": 0.01, "until_density": 0.8}]},
    })
    particles, _ = particles_from_config(cfg)
    es = np.array([float(p.law.E) for p in particles])
    assert np.count_nonzero(es == 100.0) == 10 and np.count_nonzero(es == 50.0) == 30
    mean_len = np.array([np.mean(p.ref_lengths) for p in particles])
    assert np.all((mean_len > 0.5 * 0.8) & (mean_len < 1.0 * 1.2))
    assert np.std(mean_len) > 0.05


def test_explicit_list_keeps_positions_and_reports_overlap_by_list_index() -> None:
    base = {"material": {"E": 100.0, "yield_stress": 5.0},
            "die": {"width": 10.0, "height": 5.0,
                    "stages": [{"kind": "compact", "velocity": 0.01, "until_density": 0.8}]}}
    cfg = parse_config({**base, "particles": {"spikes": 8, "list": [
        {"center": [2.0, 2.0], "rotation": 0.5}, {"center": [6.0, 2.5], "radius": 0.7}]}})
    sim = build_simulation(cfg)
    assert np.allclose(sim.state.center, [[2.0, 2.0], [6.0, 2.5]])
    assert sim.state.rotation[0] == 0.5
    cfg = parse_config({**base, "particles": {"spikes": 8, "list": [{"center": [2.0, 2.0]},
                                                                     {"center": [2.5, 2.0]}]}})
    with pytest.raises(ConfigError, match=r"^particles\.list\[\d\]\.spike\[\d+\]: overlaps"):
        build_simulation(cfg)
