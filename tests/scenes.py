"""Reproducible random scenes shared by the engine tests (not a public API; see hedgehog.testing)."""

from __future__ import annotations

import numpy as np

import hedgehog as hh


def random_particles(seed: int, n: int, *, spikes: tuple[int, int] = (5, 14), spacing: float = 1.6,
                     law: hh.SpikeLaw | None = None, jitter: float = 0.5) -> list[hh.Particle]:
    """``n`` random star particles (radius ~1) on a jittered lattice with ``spacing``, overlapping
    where ``spacing < 2``; spike counts drawn in ``spikes``; mixed laws when ``law`` is None."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    laws = [hh.Prandtl(E=100.0, yield_stress=1.0), hh.Prandtl(E=60.0, yield_stress=2.0)]
    out = []
    for k in range(n):
        i, j = divmod(k, side)
        c = (spacing * j + rng.uniform(-0.2, 0.2), spacing * i + rng.uniform(-0.2, 0.2))
        m = int(rng.integers(spikes[0], spikes[1] + 1))
        out.append(hh.Particle.random_star(m, float(rng.uniform(0.8, 1.2)), c,
                                           law if law is not None else laws[k % 2], seed=rng,
                                           angle_jitter=jitter, length_jitter=0.3))
    return out


def build(particles: list[hh.Particle], walls: list[hh.Wall] = (), *, dt: float = 0.01,
          rt: float = 50.0, rr: float = 50.0, broad_phase: str | hh.BroadPhase = "nsquared",
          **builder_opts: object) -> hh.Simulation:
    """A simulation with overlaps allowed (so contacts exist from the first step)."""
    b = hh.SimulationBuilder().add_particles(particles)
    for w in walls:
        b.add_wall(w)
    b.integrator("overdamped_euler", dt=dt, translational_resistance=rt, rotational_resistance=rr)
    b.broad_phase(broad_phase).allow_overlaps()
    for key, value in builder_opts.items():
        getattr(b, key)(value)
    return b.build()


def box_walls(x0: float, y0: float, x1: float, y1: float, speed: float = 0.0) -> list[hh.Wall]:
    """Four walls around a box; the top one moving down at ``speed``."""
    return [hh.Wall((x0, y0), (x1, y0), name="bottom"), hh.Wall((x1, y0), (x1, y1), name="right"),
            hh.Wall((x1, y1), (x0, y1), velocity=(0.0, -speed), name="top"),
            hh.Wall((x0, y1), (x0, y0), name="left")]


def transformed(p: hh.Particle, shift: np.ndarray, angle: float) -> hh.Particle:
    """``p`` rotated by ``angle`` about the origin, then shifted by ``shift``."""
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return hh.Particle(center=rot @ p.center + shift, angles=p.angles, ref_lengths=p.ref_lengths,
                       cross_sections=p.cross_sections, law=p.law, rotation=p.rotation + angle,
                       plastic_strain=p.plastic_strain, lengths=p.lengths)


def transformed_wall(w: hh.Wall, shift: np.ndarray, angle: float) -> hh.Wall:
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return hh.Wall(rot @ w.p0 + shift, rot @ w.p1 + shift, velocity=rot @ w.velocity, name=w.name)


def box_around(particles: list[hh.Particle], reach: float = 1.0, speed: float = 0.5) -> list[hh.Wall]:
    """Walls ``reach`` beyond the outermost centres, so that the longer spikes touch them."""
    c = np.array([p.center for p in particles])
    lo, hi = c.min(axis=0) - reach, c.max(axis=0) + reach
    return box_walls(lo[0], lo[1], hi[0], hi[1], speed=speed)
