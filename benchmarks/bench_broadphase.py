"""Time the broad phases: CellList (build, cached call, moving die) vs NSquared on dense configurations.

Run::

    python benchmarks/bench_broadphase.py                 # N = 1e3, 1e4, 1e5
    python benchmarks/bench_broadphase.py --sizes 1000 10000 --nsquared-max 10000

Configurations: enveloping circles of radius 0.9-1.1 m on a jittered hexagonal lattice whose
spacing makes them cover 1.25 times the area. A random 16-spike star (length jitter 0.2) fills
about 0.64 of its enveloping circle, so this is a die at particle packing fraction about 0.8:
every particle's circle overlaps its 6 neighbours' (about 3 N touching pairs).
Columns (ms per call, best of ``--repeat`` runs of ``--calls`` calls each):

- ``NSquared``: the all-pairs reference (skipped above ``--nsquared-max``: its blocks need
  ``block * N * 16`` bytes).
- ``build``: CellList after ``reset()`` (grid, sort, Verlet list).
- ``cached``: CellList on unchanged input (exact filter of the cached list only).
- ``moving``: CellList over 100 calls of a die compaction: the assembly shrinks affinely in y by
  0.1 % per call plus a random jiggle of up to 1e-3 m (builds included, their count in ``builds``).
- ``jiggle``: CellList over 100 calls of non-affine motion only: every particle steps by up to
  ``0.007 m`` per coordinate per call (builds included, counted in ``builds``).

A second table gives the build time at ``--mix-size`` particles for several size distributions.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np
from hedgehog_plugins.broadphase import CellList

from hedgehog.broadphase import NSquared


def dense_configuration(n: int, seed: int = 0, coverage: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """``n`` centres (m) on a jittered hexagonal lattice, radii (m) in [0.9, 1.1], circles covering
    ``coverage`` times the area."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.9, 1.1, n)
    a = float(np.sqrt(np.pi * np.mean(r**2) / (coverage * np.sqrt(3.0) / 2.0)))
    cols = int(np.ceil(np.sqrt(n)))
    row, col = np.divmod(np.arange(n), cols)
    c = np.stack([(col + 0.5 * (row % 2)) * a, row * a * np.sqrt(3.0) / 2.0], axis=1)
    c += rng.uniform(-0.05, 0.05, (n, 2)) * a
    return c[rng.permutation(n)], r


def best_ms(fn: Callable[[], object], calls: int, repeat: int) -> float:
    """Best mean time per call (ms) over ``repeat`` runs of ``calls`` calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e3


def bench(n: int, calls: int, repeat: int, nsquared_max: int) -> dict[str, float | int | str]:
    c, r = dense_configuration(n)
    cl = CellList()
    pairs = cl.particle_pairs(c, r)

    def build() -> None:
        cl.reset()
        cl.particle_pairs(c, r)

    row: dict[str, float | int | str] = {"N": n, "pairs": len(pairs), "verlet": cl.n_listed}
    if n <= nsquared_max:
        ns = NSquared()
        assert np.array_equal(ns.particle_pairs(c, r), pairs)
        row["nsquared"] = best_ms(lambda: ns.particle_pairs(c, r), max(1, calls // 10), repeat)
    else:
        row["nsquared"] = "-"
    row["build"] = best_ms(build, calls, repeat)
    cl.reset()
    cl.particle_pairs(c, r)
    row["cached"] = best_ms(lambda: cl.particle_pairs(c, r), calls, repeat)

    rng = np.random.default_rng(1)
    y0 = float(c[:, 1].min())
    die, walk = [], []
    cur, cur_w = c.copy(), c.copy()
    for _ in range(100):
        cur = cur.copy()
        cur[:, 1] = y0 + (cur[:, 1] - y0) * 0.999
        cur += rng.uniform(-1e-3, 1e-3, cur.shape)
        die.append(cur)
        cur_w = cur_w + rng.uniform(-0.007, 0.007, cur_w.shape)
        walk.append(cur_w)
    for name, frames in (("moving", die), ("jiggle", walk)):
        run = CellList()
        run.particle_pairs(c, r)
        t0 = time.perf_counter()
        for f in frames:
            run.particle_pairs(f, r)
        row[name] = (time.perf_counter() - t0) / len(frames) * 1e3
        row[f"{name}_builds"] = run.n_builds - 1
    return row


def size_mixes(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Radius distributions (m) for the build-time table."""
    rng = np.random.default_rng(seed)
    return {"equal (0.9-1.1)": rng.uniform(0.9, 1.1, n),
            "bimodal 1:3, 30 % large": np.where(rng.random(n) < 0.3, 3.0, 1.0),
            "log-uniform 1:10": np.exp(rng.uniform(0.0, np.log(10.0), n)),
            "0.2 % giants 1:30": np.where(rng.random(n) < 0.002, 30.0, 1.0)}


def bench_mixes(n: int, repeat: int) -> None:
    """Build time (ms) by size distribution at ``n`` particles, random centres at coverage 1.25."""
    print(f"\n| size distribution (N = {n}) | touching pairs | build ms |")
    print("|---|---:|---:|")
    rng = np.random.default_rng(2)
    for name, r in size_mixes(n).items():
        c = rng.uniform(0.0, float(np.sqrt(np.pi * np.sum(r**2) / 1.25)), (n, 2))
        cl = CellList()

        def build(c: np.ndarray = c, r: np.ndarray = r, cl: CellList = cl) -> None:
            cl.reset()
            cl.particle_pairs(c, r)

        ms = best_ms(build, 3, repeat)
        print(f"| {name} | {len(cl.particle_pairs(c, r))} | {ms:.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000])
    ap.add_argument("--calls", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--nsquared-max", type=int, default=10_000)
    ap.add_argument("--mix-size", type=int, default=10_000, help="N of the size-distribution table")
    args = ap.parse_args()
    print(f"# broad phase, {platform.processor() or platform.machine()}, numpy {np.__version__}, "
          f"python {platform.python_version()}")
    print("| N | pairs | Verlet list | NSquared ms | build ms | cached ms | die ms (builds/100) "
          "| jiggle ms (builds/100) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        row = bench(n, args.calls, args.repeat, args.nsquared_max)
        ns = row["nsquared"]
        ns_s = ns if isinstance(ns, str) else f"{ns:.2f}"
        print(f"| {n} | {row['pairs']} | {row['verlet']} | {ns_s} | {row['build']:.2f} | "
              f"{row['cached']:.3f} | {row['moving']:.3f} ({row['moving_builds']}) | "
              f"{row['jiggle']:.3f} ({row['jiggle_builds']}) |", flush=True)
    bench_mixes(args.mix_size, args.repeat)


if __name__ == "__main__":
    main()
