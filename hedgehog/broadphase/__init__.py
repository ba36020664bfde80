"""Broad phase: candidate particle pairs and particle-wall pairs (docs/model.md §2.1).

The interface
-------------
A :class:`BroadPhase` receives the frozen centres (m) and enveloping radii
``R_p = max_i l_probe_i`` (m) and returns every particle pair ``{p, q}`` with
``|c_p - c_q| <= R_p + R_q``. It may return more candidates, never fewer. An
implementation may keep state between steps (a cell list with a skin).
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from hedgehog.geometry.segments import point_segment_distance


class BroadPhase(abc.ABC):
    """Interface of a broad phase."""

    @abc.abstractmethod
    def particle_pairs(self, centers: NDArray[np.float64], radii: NDArray[np.float64]) -> NDArray[np.int64]:
        """Candidate pairs as an ``(P, 2)`` int64 array with ``p < q`` in each row, each pair once."""

    def wall_pairs(self, centers: NDArray[np.float64], radii: NDArray[np.float64],
                   wall_p0: NDArray[np.float64], wall_p1: NDArray[np.float64]) -> NDArray[np.int64]:
        """Candidate ``(particle, wall)`` rows whose enveloping circle touches the wall segment.

        Walls are few, so the default tests every particle against every wall at once.
        """
        if len(wall_p0) == 0 or len(centers) == 0:
            return np.empty((0, 2), dtype=np.int64)
        dist = point_segment_distance(centers[:, None, :], wall_p0[None], wall_p1[None])
        p, w = np.nonzero(dist <= radii[:, None])
        return np.stack([p, w], axis=1).astype(np.int64)

    def reset(self) -> None:  # noqa: B027 - optional hook
        """Forget cached state (called when particles are moved by hand)."""

    # -- compiled twins (chosen once, when the simulation is built) ---------------------
    def compiled_pairs(self) -> (Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.int64]]
                                 | None):
        """A compiled function equal to :meth:`particle_pairs` (same array), or None (the default).

        A subclass that overrides :meth:`particle_pairs` of a class with a twin overrides this too.
        """
        return None

    def compiled_lists(self) -> (Callable[[NDArray[np.float64], NDArray[np.float64]],
                                          tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                                                NDArray[np.int64]]] | None):
        """A compiled function of ``(centers, radii)`` returning ``(pairs, first, partner, mirror)``, or None.

        ``pairs`` is :meth:`particle_pairs`'s array and the rest is
        :func:`hedgehog.geometry.neighbours.neighbour_lists` of it, bit for bit: for a broad phase
        that can build the per-particle lists without the serial pass over the pairs. None (the
        default): the compiled detection builds the lists from :meth:`compiled_pairs`' array.
        """
        return None

    def compiled_wall_pairs(self) -> Callable[..., NDArray[np.int64]] | None:
        """The compiled twin of :meth:`wall_pairs`: the kernel of the default test, None if overridden."""
        if type(self).wall_pairs is not BroadPhase.wall_pairs:
            return None
        from hedgehog.geometry import neighbours

        return neighbours.wall_pairs


def brute_force_pairs(centers: NDArray[np.float64], radii: NDArray[np.float64]) -> NDArray[np.int64]:
    """Every pair with touching enveloping circles, by testing all ``N (N-1) / 2`` pairs."""
    n = len(centers)
    i, j = np.triu_indices(n, k=1)
    d2 = np.sum((centers[i] - centers[j]) ** 2, axis=1)
    r = radii[i] + radii[j]
    keep = d2 <= r * r
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int64)


from hedgehog.broadphase.nsquared import NSquared  # noqa: E402

__all__ = ["BroadPhase", "NSquared", "brute_force_pairs"]
