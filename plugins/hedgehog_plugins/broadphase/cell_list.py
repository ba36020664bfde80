"""Uniform-grid cell list with a Verlet skin: O(N) broad phase (docs/model.md §2.1).

See ``docs/broadphase.md`` for the algorithm, the skin rule and the guarantees.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import attrs
import numba as nb
import numpy as np

from hedgehog.broadphase import BroadPhase
from hedgehog.compiled import pick, twins
from hedgehog.errors import SimulationError, ValidationError
from hedgehog.geometry.neighbours import neighbour_lists

_MAX_CELLS_PER_AXIS = 2**30
#: Work of one cached slot in the list kernels, in units of the spike kernels' items
#: (:data:`hedgehog.compiled.PARALLEL_MIN`): a slot's random gathers cost a few spikes' streaming.
SLOT_WEIGHT = 4
#: The same for one particle of the compiled skin test (a square root and the running top two).
PARTICLE_WEIGHT = 8
#: The default largest skin (mean radii): on die_1000's packing at D = 0.78 it lists 1.9 times the
#: pairs whose discs overlap (the default 0.3: 1.12 times; docs/broadphase.md).
MAX_SKIN = 1.2
_DENSE_CELLS_PER_PARTICLE = 4
_DENSE_CELLS_MIN = 1024


def _check_skin(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (np.isfinite(value) and value >= 0.0):
        raise ValidationError("broad_phase.skin",
                              f"must be finite and >= 0 (multiples of the mean radius), got {value!r}")


def _check_max_skin(instance: CellList, attribute: attrs.Attribute, value: float | None) -> None:
    if value is not None and not (isinstance(value, int | float) and not isinstance(value, bool)
                                  and np.isfinite(value) and value >= instance.skin):
        raise ValidationError("broad_phase.max_skin",
                              f"must be omitted (None) or a finite number >= skin = {instance.skin:g} "
                              f"(multiples of the mean radius), got {value!r}")


def _check_min_reuse(instance: object, attribute: attrs.Attribute, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValidationError("broad_phase.min_reuse", f"must be an integer >= 1 (calls), got {value!r}")


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum(a * b)`` without BLAS (whose threads stall for large vectors on a busy machine)."""
    return float(np.einsum("i,i->", a, b))


def _fits(excess: np.ndarray, budget: float) -> bool:
    """Whether the two largest ``excess`` values (m) sum to at most ``budget`` (m); False on NaN."""
    if 2.0 * float(excess.max()) <= budget:
        return True
    n = len(excess)
    top = np.partition(excess, n - 2)[n - 2:]
    return float(top[0] + top[1]) <= budget


