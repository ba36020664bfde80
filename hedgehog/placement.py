"""Seeded placement of random star particles inside a rectangular die, without overlap.

Algorithm (vectorised, O(N)): the particles' enveloping circles (radius ``R_p``, the
longest spike) are put on the widest hexagonal lattice that holds all of them inside
the die with a margin ``R_max`` from the walls; the sites used are a random subset, and
each centre is jittered within a disc of radius ``(a - 2 R_max) / 2`` around its site
(``a`` the lattice spacing), so no two enveloping circles overlap and no particle
touches a wall. Where even the lattice of spacing ``2 R_max`` has too few sites (dense
packings), the spacing is reduced and only the polygons are kept apart: the particles
whose spikes cross a neighbour's edge get new random rotations, repeated until none
overlap (docs/model.md §2's crossing test, as the builder checks it) or a
:class:`~hedgehog.errors.ConfigError` says it cannot be done.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from hedgehog.errors import ConfigError
from hedgehog.laws import SpikeLaw
from hedgehog.particles import Particle

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

SQRT3_2 = math.sqrt(3.0) / 2.0


def star_area(p: Particle) -> float:
    """Polygon area (m^2) of the stress-free particle, docs/model.md §1."""
    a = p.angles
    gaps = np.diff(np.append(a, a[0] + 2.0 * np.pi))
    ln = p.ref_lengths
    return float(0.5 * np.sum(ln * np.roll(ln, -1) * np.sin(gaps)))


def random_shapes(radii: np.ndarray, spikes: np.ndarray, laws: Sequence[SpikeLaw], *, angle_jitter: float,
                  length_jitter: float, rng: np.random.Generator) -> list[Particle]:
    """Random star particles centred at the origin (one seeded draw each, Particle.random_star)."""
    seeds = rng.integers(0, 2**63 - 1, size=len(radii))
    return [Particle.random_star(int(n), float(r), (0.0, 0.0), law, seed=int(s),
                                 angle_jitter=angle_jitter, length_jitter=length_jitter)
            for r, n, law, s in zip(radii, spikes, laws, seeds, strict=True)]


def _lattice_shape(a: float, width: float, height: float) -> tuple[int, int, int]:
    """Rows, sites in even rows and sites in odd rows of a hexagonal lattice of spacing ``a`` (m)."""
    rows = math.floor(height / (SQRT3_2 * a) + 1e-12) + 1
    cols_even = math.floor(width / a + 1e-12) + 1
    cols_odd = math.floor((width - 0.5 * a) / a + 1e-12) + 1 if width >= 0.5 * a else 0
    return rows, cols_even, cols_odd


def _lattice_sites(a: float, width: float, height: float) -> np.ndarray:
    """Centres of a hexagonal lattice of spacing ``a`` (m) inside ``[0, width] x [0, height]``."""
    rows, cols_even, cols_odd = _lattice_shape(a, width, height)
    xs, ys = [], []
    for i in range(rows):
        n = cols_even if i % 2 == 0 else cols_odd
        xs.append(np.arange(n) * a + (0.5 * a if i % 2 else 0.0))
        ys.append(np.full(n, i * SQRT3_2 * a))
    return np.column_stack([np.concatenate(xs), np.concatenate(ys)])


def _n_sites(a: float, width: float, height: float) -> int:
    if width < 0 or height < 0:
        return 0
    rows, cols_even, cols_odd = _lattice_shape(a, width, height)
    return (rows + 1) // 2 * cols_even + rows // 2 * cols_odd


def widest_spacing(n: int, width: float, height: float, lo: float) -> float | None:
    """Largest hexagonal spacing ``a >= lo`` (m) with at least ``n`` sites in the box, None if none."""
    if _n_sites(lo, width, height) < n:
        return None
    hi = max(width, height, lo) * 2.0 + lo
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _n_sites(mid, width, height) >= n:
            lo = mid
        else:
            hi = mid
    return lo


def _overlapping(particles: list[Particle], width: float, height: float) -> tuple[np.ndarray, Simulation]:
    """Particles with a spike crossing another polygon or a wall, and the simulation used to test."""
    from hedgehog.builder import SimulationBuilder
    from hedgehog.config import default_broad_phase
    from hedgehog.walls import Die

    sim = (SimulationBuilder().add_particles(particles).add_die(Die(width, height))
           .integrator("overdamped_euler", dt=1.0, translational_resistance=1.0, rotational_resistance=1.0)
           .broad_phase(default_broad_phase()).allow_overlaps().build())
    return _overlap_mask(sim), sim


def _overlap_mask(sim: Simulation) -> np.ndarray:
    s = sim.state
    _, _, _, cr = sim.detect()
    bad = np.isfinite(cr.distance) & (cr.distance < s.free_length)
    out = np.zeros(s.n_particles, dtype=bool)
    out[s.owner[bad]] = True
    partner = cr.partner[bad]
    out[partner[partner >= 0]] = True
    return out


def shake(sim: Simulation, rng: np.random.Generator, sweeps: int, step: float, turn: float = 0.5) -> None:
    """Monte Carlo sweeps that randomise a non-overlapping placement in place (``sim.state``).

    Every sweep proposes, for all particles at once, a displacement uniform in a disc of radius
    ``step`` (m) and a rotation uniform in ``[-turn, turn]`` (rad); the moves of particles that
    then overlap a polygon or a wall are undone (repeatedly, until none overlaps), so the
    placement stays free of overlap while the lattice order is lost.
    """
    s = sim.state
    n = s.n_particles
    for _ in range(sweeps):
        old_c, old_r = s.center.copy(), s.rotation.copy()
        rad = step * np.sqrt(rng.uniform(0.0, 1.0, n))
        ang = rng.uniform(0.0, 2.0 * np.pi, n)
        s.center = old_c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        s.rotation = old_r + rng.uniform(-turn, turn, n)
        moved = np.ones(n, dtype=bool)
        while moved.any():
            sim.broad_phase.reset()
            undo = _overlap_mask(sim) & moved
            if not undo.any():
                break
            s.center[undo] = old_c[undo]
            s.rotation[undo] = old_r[undo]
            moved &= ~undo
    sim.broad_phase.reset()


def place(particles: list[Particle], width: float, height: float, rng: np.random.Generator, *,
          max_rounds: int = 100, sweeps: int = 20, height_key: str = "die.height") -> list[Particle]:
    """The particles moved to random non-overlapping positions in the die ``[0, width] x [0, height]`` (m).

    A (jittered) hexagonal lattice start, then ``sweeps`` Monte Carlo sweeps of :func:`shake`
    (step: a quarter of the mean enveloping radius) to lose the lattice order. Raises
    :class:`ConfigError` naming ``particles.packing_fraction`` when the particles do not fit
    (and ``height_key`` when the die is lower than a particle: ``particles.packing_fraction``
    where the height was derived from it).
    """
    n = len(particles)
    radius = np.array([float(np.max(p.ref_lengths)) for p in particles])
    r_max = float(radius.max())
    gap = 1e-6 * r_max
    box_w, box_h = width - 2.0 * (r_max + gap), height - 2.0 * (r_max + gap)
    total = sum(star_area(p) for p in particles)
    fraction = total / (width * height)
    if box_w < 0:
        raise ConfigError("die.width", f"the die ({width:g} x {height:g} m) is narrower than the largest "
                                       f"particle (diameter {2 * r_max:g} m)")
    if box_h < 0:
        if height_key == "die.height":
            raise ConfigError("die.height", f"the die ({width:g} x {height:g} m) is lower than the largest "
                                            f"particle (diameter {2 * r_max:g} m)")
        raise ConfigError(height_key, f"gives a die height of {height:g} m for {n} particle(s) in a die "
                                      f"{width:g} m wide, lower than the largest particle (diameter "
                                      f"{2 * r_max:g} m)", suggestion="lower particles.packing_fraction, add "
                                      "particles or narrow the die (die.width)")
    a = widest_spacing(n, box_w, box_h, 2.0 * (r_max + gap))
    dense = a is None
    if dense:
        a = widest_spacing(n, box_w, box_h, 1e-3 * r_max)
        if a is None or a < r_max:
            raise ConfigError("particles.packing_fraction",
                              f"{n} particles (packing fraction {fraction:.3g}) do not fit in the die "
                              f"{width:g} x {height:g} m; lower the packing fraction or enlarge the die")
    assert a is not None  # dense: checked above; not dense: a is not None by definition
    sites = _lattice_sites(a, box_w, box_h)
    sites -= 0.5 * (sites.max(axis=0) - np.array([box_w, box_h]))
    chosen = sites[rng.choice(len(sites), size=n, replace=False)]
    jitter = max(0.0, 0.5 * (a - 2.0 * (r_max + gap))) if not dense else 0.0
    rad = jitter * np.sqrt(rng.uniform(0.0, 1.0, n))
    ang = rng.uniform(0.0, 2.0 * np.pi, n)
    centers = chosen + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    centers = np.clip(centers, 0.0, [box_w, box_h]) + (r_max + gap)
    placed = [attrs.evolve(p, center=c) for p, c in zip(particles, centers, strict=True)]
    if not dense and sweeps == 0:
        return placed
    bad, sim = _overlapping(placed, width, height)
    best, since = int(bad.sum()), 0
    for _ in range(max_rounds):
        if not bad.any() or since >= 10:
            break
        k = np.flatnonzero(bad)
        sim.state.rotation[k] = rng.uniform(0.0, 2.0 * np.pi, len(k))
        sim.broad_phase.reset()
        bad = _overlap_mask(sim)
        count = int(bad.sum())
        best, since = (count, 0) if count < best else (best, since + 1)
    if bad.any():
        raise ConfigError("particles.packing_fraction",
                          f"could not place {n} particles at packing fraction {fraction:.3g} without "
                          f"overlap ({int(bad.sum())} still overlap after re-drawing their rotations); "
                          "lower it "
                          f"(the enveloping circles fit up to about "
                          f"{max_circle_fraction(particles, width, height):.3g})")
    shake(sim, rng, sweeps, 0.25 * float(np.mean(radius)))
    st = sim.state
    return [attrs.evolve(p, center=c, rotation=float(r))
            for p, c, r in zip(placed, st.center, st.rotation, strict=True)]


def max_circle_fraction(particles: list[Particle], width: float, height: float) -> float:
    """Rough packing fraction the non-overlapping-circle lattice reaches (dimensionless)."""
    radius = max(float(np.max(p.ref_lengths)) for p in particles)
    mean_area = sum(star_area(p) for p in particles) / len(particles)
    return mean_area / (SQRT3_2 * (2.0 * radius) ** 2) * (1.0 - 2.0 * radius / width) * (
        1.0 - 2.0 * radius / height)


def assign_materials(fractions: Sequence[float], n: int, rng: np.random.Generator) -> np.ndarray:
    """Material index of each of ``n`` particles: counts by largest remainder, order shuffled."""
    f = np.asarray(fractions, dtype=float)
    exact = f * n
    counts = np.floor(exact).astype(int)
    short = n - int(counts.sum())
    counts[np.argsort(-(exact - counts), kind="stable")[:short]] += 1
    return rng.permutation(np.repeat(np.arange(len(f)), counts))


def particles_from_config(cfg: object) -> tuple[list[Particle], float]:
    """The particles of a :class:`~hedgehog.config.Config` and the die height (m).

    Random placement uses ``particles.seed``; with ``particles.packing_fraction`` the die height
    is ``total particle area / (packing_fraction * width)``.
    """
    from hedgehog.config import Config, SizeDistribution

    assert isinstance(cfg, Config)
    pc = cfg.particles
    rng = np.random.default_rng(pc.seed)
    laws = [m.create() for m in cfg.materials]
    width = cfg.die.width
    if pc.explicit is not None:
        n = len(pc.explicit)
        radii = np.array([e.radius if e.radius is not None else pc.radius for e in pc.explicit], dtype=float)
        spikes = np.array([e.spikes if e.spikes is not None else pc.spikes for e in pc.explicit])
        mat = assign_materials([m.fraction for m in cfg.materials], n, rng)
        mat = np.array([e.material if e.material is not None else m for e, m in zip(pc.explicit, mat,
                                                                                   strict=True)])
        shapes = random_shapes(radii, spikes, [laws[k] for k in mat], angle_jitter=pc.angle_jitter,
                               length_jitter=pc.length_jitter, rng=rng)
        out = []
        for p, e, k in zip(shapes, pc.explicit, mat, strict=True):
            changes: dict[str, Any] = {"center": e.center, "material": int(k)}
            if e.rotation is not None:
                changes["rotation"] = e.rotation
            out.append(attrs.evolve(p, **changes))
        assert cfg.die.height is not None
        return out, cfg.die.height
    n = pc.count
    radii = (pc.radius.sample(rng, n) if isinstance(pc.radius, SizeDistribution)
             else np.full(n, float(pc.radius)))
    mat = assign_materials([m.fraction for m in cfg.materials], n, rng)
    shapes = random_shapes(radii, np.full(n, pc.spikes), [laws[k] for k in mat],
                           angle_jitter=pc.angle_jitter, length_jitter=pc.length_jitter, rng=rng)
    shapes = [attrs.evolve(p, material=int(k)) for p, k in zip(shapes, mat, strict=True)]
    if cfg.die.height is not None:
        height = cfg.die.height
    else:
        assert pc.packing_fraction is not None
        height = sum(star_area(p) for p in shapes) / (pc.packing_fraction * width)
    key = "die.height" if cfg.die.height is not None else "particles.packing_fraction"
    return place(shapes, width, height, rng, sweeps=pc.shake_sweeps, height_key=key), height
