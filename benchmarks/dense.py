"""Reproducible dense die states for the benchmarks: packing about 0.8, contacts active everywhere.

A state is made by (1) placing ``n`` seeded random stars (radius 1 m, 16 or 32
spikes) on a jittered hexagonal lattice of spacing 2.2 m (relative density about 0.7)
in a die that just holds them, then (2) compacting it isotropically by affine steps:
every centre and every wall is mapped by ``x -> x0 + s (x - x0)`` with ``s = 0.995``
(an instantaneous homogeneous flow, the broad phase is reset), and the engine relaxes
the assembly for ``RELAX`` steps; this repeats until the relative density (particle
area over die area, docs/model.md §4) reaches ``packing``. The arrays of the final
state are cached in ``benchmarks/.cache/`` (git-ignored by the ``.gitignore`` written
there), keyed by every parameter, so each state is computed once per machine.

    python benchmarks/dense.py 10000 16     # build (or load) and print a summary
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import attrs
import numpy as np

import hedgehog as hh

CACHE = Path(__file__).resolve().parent / ".cache"
VERSION = 2  #: bump when the recipe changes (invalidates the cache)

RADIUS = 1.0            #: spike reference length scale r (m)
SPACING = 2.2           #: lattice spacing (m)
E = 1.0                 #: Young's modulus (Pa)
YIELD = 0.02            #: yield stress (Pa)
R_T = 1.0               #: translational resistance (N s/m^2)
R_R = 1.0               #: rotational resistance (N s)
KAPPA = 0.5             #: kappa = 2 pi E dt / r_t for A = 2 pi r / n (docs/model.md §5)
DT = KAPPA * R_T / (2.0 * math.pi * E)  #: time step (s)
SCALE = 0.995           #: affine map factor of one compaction stage
RELAX = 4               #: relaxation steps after each affine stage


@attrs.frozen(eq=False)
class DenseState:
    """Arrays of a dense die state (SI units) from which a simulation is rebuilt exactly."""

    n_spikes: int
    center: np.ndarray        #: (N, 2) m
    rotation: np.ndarray      #: (N,) rad
    angle: np.ndarray         #: (N, n) rad
    ref_length: np.ndarray    #: (N, n) m
    length: np.ndarray        #: (N, n) m
    plastic_strain: np.ndarray  #: (N, n)
    die: np.ndarray           #: (width, height) of the compacted die (m)
    packing: float            #: relative density reached
    build_steps: int          #: compaction steps taken
    build_seconds: float      #: wall-clock of the compaction (s)

    @property
    def n(self) -> int:
        return len(self.center)


def _lattice(n: int, seed: int) -> tuple[np.ndarray, float, float]:
    """Centres of ``n`` points on a jittered hexagonal lattice and the die (width, height) holding them."""
    rng = np.random.default_rng(seed)
    cols = max(1, math.ceil(math.sqrt(n * 2.0 / math.sqrt(3.0))))
    rows = math.ceil(n / cols)
    dy = SPACING * math.sqrt(3.0) / 2.0
    k = np.arange(n)
    r, c = k // cols, k % cols
    x = (c + 0.5 + 0.5 * (r % 2)) * SPACING + rng.uniform(-0.05, 0.05, n)
    y = (r + 0.5) * dy + 0.1 * RADIUS + rng.uniform(-0.05, 0.05, n)
    width = (cols + 0.5) * SPACING
    height = rows * dy + 0.2 * RADIUS
    return np.stack([x, y], axis=1), width, height


def particles(state_or_n: DenseState | int, n_spikes: int = 16, seed: int = 0) -> list[hh.Particle]:
    """The particles of a dense state, or the seeded uncompacted lattice of ``n`` particles."""
    law = hh.Prandtl(E=E, yield_stress=YIELD)
    area = 2.0 * math.pi * RADIUS / n_spikes
    if isinstance(state_or_n, DenseState):
        s = state_or_n
        return [hh.Particle(center=s.center[i], angles=s.angle[i], ref_lengths=s.ref_length[i],
                            cross_sections=np.full(s.n_spikes, area), law=law,
                            rotation=float(s.rotation[i]), plastic_strain=s.plastic_strain[i],
                            lengths=s.length[i]) for i in range(s.n)]
    centers, _, _ = _lattice(state_or_n, seed)
    rng = np.random.default_rng(seed + 1)
    return [hh.Particle.random_star(n_spikes, RADIUS, tuple(c), law, seed=rng, angle_jitter=0.3,
                                    length_jitter=0.1) for c in centers]


def simulation(parts: list[hh.Particle], die: tuple[float, float], *, punch_velocity: float = 0.0,
               background: str = "die", broad_phase: str | None = None,
               narrow_phase: str | None = None) -> hh.Simulation:
    """A die simulation of ``parts`` (overlaps allowed: dense states start in contact)."""
    b = (hh.SimulationBuilder().add_particles(parts)
         .add_die(hh.Die(die[0], die[1], punch_velocity=punch_velocity, overhang=0.5))
         .integrator("overdamped_euler", dt=DT, translational_resistance=R_T,
                     rotational_resistance=R_R, background=background)
         .broad_phase(broad_phase or ("nsquared" if len(parts) <= 200 else "cell_list"))
         .allow_overlaps())
    if narrow_phase is not None:
        b.narrow_phase(narrow_phase)
    return b.build()


def packing_fraction(sim: hh.Simulation) -> float:
    """Relative density: total polygon area over the die's current area (docs/model.md §4)."""
    w = sim.walls
    width = float(w.p0[w.index("right"), 0] - w.p0[w.index("left"), 0])
    height = float(w.p0[w.index("top"), 1] - w.p0[w.index("bottom"), 1])
    return float(sim.area.sum() / (width * height))


