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
    _i: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)
    _j: np.ndarray = attrs.field(factory=lambda: np.empty(0, np.int64), init=False, repr=False)

    def reset(self) -> None:
        self._ref_center = None
        self._ref_radius = None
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
        """Whether some pair may have come within reach that the cached list does not hold."""
        ref = self._ref_center
        if ref is None or ref.shape != centers.shape or radii.shape != (len(centers),):
            return True
        n = len(centers)
        if n < 2:
            return False
        d = centers - ref
        e = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        e += radii
        e -= self._ref_radius
        budget = self._skin_abs
        if 2.0 * float(e.max()) <= budget:
            return False
        top = np.partition(e, n - 2)[n - 2:]
        return not float(top[0] + top[1]) <= budget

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
        order = np.argsort(key, kind="stable")
        skey = key[order]
        n_cells = (int(dims[1]) + 1) * width

        if n_cells <= _DENSE_CELLS_PER_PARTICLE * n + _DENSE_CELLS_MIN:
            start = np.zeros(n_cells + 1, dtype=np.int64)
            np.cumsum(np.bincount(skey, minlength=n_cells), out=start[1:])

            def bounds(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return start[k], start[k + 1]
        else:
            def bounds(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return np.searchsorted(skey, k, "left"), np.searchsorted(skey, k, "right")

        pos = np.arange(n, dtype=np.int64)
        a_parts, b_parts = [], []
        for off in (0, 1, width - 1, width, width + 1):
            first, stop = bounds(skey + off)
            if off == 0:
                first = pos + 1
            a, b = _ranges(first, stop)
            a_parts.append(a)
            b_parts.append(b)
        a = np.concatenate(a_parts)
        b = np.concatenate(b_parts)
        sc = centers[order]
        sr = radii[order]
        dx = sc[a, 0] - sc[b, 0]
        dy = sc[a, 1] - sc[b, 1]
        cut = sr[a] + sr[b] + (skin_abs + tol)
        keep = dx * dx + dy * dy <= cut * cut
        p = order[a[keep]]
        q = order[b[keep]]
        flat = np.sort(np.minimum(p, q) * n + np.maximum(p, q))
        self._i = flat // n
        self._j = flat - self._i * n
