"""Scenario files of the C reference (hhref's plain-text format): read, write, tile, build a simulation.

The format (one item per line, ``#`` starts a comment): ``dt``, ``r_t``, ``r_r``, ``steps``,
``record_every``, optional ``step0`` and ``time0``; ``walls W`` then ``W`` lines
``x1 y1 x2 y2 vx vy [name]``; ``particles N`` then per particle a line ``x y phi n`` and ``n``
spike lines ``alpha L A E sigma_y [eps_p l]``. This module is an independent reader and writer
of that format (the reference itself is never part of the repository; see docs/performance.md).

    python benchmarks/scenario.py tile IN.txt OUT.txt --nx 10 --ny 10   # a 100x larger dense die
"""

from __future__ import annotations

import argparse
from pathlib import Path

import attrs
import numpy as np

_INT_KEYS = ("steps", "record_every", "step0")


@attrs.define(eq=False)
class Scenario:
    """A scenario as arrays (SI units as in the file): global parameters, walls, particles, spikes."""

    params: dict[str, float]   #: dt (s), r_t (N s/m^2), r_r (N s), steps, record_every, step0, time0
    walls: np.ndarray          #: (W, 6) x1 y1 x2 y2 vx vy (m, m/s)
    wall_names: list[str]      #: (W,)
    particles: np.ndarray      #: (N, 3) x y phi (m, rad)
    first: np.ndarray          #: (N + 1,) int64 CSR offsets of the spikes
    spikes: np.ndarray         #: (S, 7) alpha L A E sigma_y eps_p l

    @property
    def n(self) -> int:
        return len(self.particles)

    @property
    def n_spikes(self) -> int:
        return len(self.spikes)


def read(path: str | Path) -> Scenario:
    """Parse a scenario file (fast: the spike block is read by numpy in one call)."""
    text = Path(path).read_text()
    lines = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
    lines = [t for t in lines if t]
    params: dict[str, float] = {"record_every": 1, "step0": 0, "time0": 0.0}
    walls: list[list[float]] = []
    names: list[str] = []
    k = 0
    particles = np.empty((0, 3))
    first = np.zeros(1, dtype=np.int64)
    spikes = np.empty((0, 7))
    while k < len(lines):
        tok = lines[k]
        key = tok[0]
        k += 1
        if key == "hhref":
            continue
        if key == "walls":
            for _ in range(int(tok[1])):
                w = lines[k]
                k += 1
                walls.append([float(v) for v in w[:6]])
                names.append(w[6] if len(w) > 6 else f"w{len(names)}")
        elif key == "particles":
            n = int(tok[1])
            heads = np.empty((n, 3))
            counts = np.empty(n, dtype=np.int64)
            rows: list[list[str]] = []
            for p in range(n):
                h = lines[k]
                heads[p] = [float(v) for v in h[:3]]
                counts[p] = int(h[3])
                rows.extend(lines[k + 1:k + 1 + counts[p]])
                k += 1 + counts[p]
            full = [r if len(r) == 7 else [*r, "0", r[1]] for r in rows]
            spikes = np.array(full, dtype=float).reshape(-1, 7)
            particles = heads
            first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        else:
            params[key] = int(float(tok[1])) if key in _INT_KEYS else float(tok[1])
    return Scenario(params=params, walls=np.array(walls).reshape(-1, 6), wall_names=names,
                    particles=particles, first=first, spikes=spikes)


CACHE = Path(__file__).resolve().parent / ".cache"


def load(path: str | Path) -> Scenario:
    """:func:`read`, cached as arrays in ``benchmarks/.cache/`` (keyed by the file's name, size and time)."""
    p = Path(path)
    st = p.stat()
    key = CACHE / f"scenario_{p.stem}_{st.st_size}_{int(st.st_mtime)}.npz"
    if key.exists():
        with np.load(key, allow_pickle=False) as z:
            params = dict(zip(z["param_names"].tolist(), z["param_values"].tolist(), strict=True))
            for k in _INT_KEYS:
                params[k] = int(params.get(k, 0))
            return Scenario(params=params, walls=z["walls"], wall_names=z["wall_names"].tolist(),
                            particles=z["particles"], first=z["first"], spikes=z["spikes"])
    sc = read(p)
    CACHE.mkdir(exist_ok=True)
    (CACHE / ".gitignore").write_text("*\n")
    np.savez(key, param_names=np.array(list(sc.params)),
             param_values=np.array(list(sc.params.values()), float),
             walls=sc.walls, wall_names=np.array(sc.wall_names), particles=sc.particles, first=sc.first,
             spikes=sc.spikes)
    return sc


def write(path: str | Path, sc: Scenario) -> None:
    """Write ``sc`` in the scenario format (every value with ``repr``, so a read gives it back exactly)."""
    out = ["hhref 1"]
    for key in ("dt", "r_t", "r_r"):
        out.append(f"{key} {float(sc.params[key])!r}")
    for key in _INT_KEYS:
        out.append(f"{key} {int(sc.params.get(key, 0 if key == 'step0' else 1))}")
    out.append(f"time0 {float(sc.params.get('time0', 0.0))!r}")
    out.append(f"walls {len(sc.walls)}")
    for w, name in zip(sc.walls, sc.wall_names, strict=True):
        out.append(" ".join(repr(float(v)) for v in w) + " " + name)
    out.append(f"particles {sc.n}")
    sp = [" ".join(map(repr, row)) for row in sc.spikes.tolist()]
    for p in range(sc.n):
        x, y, phi = sc.particles[p].tolist()
        out.append(f"{x!r} {y!r} {phi!r} {int(sc.first[p + 1] - sc.first[p])}")
        out.extend(sp[sc.first[p]:sc.first[p + 1]])
    Path(path).write_text("\n".join(out) + "\n")


