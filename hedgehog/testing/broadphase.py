"""Conformance kit for any :class:`~hedgehog.broadphase.BroadPhase` (docs/model.md §2.1).

A broad phase must return, for frozen centres ``c`` (m) and enveloping radii
``R`` (m), every particle pair with ``|c_p - c_q| <= R_p + R_q`` as int64 rows
``p < q``, each pair once (more candidates are allowed, fewer never), and every
``(particle, wall)`` whose enveloping circle touches the wall segment. A
stateful broad phase (a cell list with a skin) must stay right over a sequence
of calls in which the particles move, shrink together, drift out of the
region they started in and change radius.

Use it from a plugin's test suite::

    from hedgehog.testing.broadphase import check_broad_phase
    def test_my_broad_phase():
        check_broad_phase(MyBroadPhase)          # or lambda: MyBroadPhase(param=...)

Every check raises :class:`AssertionError` with a message naming the
configuration and the first missing or malformed pair. The hypothesis
strategies :func:`configurations` and :func:`moving_configurations` generate
the same kinds of input for property tests.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import numpy as np
from hypothesis import strategies as st

from hedgehog.broadphase import BroadPhase, brute_force_pairs
from hedgehog.geometry.segments import point_segment_distance

Frame = tuple[np.ndarray, np.ndarray]
"""One broad-phase input: ``(centers (N, 2) in m, radii (N,) in m)``."""

BroadPhaseFactory = Callable[[], BroadPhase]

__all__ = ["BroadPhaseFactory", "Frame", "check_broad_phase", "check_pairs", "check_sequence",
           "check_wall_pairs", "configurations", "moving_configurations", "moving_sequences",
           "static_configurations"]


def _fail(context: str, message: str) -> None:
    raise AssertionError(f"{context}: {message}")


# -- checks of one call ------------------------------------------------------------------
def check_pairs(pairs: np.ndarray, centers: np.ndarray, radii: np.ndarray, *, exact: bool = False,
                context: str = "broad phase") -> None:
    """Assert the output contract of one ``particle_pairs`` call.

    ``pairs`` must be an int64 ``(P, 2)`` array, rows ``0 <= p < q < N``, no row twice,
    containing every pair of :func:`~hedgehog.broadphase.brute_force_pairs`; with
    ``exact`` it must be that set and nothing more.
    """
    n = len(centers)
    if not isinstance(pairs, np.ndarray):
        _fail(context, f"returned {type(pairs).__name__}, not a numpy array")
    if pairs.dtype != np.int64:
        _fail(context, f"dtype is {pairs.dtype}, must be int64")
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        _fail(context, f"shape is {pairs.shape}, must be (P, 2)")
    if len(pairs):
        p, q = pairs[:, 0], pairs[:, 1]
        bad = ~((p >= 0) & (p < q) & (q < n))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            _fail(context, f"row {k} is {pairs[k].tolist()}: rows must satisfy 0 <= p < q < N = {n}")
        flat = p * max(n, 1) + q
        uniq, counts = np.unique(flat, return_counts=True)
        if (counts > 1).any():
            dup = int(uniq[np.flatnonzero(counts > 1)[0]])
            _fail(context, f"pair ({dup // n}, {dup % n}) appears {int(counts.max())} times")
    else:
        flat = np.empty(0, dtype=np.int64)
    ref = brute_force_pairs(centers, radii)
    ref_flat = ref[:, 0] * max(n, 1) + ref[:, 1]
    missing = np.setdiff1d(ref_flat, flat)
    if len(missing):
        a, b = int(missing[0] // n), int(missing[0] % n)
        dist = float(np.hypot(*(centers[a] - centers[b])))
        _fail(context, f"{len(missing)} of {len(ref)} touching pairs missing, first ({a}, {b}): "
                       f"|c_p - c_q| = {dist!r} <= R_p + R_q = {float(radii[a] + radii[b])!r}")
    if exact and len(flat) != len(ref_flat):
        extra = np.setdiff1d(flat, ref_flat)
        a, b = int(extra[0] // n), int(extra[0] % n)
        _fail(context, f"{len(extra)} pairs beyond the exact set, first ({a}, {b})")


def check_wall_pairs(rows: np.ndarray, centers: np.ndarray, radii: np.ndarray, p0: np.ndarray,
                     p1: np.ndarray, *, context: str = "broad phase") -> None:
    """Assert ``wall_pairs`` output: int64 ``(K, 2)`` rows ``(particle, wall)``, unique, all touching ones."""
    n, w = len(centers), len(p0)
    if not isinstance(rows, np.ndarray) or rows.dtype != np.int64 or rows.ndim != 2 or rows.shape[1] != 2:
        _fail(context, f"wall_pairs must be an int64 (K, 2) array, got {getattr(rows, 'shape', rows)!r}")
    if len(rows):
        bad = ~((rows[:, 0] >= 0) & (rows[:, 0] < n) & (rows[:, 1] >= 0) & (rows[:, 1] < w))
        if bad.any():
            _fail(context, f"wall row {rows[int(np.flatnonzero(bad)[0])].tolist()} out of range")
    flat = rows[:, 0] * max(w, 1) + rows[:, 1]
    if len(np.unique(flat)) != len(flat):
        _fail(context, "a (particle, wall) row appears twice")
    if n and w:
        dist = point_segment_distance(centers[:, None, :], p0[None], p1[None])
        ref_p, ref_w = np.nonzero(dist <= radii[:, None])
        missing = np.setdiff1d(ref_p * w + ref_w, flat)
        if len(missing):
            _fail(context, f"{len(missing)} touching (particle, wall) rows missing, first "
                           f"({int(missing[0] // w)}, {int(missing[0] % w)})")


def check_sequence(bp: BroadPhase, frames: Sequence[Frame], *, exact: bool = False,
                   context: str = "sequence") -> None:
    """Call one broad phase on every frame in turn (its cache stays warm) and check each call.

    The inputs must come back unchanged: a broad phase must not write into them.
    """
    for k, (centers, radii) in enumerate(frames):
        c0, r0 = centers.copy(), radii.copy()
        pairs = bp.particle_pairs(centers, radii)
        if not (np.array_equal(c0, centers) and np.array_equal(r0, radii)):
            _fail(f"{context}, frame {k}", "the broad phase modified its input arrays")
        check_pairs(pairs, centers, radii, exact=exact, context=f"{context}, frame {k} (N = {len(centers)})")


# -- configurations ----------------------------------------------------------------------
def _box(n: int, radii: np.ndarray, packing: float) -> float:
    """Side (m) of the square in which ``n`` circles of ``radii`` fill ``packing`` of the area."""
    return float(np.sqrt(max(np.pi * np.sum(radii**2), 1e-300) / packing)) if n else 1.0


def uniform(n: int, rng: np.random.Generator, packing: float = 0.8) -> Frame:
    """Uniform random centres, radii in [0.8, 1.2] m, enveloping circles covering ``packing`` of the box."""
    r = rng.uniform(0.8, 1.2, n)
    return rng.uniform(0.0, _box(n, r, packing), (n, 2)), r


def clustered(n: int, rng: np.random.Generator) -> Frame:
    """Gaussian clusters of very different density, with some exactly coincident centres."""
    r = rng.uniform(0.5, 1.5, n)
    k = max(1, n // 20)
    hubs = rng.uniform(0.0, _box(n, r, 0.3), (k, 2))
    spread = rng.uniform(0.1, 3.0, k)
    which = rng.integers(0, k, n)
    c = hubs[which] + rng.normal(size=(n, 2)) * spread[which, None]
    if n >= 4:
        dup = rng.choice(n, size=n // 4, replace=False)
        c[dup[1::2]] = c[dup[: len(dup) // 2 * 2 : 2]]
    return c, r


def mixed_sizes(n: int, rng: np.random.Generator, ratio: float = 10.0) -> Frame:
    """Radii log-uniform over a ``ratio`` of sizes (a few large particles among many small)."""
    r = np.exp(rng.uniform(0.0, np.log(ratio), n)) * 0.2
    return rng.uniform(0.0, _box(n, r, 0.8), (n, 2)), r


def touching_lattice(n: int, rng: np.random.Generator) -> Frame:
    """Integer lattice, radius 0.5 m: neighbours touch exactly (``|c_p - c_q| = R_p + R_q``)."""
    side = max(1, int(np.ceil(np.sqrt(n))))
    ij = np.stack(np.divmod(np.arange(n), side), axis=1).astype(float)
    return ij + rng.integers(-3, 4, 2).astype(float), np.full(n, 0.5)


def static_configurations(seed: int = 0, sizes: Sequence[int] = (0, 1, 2, 3, 17, 150, 600)
                          ) -> Iterator[tuple[str, Frame]]:
    """Named configurations: every layout above at every size, plus degenerate cases."""
    rng = np.random.default_rng(seed)
    for n in sizes:
        for name, make in (("uniform", uniform), ("clustered", clustered), ("mixed", mixed_sizes),
                           ("lattice", touching_lattice)):
            yield f"{name} N={n}", make(n, rng)
    yield "all at one point", (np.zeros((30, 2)), rng.uniform(0.5, 1.0, 30))
    yield "far outlier", (np.vstack([rng.uniform(0, 10, (40, 2)), [[1e7, -3e6]]]), np.ones(41))
    yield "one giant", (rng.uniform(0, 30, (80, 2)), np.append(np.full(79, 0.5), 12.0))
    bed = uniform(500, rng)
    giants = bed[1].copy()
    giants[rng.choice(500, 3, replace=False)] = [15.0, 25.0, 40.0]
    yield "giants in a dense bed", (bed[0], giants)
    yield "bimodal 1:3", (bed[0] * 1.8, np.where(rng.random(500) < 0.3, 3.0, 1.0))
    mostly_zero = np.where(rng.random(200) < 0.7, 0.0, rng.uniform(0.5, 2.0, 200))
    yield "mostly zero radii", (rng.uniform(0, 20, (200, 2)), mostly_zero)
    yield "zero radii, coincident", (np.repeat(rng.uniform(0, 2, (5, 2)), 3, axis=0), np.zeros(15))
    yield "huge coordinates", (1e9 + rng.uniform(0, 20, (60, 2)), rng.uniform(0.8, 1.2, 60))


def moving_sequences(seed: int = 0, n: int = 200) -> Iterator[tuple[str, list[Frame]]]:
    """Named sequences of frames of the same particles that exercise a cache with a skin.

    Slow creep (each step well inside a skin, the sum far beyond it), compaction of the
    whole assembly (a shrinking die), rigid rotation, shear and stretch (affine motions a
    cache may try to see through), drift out of the initial bounds and a flight far away,
    growing radii, swapped particles, and jumps.
    """
    rng = np.random.default_rng(seed)
    c, r = uniform(n, rng)
    mid = c.mean(axis=0)

    yield "repeated frame", [(c.copy(), r.copy()) for _ in range(3)]
    yield "slow creep", [(c + k * 0.04 * np.outer(np.cos(np.arange(n)), [1.0, -0.5]), r.copy())
                         for k in range(40)]
    yield "shrinking die", [(mid + (c - mid) * 0.96**k, r.copy()) for k in range(40)]
    yield "squeeze in y", [(np.stack([c[:, 0], mid[1] + (c[:, 1] - mid[1]) * 0.9**k], axis=1), r.copy())
                           for k in range(25)]
    rot = [np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) for a in np.linspace(0.0, 3.0, 25)]
    yield "rigid rotation", [(mid + (c - mid) @ m.T, r.copy()) for m in rot]
    yield "shear", [(c + np.outer(c[:, 1] - mid[1], [0.02 * k, 0.0]), r.copy()) for k in range(30)]
    yield "stretch one way, squeeze the other", [(mid + (c - mid) * [1.03**k, 0.96**k], r.copy())
                                                 for k in range(25)]
    side = float(np.ptp(c, axis=0).max())
    yield "drift out of bounds", [(c + k * np.array([0.07, 0.03]) * side, r.copy()) for k in range(30)]
    far = [c.copy() for _ in range(6)]
    for k, f in enumerate(far):
        f[0] += k * 1e5
        f[1:3] = f[3] if k % 2 else f[1:3]
    yield "one particle flies away", [(f, r.copy()) for f in far]
    yield "growing radii", [(c.copy(), r * 1.03**k) for k in range(30)]
    yield "growing and moving", [(mid + (c - mid) * 0.98**k, r * (1.0 + 0.01 * k * (np.arange(n) % 3 == 0)))
                                 for k in range(30)]
    yield "shrinking radii", [(c.copy(), r * 0.97**k) for k in range(10)]
    swapped = c.copy()
    swapped[[0, 1]] = swapped[[1, 0]]
    yield "two particles swap", [(c.copy(), r.copy()), (swapped, r.copy()), (c.copy(), r.copy())]
    walk = [c.copy()]
    for _ in range(30):
        walk.append(walk[-1] + rng.normal(scale=rng.choice([1e-3, 0.05, 0.5]), size=(n, 2)))
    yield "random walk", [(w, r.copy()) for w in walk]
    m, rm = mixed_sizes(n, rng)
    yield "mixed sizes compacting", [(m.mean(0) + (m - m.mean(0)) * 0.95**k, rm * 1.01**k) for k in range(25)]


def die_wall_segments(centers: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The four walls (bottom, right, top, left) of the box around ``centers`` shrunk by ``margin`` (m)."""
    lo = centers.min(axis=0) + margin if len(centers) else np.zeros(2)
    hi = centers.max(axis=0) - margin if len(centers) else np.ones(2)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return corners, np.roll(corners, -1, axis=0)


