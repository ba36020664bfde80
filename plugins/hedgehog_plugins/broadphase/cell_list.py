"""Uniform-grid cell list with a Verlet skin: O(N) broad phase (MODEL.md section 2, step 1).

See ``docs/broadphase.md`` for the algorithm, the skin rule and the guarantees.
"""

from __future__ import annotations

import attrs
import numpy as np

from hedgehog.broadphase import BroadPhase
from hedgehog.errors import SimulationError, ValidationError

_MAX_CELLS_PER_AXIS = 2**30
_DENSE_CELLS_PER_PARTICLE = 4
_DENSE_CELLS_MIN = 1024


def _check_skin(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (np.isfinite(value) and value >= 0.0):
        raise ValidationError("broad_phase.skin",
                              f"must be finite and >= 0 (multiples of the mean radius), got {value!r}")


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
            ``|c_p - c_p^build| + (R_p - R_p^build)`` sum to more than ``s``. 0 rebuilds on any motion.
        n_builds: number of neighbour-list builds so far (diagnostic).

    Every call returns the cached candidates filtered by the exact criterion
    ``|c_p - c_q| <= R_p + R_q`` on the current input, rows ``p < q`` sorted
    lexicographically: the same array :class:`~hedgehog.broadphase.NSquared` returns.
    The grid (cell size ``2 max R + s``) is laid over the particles' bounding box at each
    build, so a shrinking die or particles leaving the initial region need nothing special.
    Work per build is O(N) for bounded ratios ``max R / mean R``.
    """

    skin: float = attrs.field(default=0.3, converter=float, validator=_check_skin)
    n_builds: int = attrs.field(default=0, init=False)
    _ref_center: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _ref_radius: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _skin_abs: float = attrs.field(default=0.0, init=False, repr=False)
    _ref_offset: tuple[np.ndarray, np.ndarray] | None = attrs.field(default=None, init=False, repr=False)
    _gram_inv: np.ndarray | None = attrs.field(default=None, init=False, repr=False)
    _i: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)
    _j: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)

    def reset(self) -> None:
        self._ref_center = None
        self._ref_radius = None
        self._ref_offset = None
        self._gram_inv = None
        self._i = np.empty(0, np.int64)
        self._j = np.empty(0, np.int64)

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        centers = np.asarray(centers, dtype=float)
        radii = np.asarray(radii, dtype=float)
        if self._stale(centers, radii):
            self._build(centers, radii)
        i, j = self._i, self._j
        if len(i) == 0:
            return np.empty((0, 2), dtype=np.int64)
        x, y = centers[:, 0], centers[:, 1]
        dx = x.take(i) - x.take(j)
        dy = y.take(i) - y.take(j)
        r = radii.take(i) + radii.take(j)
        keep = dx * dx + dy * dy <= r * r
        return np.stack([i[keep], j[keep]], axis=1)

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
        self.n_builds += 1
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
        r_max = float(radii.max())
        skin_abs = self.skin * float(radii.mean())
        lo = centers.min(axis=0)
        extent = centers.max(axis=0) - lo
        tol = 1e-9 * (2.0 * r_max + skin_abs) + 1e-12 * (float(np.abs(centers).max()) + float(extent.max()))
        self._skin_abs = skin_abs
        reach = 2.0 * r_max + skin_abs + tol
        h = max(reach + tol, float(extent.max()) / _MAX_CELLS_PER_AXIS, np.finfo(float).tiny)
        dims = (extent // h).astype(np.int64) + 1
        cell = np.minimum(((centers - lo) // h).astype(np.int64), dims - 1)
        width = int(dims[0]) + 2
        key = cell[:, 1] * width + (cell[:, 0] + 1)
        order = np.argsort(key)
        skey = key.take(order)
        n_cells = (int(dims[1]) + 1) * width

        if n_cells <= _DENSE_CELLS_PER_PARTICLE * n + _DENSE_CELLS_MIN:
            start = np.zeros(n_cells + 1, dtype=np.int64)
            np.cumsum(np.bincount(skey, minlength=n_cells), out=start[1:])

            def bounds(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return start.take(k), start.take(k + 1)
        else:
            def bounds(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return np.searchsorted(skey, k, "left"), np.searchsorted(skey, k, "right")

        sx, sy = centers[:, 0].take(order), centers[:, 1].take(order)
        sr = radii.take(order)
        reach_r = sr + 0.5 * (skin_abs + tol)
        pos = np.arange(n, dtype=np.int64)
        parts = []
        for off in (0, 1, width - 1, width, width + 1):
            first, stop = bounds(skey + off)
            if off == 0:
                first = pos + 1
            a, b = _ranges(first, stop)
            dx = sx.take(a) - sx.take(b)
            dy = sy.take(a) - sy.take(b)
            cut = reach_r.take(a) + reach_r.take(b)
            keep = dx * dx + dy * dy <= cut * cut
            p = order.take(a[keep])
            q = order.take(b[keep])
            parts.append(np.minimum(p, q) * n + np.maximum(p, q))
        flat = np.sort(np.concatenate(parts))
        self._i = flat // n
        self._j = flat - self._i * n
