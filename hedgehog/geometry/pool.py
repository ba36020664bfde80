"""Output arrays that an operation reuses once nobody holds them any more.

A step's outputs (directions, tips, crossings, forces, ...) outlive the call that fills them:
the evaluation holds them, the state keeps some after the commit, an integrator may keep a
trial. So an operation cannot own fixed scratch arrays for them. A :class:`Pool` hands out an
array of the requested shape and dtype, reusing one of its own only when no one but the pool
references it (``sys.getrefcount``): a long run cycles through a few generations of the same
memory. Above the C allocator's mmap limit (32 MiB) every fresh array is mapped anew and
each step would pay its page faults and zeroing; below it the pool still saves the
allocator's work. Small arrays are plain ``np.empty``.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

#: Arrays smaller than this (bytes) are not pooled.
MIN_BYTES = 1 << 20
#: Free arrays kept per (shape, dtype) beyond those in use.
FREE_PER_KEY = 4
#: References a free array has inside :meth:`Pool.take`: the pool's list and the call's argument.
_FREE_REFS = 2


class Pool:
    """Reusable uninitialised arrays for one operation's outputs (thread-safe)."""

    def __init__(self, min_bytes: int | None = None) -> None:
        self.min_bytes = MIN_BYTES if min_bytes is None else int(min_bytes)
        self._arrays: dict[tuple[tuple[int, ...], str], list[np.ndarray]] = {}
        self._lock = threading.Lock()

    def take(self, shape: tuple[int, ...] | int, dtype: type | str = np.float64) -> np.ndarray:
        """An uninitialised C-contiguous array of ``shape`` and ``dtype`` that no one else references."""
        shape = (shape,) if isinstance(shape, int) else tuple(int(s) for s in shape)
        dt = np.dtype(dtype)
        size = dt.itemsize
        for s in shape:
            size *= s
        if size < self.min_bytes:
            return np.empty(shape, dtype=dt)
        key = (shape, dt.str)
        with self._lock:
            arrays = self._arrays.setdefault(key, [])
            free = [i for i in range(len(arrays)) if sys.getrefcount(arrays[i]) <= _FREE_REFS]
            if free:
                found = arrays[free[0]]
                for i in reversed(free[1 + FREE_PER_KEY:]):
                    del arrays[i]
                return found
            a = np.empty(shape, dtype=dt)
            arrays.append(a)
            return a

    @property
    def n_arrays(self) -> int:
        """Arrays the pool holds (in use or free)."""
        return sum(len(v) for v in self._arrays.values())

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays the pool holds."""
        return sum(a.nbytes for v in self._arrays.values() for a in v)

    def clear(self) -> None:
        """Forget every array (those in use stay valid for their holders)."""
        with self._lock:
            self._arrays.clear()