def check_broad_phase(factory: BroadPhaseFactory, *, exact: bool = False, seed: int = 0) -> None:
    """Check any broad phase: static, degenerate and moving configurations, walls, ``reset``.

    ``factory()`` makes a fresh instance. Static configurations each use a new instance;
    every moving sequence uses one instance across its frames; after ``reset()`` one instance
    must serve a different number of particles. ``exact`` demands exactly the touching pairs
    (as NSquared returns) instead of a superset.
    """
    for name, (c, r) in static_configurations(seed):
        bp = factory()
        check_sequence(bp, [(c, r)], exact=exact, context=name)
        for margin in (0.0, 1.0):
            p0, p1 = die_wall_segments(c, margin)
            check_wall_pairs(bp.wall_pairs(c, r, p0, p1), c, r, p0, p1, context=f"{name}, walls")
    for name, frames in moving_sequences(seed):
        check_sequence(factory(), frames, exact=exact, context=name)
    bp = factory()
    rng = np.random.default_rng(seed + 1)
    for n in (50, 120, 0, 7):
        bp.reset()
        check_sequence(bp, [uniform(n, rng)], exact=exact, context=f"after reset, N={n}")


# -- hypothesis strategies ---------------------------------------------------------------
@st.composite
def configurations(draw: st.DrawFn, min_size: int = 0, max_size: int = 60) -> Frame:
    """Centres (m) and radii (m) of ``min_size..max_size`` particles.

    Dense or sparse, equal or mixed sizes; on a quantised grid (coordinates multiples of
    1/4 m, radii of 1/8 m, so exact ties ``|c_p - c_q| = R_p + R_q`` occur) or continuous.
    """
    n = draw(st.integers(min_size, max_size))
    r_lo = draw(st.sampled_from([0.0, 0.25, 1.0]))
    ratio = draw(st.sampled_from([1.0, 2.0, 10.0]))
    packing = draw(st.sampled_from([0.05, 0.5, 0.9, 3.0]))
    quantised = draw(st.booleans())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    base = max(r_lo, 0.125)
    r = base * np.exp(rng.uniform(0.0, np.log(ratio), n)) if ratio > 1 else np.full(n, base)
    if r_lo == 0.0:
        r[rng.random(n) < 0.2] = 0.0
    side = _box(n, np.maximum(r, 0.125), packing)
    c = rng.uniform(0.0, side, (n, 2))
    if quantised:
        c = np.round(c * 4.0) / 4.0
        r = np.round(r * 8.0) / 8.0
    shift = draw(st.sampled_from([0.0, -1e3, 1e6]))
    return c + shift, r


