"""Cost of writing one ParaView frame (and one history line) relative to one step.

Issue 5 asks that a frame every 100 steps costs under 10 % of the run at
N = 10,000 particles of 16 spikes, i.e. one frame < 10 steps. This script
builds a square lattice of touching random stars (every particle in contact)
in a die, times steps and frame writes, and prints the ratio.

    python benchmarks/bench_output.py            # N = 1,000 and 10,000
    python benchmarks/bench_output.py --n 1000   # one size
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

import hedgehog as hh
from hedgehog import registry
from hedgehog.io import HistoryWriter, VTKWriter
from hedgehog.io.datasets import SERIES, frame_grids

RADIUS = 1.0
SPIKES = 16


def build(n: int) -> hh.Simulation:
    """``n`` stars of ``SPIKES`` spikes on a square lattice of spacing 1.9 r (all in contact) in a die."""
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    side = math.ceil(math.sqrt(n))
    spacing = 1.9 * RADIUS
    b = hh.SimulationBuilder()
    for k in range(n):
        i, j = divmod(k, side)
        c = ((i + 0.5) * spacing + 0.5, (j + 0.5) * spacing + 0.5)
        b.add_particle(hh.Particle.random_star(SPIKES, RADIUS, c, law, seed=k, length_jitter=0.05))
    size = side * spacing + 1.0
    b.add_die(hh.Die(size, size, punch_velocity=0.01))
    bp = "cell_list" if "cell_list" in registry.names("broad_phase") else "nsquared"
    b.broad_phase(bp)
    b.integrator("overdamped_euler", dt=1e-4, translational_resistance=1.0, rotational_resistance=1.0)
    b.allow_overlaps()
    return b.build()


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench(n: int, steps: int, repeat: int) -> dict[str, float]:
    sim = build(n)
    sim.run(3)  # compile and warm up
    t0 = time.perf_counter()
    sim.run(steps)
    step = (time.perf_counter() - t0) / steps
    out: dict[str, float] = {"n": n, "spikes": sim.state.n_spikes, "step_s": step,
                             "contacts": int((sim.spike_force > 0).sum())}
    out["mesh_s"] = best_of(lambda: frame_grids(sim), repeat)
    with tempfile.TemporaryDirectory() as tmp:
        for comp in ("zlib", None):
            w = VTKWriter(Path(tmp) / str(comp), 1, compression=comp)
            out[f"frame_{comp}_s"] = best_of(lambda w=w: w(sim), repeat)
            out[f"frame_{comp}_bytes"] = sum(w.frame_path(sim.timestep, name).stat().st_size
                                             for name in SERIES)
        h = HistoryWriter(Path(tmp) / "history.csv", 1)
        out["history_s"] = best_of(lambda: h(sim), repeat)
        h.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="*", default=[1000, 10000])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"{'N':>6} {'spikes':>7} {'contacts':>8} {'step ms':>8} {'mesh ms':>8} "
          f"{'zlib ms':>8} {'MB':>5} {'raw ms':>7} {'MB':>5} {'hist ms':>7} "
          f"{'zlib/step':>9} {'overhead@100':>12}")
    for n in args.n:
        r = bench(n, args.steps, args.repeat)
        ratio = r["frame_zlib_s"] / r["step_s"]
        print(f"{r['n']:>6} {r['spikes']:>7} {r['contacts']:>8} {1e3 * r['step_s']:8.1f} "
              f"{1e3 * r['mesh_s']:8.1f} {1e3 * r['frame_zlib_s']:8.1f} {r['frame_zlib_bytes'] / 1e6:5.1f} "
              f"{1e3 * r['frame_None_s']:7.1f} {r['frame_None_bytes'] / 1e6:5.1f} "
              f"{1e3 * r['history_s']:7.2f} {ratio:9.2f} {ratio / (100 + ratio):12.1%}")
    print("overhead@100: share of the run spent writing with one zlib frame every 100 steps")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
