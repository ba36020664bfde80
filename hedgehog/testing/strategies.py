"""Public hypothesis strategies: random star-shaped particles and dense non-overlapping configurations.

Lengths are in m, angles in rad, law parameters in any consistent unit (the
default law is ``Prandtl(E=100, yield_stress=1)``, yield strain 0.01). Every
particle drawn satisfies docs/model.md §1: ``n >= 3`` spikes, angles strictly
increasing in ``[0, 2 pi)``, every cyclic gap ``< pi`` (star-shaped, non-convex
allowed). A configuration's particles never overlap: their enveloping circles
are apart, so a simulation built from them needs no ``allow_overlaps``.

Use them in a property test::

    from hypothesis import given
    from hedgehog.testing.strategies import dense_configurations

    @given(dense_configurations(die=True))
    def test_something(config):
        sim = config.builder().integrator(my_integrator).build()
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import attrs
import numpy as np
from hypothesis import strategies as st

from hedgehog.laws import Prandtl, SpikeLaw
from hedgehog.particles import Particle
from hedgehog.walls import Die

if TYPE_CHECKING:
    from hedgehog.builder import SimulationBuilder

_SPIKES = st.integers(3, 24)
_DENSE_SPIKES = st.integers(3, 16)
_PARTICLES = st.integers(2, 12)

#: Largest angular gap the strategies draw, as a fraction of pi (strictly below 1: star-shaped).
MAX_GAP = 0.95


def default_law() -> SpikeLaw:
    """``Prandtl(E=100, yield_stress=1)``: a soft law with yield strain 0.01 (consistent units)."""
    return Prandtl(E=100.0, yield_stress=1.0)


def _value(draw: st.DrawFn, x: float | st.SearchStrategy[float] | None, default: float) -> float:
    if x is None:
        return default
    return float(draw(x)) if isinstance(x, st.SearchStrategy) else float(x)


@st.composite
def star_angles(draw: st.DrawFn, n: int, irregularity: float = 0.8) -> np.ndarray:
    """``n`` strictly increasing angles (rad) in ``[0, 2 pi)`` with every cyclic gap ``< MAX_GAP pi``.

    Gap weights are uniform in ``[1 - irregularity, 1 + irregularity]`` (``irregularity`` in
    [0, 1)); drawings with a gap of ``MAX_GAP pi`` or more are rejected by a filter.
    """
    w = np.array(draw(st.lists(st.floats(1.0 - irregularity, 1.0 + irregularity), min_size=n,
                               max_size=n)))
    gaps = 2.0 * np.pi * w / w.sum()
    if np.any(gaps >= MAX_GAP * np.pi) or np.any(gaps <= 1e-6):
        gaps = np.full(n, 2.0 * np.pi / n)
    return np.concatenate([[0.0], np.cumsum(gaps[:-1])])


@st.composite
def star_particles(draw: st.DrawFn, *, law: SpikeLaw | None = None,
                   n_spikes: int | st.SearchStrategy[int] = _SPIKES,
                   radius: float | st.SearchStrategy[float] | None = None,
                   center: tuple[float, float] = (0.0, 0.0), length_jitter: float = 0.3,
                   irregularity: float = 0.8, plastic_strain: float = 0.0) -> Particle:
    """A random star-shaped :class:`~hedgehog.Particle` (non-convex allowed).

    ``n_spikes`` spikes at :func:`star_angles`; reference lengths ``radius (1 + u)`` (m) with
    ``u`` uniform in ``[-length_jitter, length_jitter]`` (``radius`` default 1 m); a random
    rotation (rad); cross-sections ``2 pi radius / n`` (m), the unit of docs/model.md §5.
    ``plastic_strain > 0`` prepares each spike with a uniform ``eps_p`` in
    ``[0, plastic_strain]`` (lengths ``L (1 - eps_p)``).
    """
    n = draw(n_spikes) if isinstance(n_spikes, st.SearchStrategy) else int(n_spikes)
    r = _value(draw, radius, 1.0)
    angles = draw(star_angles(n, irregularity))
    u = np.array(draw(st.lists(st.floats(-length_jitter, length_jitter), min_size=n, max_size=n)))
    rotation = draw(st.floats(0.0, 2.0 * np.pi, exclude_max=True))
    eps_p = None
    if plastic_strain > 0:
        eps_p = np.array(draw(st.lists(st.floats(0.0, plastic_strain), min_size=n, max_size=n)))
    return Particle(center=center, angles=angles, ref_lengths=r * (1.0 + u),
                    cross_sections=np.full(n, 2.0 * math.pi * r / n),
                    law=default_law() if law is None else law, rotation=rotation, plastic_strain=eps_p)


def envelope_radius(p: Particle) -> float:
    """Enveloping radius ``R_p = max_i l_probe_i`` (m) of a particle description (docs/model.md §1)."""
    eps = p.plastic_strain if p.plastic_strain is not None else np.zeros(p.n_spikes)
    free = p.ref_lengths * (1.0 - eps)
    current = p.lengths if p.lengths is not None else free
    return float(max(np.max(np.maximum(p.ref_lengths, free)), np.max(current)))


@attrs.frozen(eq=False)
class Configuration:
    """Non-overlapping particles, optionally in a die whose walls they do not touch.

    ``particles`` are in no particular order; ``die`` is ``None`` or a
    :class:`~hedgehog.walls.Die` (origin ``(0, 0)``) containing them;
    ``spacing`` is the grid pitch (m) they were placed on.
    """

    particles: list[Particle]
    die: Die | None
    spacing: float

    def builder(self) -> SimulationBuilder:
        """A :class:`~hedgehog.SimulationBuilder` with the particles and the die's walls added."""
        from hedgehog.builder import SimulationBuilder

        b = SimulationBuilder().add_particles(self.particles)
        if self.die is not None:
            b.add_die(self.die)
        return b


