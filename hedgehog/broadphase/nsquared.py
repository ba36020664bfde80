"""The paper's primitive all-pairs search (section 3.2), vectorised in blocks."""

from __future__ import annotations

from collections.abc import Callable

import attrs
import numpy as np

from hedgehog.broadphase import BroadPhase


@attrs.define
class NSquared(BroadPhase):
    """Tests all ``N (N - 1) / 2`` pairs: exact, O(N^2); the reference for other broad phases.

    ``block`` (particles) bounds the memory of one vectorised block of tests.
    """

    block: int = attrs.field(default=2048, validator=attrs.validators.ge(1))

    def particle_pairs(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        n = len(centers)
        out = []
        for start in range(0, n, self.block):
            stop = min(n, start + self.block)
            d = centers[start:stop, None, :] - centers[None, start:, :]
            d2 = np.einsum("ijk,ijk->ij", d, d)
            r = radii[start:stop, None] + radii[None, start:]
            ii, jj = np.nonzero(d2 <= r * r)
            jj = jj + start
            ii = ii + start
            keep = jj > ii
            out.append(np.stack([ii[keep], jj[keep]], axis=1))
        if not out:
            return np.empty((0, 2), dtype=np.int64)
        return np.concatenate(out).astype(np.int64)

    def compiled_pairs(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
        """:func:`hedgehog.geometry.neighbours.all_pairs`: the same pairs in the same order, compiled."""
        if type(self).particle_pairs is not NSquared.particle_pairs:
            return None
        from hedgehog.geometry import neighbours

        return neighbours.all_pairs