_MOVES = st.one_of(
    st.tuples(st.just("jiggle"), st.sampled_from([1e-4, 0.02, 0.1, 0.6])),
    st.tuples(st.just("scale"), st.floats(0.8, 1.05)),
    st.tuples(st.just("translate"), st.floats(-50.0, 50.0)),
    st.tuples(st.just("grow"), st.floats(0.9, 1.15)),
    st.tuples(st.just("swap"), st.just(0.0)),
)


@st.composite
def moving_configurations(draw: st.DrawFn, min_size: int = 2, max_size: int = 60,
                          max_frames: int = 12) -> list[Frame]:
    """A sequence of frames of the same particles: jiggles, affine shrinks, drifts, radius changes, swaps."""
    c, r = draw(configurations(min_size=min_size, max_size=max_size))
    moves = draw(st.lists(_MOVES, min_size=1, max_size=max_frames - 1))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    frames = [(c, r)]
    for kind, amount in moves:
        c, r = c.copy(), r.copy()
        if kind == "jiggle":
            c += rng.normal(scale=amount * max(float(r.mean()) if len(r) else 1.0, 1e-3), size=c.shape)
        elif kind == "scale" and len(c):
            mid = c.mean(axis=0)
            c = mid + (c - mid) * amount
        elif kind == "translate":
            c += np.array([amount, -0.5 * amount])
        elif kind == "grow":
            r = r * amount
        elif kind == "swap" and len(c) >= 2:
            i, j = rng.choice(len(c), 2, replace=False)
            c[[i, j]] = c[[j, i]]
        frames.append((c, r))
    return frames