def _key(n: int, n_spikes: int, packing: float, seed: int) -> Path:
    return CACHE / f"dense_v{VERSION}_n{n}_s{n_spikes}_p{packing:.3f}_seed{seed}.npz"


def build(n: int, n_spikes: int, *, packing: float = 0.8, seed: int = 0, verbose: bool = False
          ) -> DenseState:
    """Compact the seeded lattice of ``n`` stars by affine stages until the density reaches ``packing``."""
    t0 = time.perf_counter()
    parts = particles(n, n_spikes, seed)
    _, width, height = _lattice(n, seed)
    sim = simulation(parts, (width, height), background="none")
    origin = np.zeros(2)
    steps = 0
    phi = packing_fraction(sim)
    while phi < packing:
        s = sim.state
        s.center = origin + SCALE * (s.center - origin)
        sim.walls.p0[:] = origin + SCALE * (sim.walls.p0 - origin)
        sim.walls.p1[:] = origin + SCALE * (sim.walls.p1 - origin)
        sim.broad_phase.reset()
        sim.run(RELAX)
        steps += RELAX
        phi = packing_fraction(sim)
        if verbose:
            print(f"  step {steps}: packing {phi:.3f}", file=sys.stderr)
        if steps > 4000:
            raise RuntimeError(f"packing {packing} not reached (at {phi:.3f})")
    w = sim.walls
    die = np.array([w.p0[w.index("right"), 0] - w.p0[w.index("left"), 0],
                    w.p0[w.index("top"), 1] - w.p0[w.index("bottom"), 1]])
    s = sim.state
    shape = (n, n_spikes)
    return DenseState(n_spikes=n_spikes, center=s.center.copy(), rotation=s.rotation.copy(),
                      angle=s.angle.reshape(shape).copy(), ref_length=s.ref_length.reshape(shape).copy(),
                      length=s.length.reshape(shape).copy(),
                      plastic_strain=s.plastic_strain.reshape(shape).copy(),
                      die=die, packing=phi, build_steps=steps, build_seconds=time.perf_counter() - t0)


def dense_state(n: int, n_spikes: int, *, packing: float = 0.8, seed: int = 0, cache: bool = True,
                verbose: bool = False) -> DenseState:
    """The dense state of ``n`` particles with ``n_spikes`` spikes, from the cache or built (and cached)."""
    path = _key(n, n_spikes, packing, seed)
    if cache and path.exists():
        with np.load(path) as z:
            return DenseState(n_spikes=int(z["n_spikes"]), center=z["center"], rotation=z["rotation"],
                              angle=z["angle"], ref_length=z["ref_length"], length=z["length"],
                              plastic_strain=z["plastic_strain"], die=z["die"],
                              packing=float(z["packing"]), build_steps=int(z["build_steps"]),
                              build_seconds=float(z["build_seconds"]))
    state = build(n, n_spikes, packing=packing, seed=seed, verbose=verbose)
    if cache:
        CACHE.mkdir(exist_ok=True)
        (CACHE / ".gitignore").write_text("*\n")
        np.savez(path, **{f.name: getattr(state, f.name) for f in attrs.fields(DenseState)})
    return state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("n", type=int)
    ap.add_argument("spikes", type=int)
    ap.add_argument("--packing", type=float, default=0.8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-cache", action="store_true")
    a = ap.parse_args()
    st = dense_state(a.n, a.spikes, packing=a.packing, seed=a.seed, cache=not a.no_cache, verbose=True)
    print(f"N={st.n} spikes={st.n_spikes} packing={st.packing:.3f} die={st.die.round(3).tolist()} "
          f"compaction steps={st.build_steps} in {st.build_seconds:.1f} s")


if __name__ == "__main__":
    main()