def die_box(sc: Scenario) -> tuple[float, float, float, float]:
    """``(x_left, y_bottom, x_right, y_top)`` (m) of a die whose walls are bottom, right, top, left."""
    w = {name: sc.walls[i] for i, name in enumerate(sc.wall_names)}
    return float(w["left"][0]), float(w["bottom"][1]), float(w["right"][0]), float(w["top"][1])


def tile(sc: Scenario, nx: int, ny: int) -> Scenario:
    """``nx`` x ``ny`` copies of a die's particles side by side in one die ``nx`` x ``ny`` times larger.

    The copies' dies tile the plane exactly, so the relative density is that of ``sc``; the
    particles pressed against a wall of one copy meet those of its neighbour. Walls are the
    four of the large die, extended as in ``sc``; the punch keeps its velocity.
    """
    x0, y0, x1, y1 = die_box(sc)
    wd, ht = x1 - x0, y1 - y0
    shift = np.array([[i * wd, j * ht] for j in range(ny) for i in range(nx)])
    parts = np.concatenate([sc.particles + np.array([dx, dy, 0.0]) for dx, dy in shift])
    counts = np.diff(sc.first)
    first = np.concatenate([[0], np.cumsum(np.tile(counts, nx * ny))]).astype(np.int64)
    spikes = np.tile(sc.spikes, (nx * ny, 1))
    walls = sc.walls.copy()
    big = {"bottom": (0, 0), "right": (nx - 1, 0), "top": (0, ny - 1), "left": (0, 0)}
    for i, name in enumerate(sc.wall_names):
        w = walls[i]
        margin_x = (min(w[0], w[2]) - x0, max(w[0], w[2]) - x1)
        margin_y = (min(w[1], w[3]) - y0, max(w[1], w[3]) - y1)
        xs = (x0 + margin_x[0], x0 + nx * wd + margin_x[1])
        ys = (y0 + margin_y[0], y0 + ny * ht + margin_y[1])
        if name in ("bottom", "top"):
            y = w[1] + big[name][1] * ht
            w[:4] = (xs[0], y, xs[1], y) if w[2] > w[0] else (xs[1], y, xs[0], y)
        else:
            x = w[0] + big[name][0] * wd
            w[:4] = (x, ys[0], x, ys[1]) if w[3] > w[1] else (x, ys[1], x, ys[0])
    return Scenario(params=dict(sc.params), walls=walls, wall_names=list(sc.wall_names), particles=parts,
                    first=first, spikes=spikes)


def simulation(sc: Scenario, *, threads: int | None = None, broad_phase: str = "cell_list",
               narrow_phase: str = "numba"):
    """The hedgehog simulation of ``sc``: its walls (die roles from the names), particles, Prandtl law.

    Explicit overdamped Euler with the file's ``dt``, ``r_t``, ``r_r`` and no background flow
    (what hhref runs without ``-affine``). Particles with equal spike parameters share one law.
    """
    import hedgehog as hh

    p = sc.params
    b = (hh.SimulationBuilder().allow_overlaps().broad_phase(broad_phase).narrow_phase(narrow_phase)
         .integrator("overdamped_euler", dt=p["dt"], translational_resistance=p["r_t"],
                     rotational_resistance=p["r_r"], background="none"))
    if threads is not None:
        b.threads(threads)
    for w, name in zip(sc.walls, sc.wall_names, strict=True):
        b.add_wall(hh.Wall(w[0:2], w[2:4], velocity=w[4:6], name=name))
    sp = sc.spikes
    uniform = bool(np.all(sp[:, 3] == sp[0, 3]) and np.all(sp[:, 4] == sp[0, 4]))
    shared = hh.Prandtl(E=float(sp[0, 3]), yield_stress=float(sp[0, 4])) if uniform else None
    for k in range(sc.n):
        s = sp[sc.first[k]:sc.first[k + 1]]
        law = shared if shared is not None else hh.Prandtl(E=s[:, 3].copy(), yield_stress=s[:, 4].copy())
        x, y, phi = sc.particles[k]
        b.add_particle(hh.Particle(center=(x, y), angles=s[:, 0], ref_lengths=s[:, 1], cross_sections=s[:, 2],
                                   law=law, rotation=phi, plastic_strain=s[:, 5], lengths=s[:, 6]))
    return b.build()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("tile", help="tile a die state nx x ny times")
    t.add_argument("src", type=Path)
    t.add_argument("dst", type=Path)
    t.add_argument("--nx", type=int, default=10)
    t.add_argument("--ny", type=int, default=10)
    a = ap.parse_args()
    if a.cmd == "tile":
        sc = tile(read(a.src), a.nx, a.ny)
        write(a.dst, sc)
        print(f"{a.dst}: N={sc.n} spikes={sc.n_spikes}")


if __name__ == "__main__":
    main()