@st.composite
def dense_configurations(draw: st.DrawFn, *, n_particles: int | st.SearchStrategy[int] = _PARTICLES,
                         die: bool = False, punch_velocity: float = 0.0, law: SpikeLaw | None = None,
                         n_spikes: int | st.SearchStrategy[int] = _DENSE_SPIKES,
                         size_ratio: float = 2.0, gap: float = 0.02, plastic_strain: float = 0.0
                         ) -> Configuration:
    """A dense random :class:`Configuration` of star particles whose enveloping circles do not touch.

    Particles of radius ``1..size_ratio`` m sit on a square grid of pitch
    ``2 R_max (1 + gap)`` (m), each moved off its cell centre by at most
    ``pitch / 2 - R_p - gap R_max / 2``, so envelopes stay ``gap R_max`` apart; with ``die`` a
    :class:`~hedgehog.walls.Die` of the grid's extent (punch moving down at
    ``punch_velocity``, m/s) encloses them, every wall farther than each particle's
    enveloping radius. The densest drawings (``gap`` small, equal sizes) are a few
    ``gap`` short of touching.
    """
    n = draw(n_particles) if isinstance(n_particles, st.SearchStrategy) else int(n_particles)
    particles = [draw(star_particles(law=law, n_spikes=n_spikes, radius=st.floats(1.0, size_ratio),
                                     plastic_strain=plastic_strain)) for _ in range(n)]
    radii = np.array([envelope_radius(p) for p in particles])
    pitch = 2.0 * float(radii.max()) * (1.0 + gap)
    side = math.ceil(math.sqrt(n))
    cols = min(n, draw(st.integers(max(1, side - 1), side + 1)))
    rows = math.ceil(n / cols)
    cells = draw(st.permutations(list(range(rows * cols))))[:n]
    placed = []
    for p, cell, R in zip(particles, cells, radii, strict=True):
        i, j = divmod(int(cell), cols)
        slack = 0.5 * pitch - R - 0.5 * gap * float(radii.max())
        phi = draw(st.floats(0.0, 2.0 * np.pi))
        rho = draw(st.floats(0.0, 1.0)) * slack
        c = ((j + 0.5) * pitch + rho * math.cos(phi), (i + 0.5) * pitch + rho * math.sin(phi))
        placed.append(attrs.evolve(p, center=c))
    the_die = (Die(width=cols * pitch, height=rows * pitch, punch_velocity=punch_velocity, overhang=0.5)
               if die else None)
    return Configuration(particles=placed, die=the_die, spacing=pitch)


__all__ = ["MAX_GAP", "Configuration", "default_law", "dense_configurations", "envelope_radius",
           "star_angles", "star_particles"]