def _ranges(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flatten the integer ranges ``[lo_k, hi_k)``: (index k of each element, the element)."""
    cnt = np.maximum(hi - lo, 0)
    total = int(cnt.sum())
    owner = np.repeat(np.arange(len(lo), dtype=np.int64), cnt)
    offset = np.cumsum(cnt) - cnt
    value = np.arange(total, dtype=np.int64) + np.repeat(lo - offset, cnt)
    return owner, value


@attrs.define(eq=False)
class CellList(BroadPhase):
    """Uniform grid + Verlet neighbour list with a skin; returns exactly the NSquared pair set.

    Attributes:
        skin: Verlet skin as a multiple of the mean enveloping radius at the build (dimensionless,
            >= 0). The neighbour list holds every pair with ``|c_p - c_q| <= R_p + R_q + s``
            (``s = skin * mean(R)``, m) and is rebuilt only when the two largest values of
            ``|c_p - c_p^build| + (R_p - R_p^build)`` sum to more than ``s`` (and the affine
            variant below fails too). 0 rebuilds on any non-affine motion. The skin of the first
            build.
        max_skin: the largest skin the list grows to (mean radii, >= ``skin``; ``= skin``: fixed;
            None: the larger of ``skin`` and :data:`MAX_SKIN`).
            Where a list must be rebuilt after serving fewer than ``min_reuse`` calls (the
            building call included), the rebuild uses 1.5 times that list's skin, up to
            ``max_skin`` (``skin = 0`` never grows): a quasi-static relaxation moves many particles
            by more than ``s / 2`` in a few iterations, and a build costs about as much as the
            iterations between. It never shrinks (``reset()`` returns it to ``skin``).
        min_reuse: calls a list must serve for its skin to be kept (>= 1).
        n_builds: number of neighbour-list builds so far (diagnostic).

    Every call returns the cached candidates filtered by the exact criterion
    ``|c_p - c_q| <= R_p + R_q`` on the current input, rows ``p < q`` sorted
    lexicographically: the same array :class:`~hedgehog.broadphase.NSquared` returns.
    The skin test also tries the residual of the best affine fit of the displacements, so a
    die's background flow, a rigid rotation or a shear does not force rebuilds.
    The grid (cell side twice the largest reach up to twice the median; bigger particles scan
    blocks of it, see :func:`_candidates`) is laid over the particles' bounding box at each
    build, so a shrinking die or particles leaving the initial region need nothing special.
    Work per build is O(N) for bounded ratios ``max R / median R`` and stays near O(N) with a
    few much larger particles.
    """

    skin: float = attrs.field(default=0.3, converter=float, validator=_check_skin)
    max_skin: float | None = attrs.field(default=None, validator=_check_max_skin)
    min_reuse: int = attrs.field(default=10, validator=_check_min_reuse)
    units: ClassVar[dict[str, str]] = {"skin": "mean radii", "max_skin": "mean radii", "min_reuse": "calls"}
    n_builds: int = attrs.field(default=0, init=False)
    #: the skin (mean radii) of the cached list: ``skin`` at the first build and after reset(), 1.5
    #: times the previous list's where that list served fewer than ``min_reuse`` calls (to max_skin)
    current_skin: float = attrs.field(default=0.0, init=False)
    _uses: int = attrs.field(default=0, init=False, repr=False)
    _ref_center: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _ref_radius: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _skin_abs: float = attrs.field(default=0.0, init=False, repr=False)
    _ref_offset: tuple[np.ndarray, np.ndarray] | None = attrs.field(default=None, init=False, repr=False)
    _gram_inv: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _i: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)
    _j: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)
    #: the cached pairs as per-particle lists (first, partner, mirror, owner), built on first use
    _lists: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = attrs.field(
        default=None, init=False, repr=False)

    @property
    def n_listed(self) -> int:
        """Number of pairs in the cached Verlet list (within ``R_p + R_q + s`` at the last build)."""
        return len(self._i)

    def __attrs_post_init__(self) -> None:
        self.current_skin = self.skin

    def reset(self) -> None:
        self.current_skin = self.skin
        self._uses = 0
        self._ref_center = None
        self._ref_radius = None
        self._ref_offset = None
        self._gram_inv = None
        self._i = np.empty(0, np.int64)
        self._j = np.empty(0, np.int64)
        self._lists = None

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        centers = np.asarray(centers, dtype=float)
        radii = np.asarray(radii, dtype=float)
        if self._stale(centers, radii):
            self._build(centers, radii)
        self._uses += 1
        i, j = self._i, self._j
        if len(i) == 0:
            return np.empty((0, 2), dtype=np.int64)
        x, y = centers[:, 0], centers[:, 1]
        dx = x.take(i) - x.take(j)
        dy = y.take(i) - y.take(j)
        r = radii.take(i) + radii.take(j)
        keep = dx * dx + dy * dy <= r * r
        return np.stack([i[keep], j[keep]], axis=1)

    def compiled_pairs(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
        """:meth:`compiled_particle_pairs`, the compiled twin (None for a subclass that changes the pairs)."""
        if type(self).particle_pairs is not CellList.particle_pairs:
            return None
        return self.compiled_particle_pairs

    def compiled_lists(self) -> Callable[[np.ndarray, np.ndarray],
                                         tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None:
        """:meth:`compiled_particle_lists` (None for a subclass that changes the pairs)."""
        if type(self).particle_pairs is not CellList.particle_pairs:
            return None
        return self.compiled_particle_lists

    def _refresh(self, centers: np.ndarray, radii: np.ndarray) -> None:
        """Rebuild the cached list if the compiled raw skin test, then the affine one in numpy, fail."""
        ref = self._ref_center
        n = len(centers)
        fresh = (ref is not None and ref.shape == centers.shape and radii.shape == (n,)
                 and (n < 2 or pick(_raw_fits, PARTICLE_WEIGHT * n)(centers, ref, radii, self._ref_radius,
                                                                 self._skin_abs)))
        if not fresh and self._stale(centers, radii):
            self._build(centers, radii)
        self._uses += 1

    def compiled_particle_lists(self, centers: np.ndarray, radii: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(pairs, first, partner, mirror)``: :meth:`compiled_particle_pairs` and its per-particle lists.

        The lists (:func:`~hedgehog.geometry.neighbours.neighbour_lists` of the pairs, bit for bit)
        are the cached list's per-particle lists (built once per cached list) filtered by the exact
        test: three flat passes over the cached slots in fixed blocks (parallel with threads), the
        test, the compaction and the mirrors; no serial pass over the pairs.
        """
        centers = np.ascontiguousarray(centers, dtype=np.float64)
        radii = np.ascontiguousarray(radii, dtype=np.float64)
        self._refresh(centers, radii)
        n = len(centers)
        if self._lists is None or len(self._lists[0]) != n + 1:
            cfirst, cnbr, cmirror = neighbour_lists(np.stack([self._i, self._j], axis=1), n)
            cowner = np.repeat(np.arange(n, dtype=np.int64), np.diff(cfirst))
            self._lists = (cfirst, cnbr, cmirror, cowner)
        cfirst, cnbr, cmirror, cowner = self._lists
        m = len(cnbr)
        keep = np.empty(m, dtype=np.bool_)
        counts = np.empty(((m + _SLOT_BLOCK - 1) // _SLOT_BLOCK + 1, 2), dtype=np.int64)
        work = SLOT_WEIGHT * m
        pick(_slot_keep, work)(centers, radii, cowner, cnbr, keep, counts)
        kept, upper = int(counts[-1, 0]), int(counts[-1, 1])
        rank = np.empty(m + 1, dtype=np.int64)
        nbr = np.empty(kept, dtype=np.int64)
        src = np.empty(kept, dtype=np.int64)
        pairs = np.empty((upper, 2), dtype=np.int64)
        pick(_slot_compact, work)(cowner, cnbr, keep, counts, rank, nbr, src, pairs)
        first = np.empty(n + 1, dtype=np.int64)
        mirror = np.empty(kept, dtype=np.int64)
        pick(_slot_mirror, work)(cfirst, cmirror, rank, src, first, mirror)
        return pairs, first, nbr, mirror

    def compiled_particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """:meth:`particle_pairs` with the raw skin test and the exact filter compiled (and parallel).

        The same array; the affine skin test and the build stay in numpy (they run rarely).
        """
        centers = np.ascontiguousarray(centers, dtype=np.float64)
        radii = np.ascontiguousarray(radii, dtype=np.float64)
        self._refresh(centers, radii)
        i, j = self._i, self._j
        if len(i) == 0:
            return np.empty((0, 2), dtype=np.int64)
        block = 4096
        counts = np.empty((len(i) + block - 1) // block + 1, dtype=np.int64)
        k = pick(_filter_count, len(i))(centers, radii, i, j, block, counts)
        out = np.empty((k, 2), dtype=np.int64)
        pick(_filter_fill, len(i))(centers, radii, i, j, block, counts, out)
        return out

    def _stale(self, centers: np.ndarray, radii: np.ndarray) -> bool:
        """Whether some pair may have come within reach that the cached list does not hold.

        Tried first with the raw displacements ``u_p``, then with the residuals ``w_p`` of the
        best affine fit ``u_p ~ t + G^T (c_p^build - m)`` (a die's background flow), whose
        smallest stretch ``sigma`` of ``I + G^T`` bounds how far the fit brings listed-out pairs
        together (see docs/broadphase.md). The list is kept if either test passes.
        """
        ref = self._ref_center
        if ref is None or ref.shape != centers.shape or radii.shape != (len(centers),):
            return True
        n = len(centers)
        if n < 2:
            return False
        ux = centers[:, 0] - ref[:, 0]
        uy = centers[:, 1] - ref[:, 1]
        dr = radii - self._ref_radius
        budget = self._skin_abs
        if _fits(np.sqrt(ux * ux + uy * uy) + dr, budget):
            return False
        if self._gram_inv is None:
            return True
        # _build sets _ref_offset before _gram_inv and _ref_radius with _ref_center; reset clears them all
        assert self._ref_offset is not None and self._ref_radius is not None
        x0, y0 = self._ref_offset
        ux -= ux.mean()
        uy -= uy.mean()
        g = self._gram_inv @ np.array([[_dot(x0, ux), _dot(x0, uy)], [_dot(y0, ux), _dot(y0, uy)]])
        if not np.all(np.isfinite(g)):
            return True
        wx = ux - x0 * g[0, 0] - y0 * g[1, 0]
        wy = uy - x0 * g[0, 1] - y0 * g[1, 1]
        sigma = float(np.linalg.svd(np.eye(2) + g.T, compute_uv=False)[-1])
        e = np.sqrt(wx * wx + wy * wy) + dr
        if sigma < 1.0:
            e += (1.0 - sigma) * self._ref_radius
        return not _fits(e, sigma * budget)

    def _build(self, centers: np.ndarray, radii: np.ndarray) -> None:
        n = len(centers)
        if centers.ndim != 2 or centers.shape[1] != 2 or radii.shape != (n,):
            raise ValidationError("centers", f"need shapes (N, 2) and (N,), got {centers.shape} "
                                  f"and {radii.shape}")
        if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(radii))):
            bad = int(np.flatnonzero(~(np.isfinite(centers).all(axis=1) & np.isfinite(radii)))[0])
            raise SimulationError(f"cell list: particle {bad} has a non-finite centre or radius")
        if self._ref_center is not None and self._uses < self.min_reuse:
            top = max(self.skin, MAX_SKIN) if self.max_skin is None else self.max_skin
            self.current_skin = min(top, 1.5 * self.current_skin)
        self.n_builds += 1
        self._uses = 0
        self._lists = None
        self._ref_center = centers.copy()
        self._ref_radius = radii.copy()
        if n < 2:
            self._skin_abs = 0.0
            self._i = self._j = np.empty(0, np.int64)
            return
        offset = centers - centers.mean(axis=0)
        self._ref_offset = (offset[:, 0].copy(), offset[:, 1].copy())
        ox, oy = self._ref_offset
        gram = np.array([[_dot(ox, ox), _dot(ox, oy)], [_dot(ox, oy), _dot(oy, oy)]])
        det = float(np.linalg.det(gram))
        self._gram_inv = np.linalg.inv(gram) if det > 1e-12 * float(np.trace(gram)) ** 2 else None
        skin_abs = self.current_skin * float(radii.mean())
        extent = float(np.ptp(centers, axis=0).max())
        tol = (1e-9 * (2.0 * float(radii.max()) + skin_abs)
               + 1e-12 * (float(np.abs(centers).max()) + extent))
        self._skin_abs = skin_abs
        reach = radii + 0.5 * (skin_abs + tol)
        p, q = _candidates(centers[:, 0].copy(), centers[:, 1].copy(), reach, tol)
        flat = np.sort(np.minimum(p, q) * n + np.maximum(p, q))
        self._i = flat // n
        self._j = flat - self._i * n


class _Grid:
    """Points sorted by the cell of a uniform grid of side ``h`` (m) over their bounding box.

    Cell ``(ix, iy)`` has key ``iy * width + ix + 1`` (a free column on each side, so the half
    stencil never wraps). Sorting by key makes each row of cells one contiguous range of
    ``order``. Cell starts are a dense array when the cells are few, else found by bisection
    in the sorted keys (a hash by sorting, for pathological spreads).
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, h: float) -> None:
        self.lo = (float(x.min()), float(y.min()))
        extent = max(float(x.max()) - self.lo[0], float(y.max()) - self.lo[1])
        self.h = max(h, extent / _MAX_CELLS_PER_AXIS, np.finfo(float).tiny)
        self.dims = (int((float(x.max()) - self.lo[0]) // self.h) + 1,
                     int((float(y.max()) - self.lo[1]) // self.h) + 1)
        self.width = self.dims[0] + 2
        key = self.cell(y, 1) * self.width + self.cell(x, 0) + 1
        self.order = np.argsort(key)
        self.key = key.take(self.order)
        n_cells = (self.dims[1] + 1) * self.width
        self.start: np.ndarray | None = None
        if n_cells <= _DENSE_CELLS_PER_PARTICLE * len(x) + _DENSE_CELLS_MIN:
            self.start = np.zeros(n_cells + 1, dtype=np.int64)
            np.cumsum(np.bincount(self.key, minlength=n_cells), out=self.start[1:])

    def cell(self, v: np.ndarray, axis: int) -> np.ndarray:
        """Cell index along ``axis`` of coordinates ``v`` (m), clipped to the grid."""
        c = (v - self.lo[axis]) // self.h
        return np.clip(c, 0, self.dims[axis] - 1).astype(np.int64)

    def first(self, k: np.ndarray) -> np.ndarray:
        """Position in ``order`` of the first point of cell key ``k`` (where it would be if empty)."""
        return self.start.take(k) if self.start is not None else np.searchsorted(self.key, k, "left")

    def stop(self, k: np.ndarray) -> np.ndarray:
        """Position in ``order`` one past the last point of cell key ``k``."""
        return self.start.take(k + 1) if self.start is not None else np.searchsorted(self.key, k, "right")


def _within(ax: np.ndarray, ay: np.ndarray, ar: np.ndarray, a: np.ndarray,
            bx: np.ndarray, by: np.ndarray, br: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask of candidate pairs ``(a, b)`` with ``|c_a - c_b| <= reach_a + reach_b``."""
    dx = ax.take(a) - bx.take(b)
    dy = ay.take(a) - by.take(b)
    cut = ar.take(a) + br.take(b)
    return dx * dx + dy * dy <= cut * cut


def _grid_pairs(x: np.ndarray, y: np.ndarray, reach: np.ndarray, grid: _Grid
                ) -> tuple[np.ndarray, np.ndarray]:
    """Pairs within reach among the gridded points (every reach ``< grid.h / 2``), by a half 3x3 stencil."""
    order, key, w = grid.order, grid.key, grid.width
    sx, sy, sr = x.take(order), y.take(order), reach.take(order)
    ps, qs = [], []
    for off in (0, 1, w - 1, w, w + 1):
        first = np.arange(1, len(x) + 1, dtype=np.int64) if off == 0 else grid.first(key + off)
        a, b = _ranges(first, grid.stop(key + off))
        keep = _within(sx, sy, sr, a, sx, sy, sr, b)
        ps.append(order.take(a[keep]))
        qs.append(order.take(b[keep]))
    return np.concatenate(ps), np.concatenate(qs)


def _block_pairs(x: np.ndarray, y: np.ndarray, reach: np.ndarray, grid: _Grid,
                 bx: np.ndarray, by: np.ndarray, br: np.ndarray, tol: float
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Pairs within reach between big points ``(bx, by, br)`` and the gridded points ``(x, y, reach)``.

    Each big point scans, row by row, the block of cells that its reach plus the largest
    gridded reach covers (a row of cells is one contiguous range of ``grid.order``). Returns
    (big index, gridded index), or None when the blocks would span more rows than a few per
    point (the caller then falls back to a single level).
    """
    rho = br + float(reach.max()) + tol
    iy0, iy1 = grid.cell(by - rho, 1), grid.cell(by + rho, 1)
    if int((iy1 - iy0 + 1).sum()) > _DENSE_CELLS_PER_PARTICLE * (len(x) + len(bx)) + _DENSE_CELLS_MIN:
        return None
    ix0, ix1 = grid.cell(bx - rho, 0), grid.cell(bx + rho, 0)
    owner, iy = _ranges(iy0, iy1 + 1)
    row = iy * grid.width + 1
    a, b = _ranges(grid.first(row + ix0.take(owner)), grid.stop(row + ix1.take(owner)))
    big = owner.take(a)
    keep = _within(bx, by, br, big, x, y, reach, grid.order.take(b))
    return big[keep], grid.order.take(b[keep])


def _candidates(x: np.ndarray, y: np.ndarray, reach: np.ndarray, tol: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``{p, q}`` (once, either orientation) with ``|c_p - c_q| <= reach_p + reach_q``.

    Two levels when sizes are spread: the points with reach up to ``cut`` (the largest reach
    not above twice the median) go in a grid of side ``2 cut``; the bigger ones (at most half
    of the points) scan blocks of that grid, and their own pairs come from the same function
    applied to them. Total work is then O(N) times a factor set by the median size, not the
    largest one. Falls back to one grid of side ``2 max reach`` when the blocks are too large.
    """
    n = len(x)
    if n < 2:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    med = float(np.median(reach))
    small = reach <= 2.0 * med
    if not small.all():
        si, bi = np.flatnonzero(small), np.flatnonzero(~small)
        sx, sy, sr = x.take(si), y.take(si), reach.take(si)
        grid = _Grid(sx, sy, 2.0 * float(sr.max()) + tol)
        bx, by, br = x.take(bi), y.take(bi), reach.take(bi)
        cross = _block_pairs(sx, sy, sr, grid, bx, by, br, tol)
        if cross is not None:
            p1, q1 = _grid_pairs(sx, sy, sr, grid)
            p3, q3 = _candidates(bx, by, br, tol)
            return (np.concatenate([si.take(p1), bi.take(cross[0]), bi.take(p3)]),
                    np.concatenate([si.take(q1), si.take(cross[1]), bi.take(q3)]))
    return _grid_pairs(x, y, reach, _Grid(x, y, 2.0 * float(reach.max()) + tol))


# -- compiled twins of the per-step work: the raw skin test and the exact filter ------------------
def _raw_fits_body(centers: np.ndarray, ref: np.ndarray, radii: np.ndarray, ref_radius: np.ndarray,
                   budget: float) -> bool:
    """:func:`_fits` of ``|c_p - c_p^build| + (R_p - R_p^build)`` (m): the two largest sum to <= budget."""
    n = centers.shape[0]
    block = 1024  # the result does not depend on it (maxima are exact)
    n_blocks = (n + block - 1) // block
    top = np.empty((n_blocks, 2))
    for b in nb.prange(n_blocks):
        first = -np.inf
        second = -np.inf
        bad = False
        for p in range(b * block, min(n, (b + 1) * block)):
            ux = centers[p, 0] - ref[p, 0]
            uy = centers[p, 1] - ref[p, 1]
            e = np.sqrt(ux * ux + uy * uy) + (radii[p] - ref_radius[p])
            bad |= e != e
            if e > first:
                second = first
                first = e
            elif e > second:
                second = e
        top[b, 0] = np.nan if bad else first
        top[b, 1] = second
    first = -np.inf
    second = -np.inf
    for b in range(n_blocks):
        if top[b, 0] != top[b, 0]:
            return False
        for e in (top[b, 0], top[b, 1]):
            if e > first:
                second = first
                first = e
            elif e > second:
                second = e
    return 2.0 * first <= budget or first + second <= budget


def _filter_count_body(centers: np.ndarray, radii: np.ndarray, i: np.ndarray, j: np.ndarray, block: int,
                       counts: np.ndarray) -> int:
    """Per block of cached pairs, how many pass ``|c_i - c_j|^2 <= (R_i + R_j)^2``; then the running sum."""
    m = i.shape[0]
    n_blocks = counts.shape[0] - 1
    for b in nb.prange(n_blocks):
        c = 0
        for k in range(b * block, min(m, (b + 1) * block)):
            p = i[k]
            q = j[k]
            dx = centers[p, 0] - centers[q, 0]
            dy = centers[p, 1] - centers[q, 1]
            r = radii[p] + radii[q]
            c += dx * dx + dy * dy <= r * r
        counts[b + 1] = c
    counts[0] = 0
    for b in range(n_blocks):
        counts[b + 1] += counts[b]
    return counts[n_blocks]


def _filter_fill_body(centers: np.ndarray, radii: np.ndarray, i: np.ndarray, j: np.ndarray, block: int,
                      counts: np.ndarray, out: np.ndarray) -> None:
    """The passing pairs, in the cached (sorted) order, at the offsets of :func:`_filter_count_body`."""
    m = i.shape[0]
    for b in nb.prange(counts.shape[0] - 1):
        o = counts[b]
        for k in range(b * block, min(m, (b + 1) * block)):
            p = i[k]
            q = j[k]
            dx = centers[p, 0] - centers[q, 0]
            dy = centers[p, 1] - centers[q, 1]
            r = radii[p] + radii[q]
            if dx * dx + dy * dy <= r * r:
                out[o, 0] = p
                out[o, 1] = q
                o += 1


_raw_fits = twins(_raw_fits_body)
_filter_count = twins(_filter_count_body)
_filter_fill = twins(_filter_fill_body)


#: Slots per block of the list kernels (the blocks do not depend on the thread count).
_SLOT_BLOCK = 4096


def _slot_keep_body(centers: np.ndarray, radii: np.ndarray, cowner: np.ndarray, cnbr: np.ndarray,
                    keep: np.ndarray, counts: np.ndarray) -> None:
    """Per slot of the cached lists, whether its pair passes the exact test (the filter's arithmetic, in
    the row order ``p < q``); per block of slots, the running sums of the kept slots (``counts[:, 0]``)
    and of those whose partner is the larger index (``counts[:, 1]``: the pairs' rows)."""
    m = cnbr.shape[0]
    n_blocks = counts.shape[0] - 1
    for b in nb.prange(n_blocks):
        c = 0
        u = 0
        for kk in range(b * _SLOT_BLOCK, min(m, (b + 1) * _SLOT_BLOCK)):
            k = np.uint64(kk)
            x = cowner[k]
            y = cnbr[k]
            lower = y < x
            p = y if lower else x
            q = x if lower else y
            dx = centers[p, 0] - centers[q, 0]
            dy = centers[p, 1] - centers[q, 1]
            r = radii[p] + radii[q]
            ok = dx * dx + dy * dy <= r * r
            keep[k] = ok
            c += ok
            u += ok & (not lower)
        counts[b + 1, 0] = c
        counts[b + 1, 1] = u
    counts[0, 0] = 0
    counts[0, 1] = 0
    for b in range(n_blocks):
        counts[b + 1, 0] += counts[b, 0]
        counts[b + 1, 1] += counts[b, 1]


def _slot_compact_body(cowner: np.ndarray, cnbr: np.ndarray, keep: np.ndarray, counts: np.ndarray,
                       rank: np.ndarray, nbr: np.ndarray, src: np.ndarray, pairs: np.ndarray) -> None:
    """The kept slots in the cached order (``nbr``, and ``src``: each one's cached slot), ``rank[k]``: the
    kept slots before cached slot ``k``, and the rows ``(x, y > x)`` in order. Writes without branches:
    a slot's values go to the next free position, which the next kept slot of the block overwrites
    (a block never writes past its own range)."""
    m = cnbr.shape[0]
    n_blocks = counts.shape[0] - 1
    for b in nb.prange(n_blocks):
        o = counts[b, 0]
        u = counts[b, 1]
        o_end = counts[b + 1, 0]
        u_end = counts[b + 1, 1]
        for kk in range(b * _SLOT_BLOCK, min(m, (b + 1) * _SLOT_BLOCK)):
            k = np.uint64(kk)
            x = cowner[k]
            y = cnbr[k]
            ok = keep[k]
            rank[k] = o
            if o < o_end:
                nbr[np.uint64(o)] = y
                src[np.uint64(o)] = kk
            if u < u_end:
                pairs[np.uint64(u), 0] = x
                pairs[np.uint64(u), 1] = y
            o += ok
            u += ok & (y > x)
    rank[m] = counts[n_blocks, 0]


def _slot_mirror_body(cfirst: np.ndarray, cmirror: np.ndarray, rank: np.ndarray, src: np.ndarray,
                      first: np.ndarray, mirror: np.ndarray) -> None:
    """``mirror``: the kept position of each kept slot's cached mirror; ``first``: each particle's first
    kept position."""
    m = src.shape[0]
    n1 = cfirst.shape[0]
    for t in nb.prange(max(m, n1)):
        if t < m:
            mirror[t] = rank[cmirror[src[t]]]
        if t < n1:
            first[t] = rank[cfirst[t]]


_slot_keep = twins(_slot_keep_body)
_slot_compact = twins(_slot_compact_body)
_slot_mirror = twins(_slot_mirror_body)
