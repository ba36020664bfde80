"""Serial and parallel compiled twins of one kernel, and the rules every parallel kernel keeps.

A kernel body is written once with ``numba.prange``; :func:`twins` compiles it twice, as a
serial function and as a parallel one (separate on-disk caches). Both give the same bits:

* every loop over ``prange`` writes only its own items (a particle's spikes, a block of
  spikes); there are no atomics and no scatter across items;
* every floating-point sum over spikes runs in fixed blocks of :data:`BLOCK` consecutive
  spikes, each block in spike order, then the block sums in block order. The blocks do not
  depend on the thread count, and for at most ``BLOCK`` spikes this is the plain sum in spike
  order.

:func:`parallel` says whether a call should take the parallel twin: more than one numba thread
is active (the simulation activates its count, :mod:`hedgehog.parallel`) and the work is
large enough to pay for starting the threads.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

import numba as nb

_npp: types.ModuleType | None
try:
    from numba.np.ufunc import parallel as _npp
except ImportError:  # pragma: no cover - another numba layout: the public function only
    _npp = None
else:
    if not hasattr(_npp, "_is_initialized"):  # pragma: no cover
        _npp = None

#: Spikes per block of the deterministic sums.
BLOCK = 4096
#: Fewer items than this run serially: starting the threads costs more than it saves.
PARALLEL_MIN = 50_000


def twins(fn: Callable[..., Any], **options: Any) -> tuple[Any, Any]:
    """``(serial, parallel)`` numba dispatchers of the Python function ``fn`` (cached on disk)."""
    serial = nb.njit(cache=True, **options)(fn)
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel", fn.__defaults__,
                              fn.__closure__)
    copy.__qualname__ = fn.__qualname__ + "_parallel"
    copy.__doc__ = fn.__doc__
    par = nb.njit(cache=True, parallel=True, **options)(copy)
    return serial, par


def active_threads() -> int:
    """``numba.get_num_threads()`` for this thread, without its Python-level locking once numba's threads run.

    ``numba.get_num_threads`` takes two locks on every call to make sure the thread pool is up
    (about 4 us, ten times a step); once it is, numba's own C function answers directly.
    """
    get = getattr(_npp, "_get_num_threads", None) if _npp is not None and _npp._is_initialized else None
    if get is not None:
        n = int(get())
        if n > 0:
            return n
    return int(nb.get_num_threads())


def parallel(items: int) -> bool:
    """Whether a kernel over ``items`` items should run its parallel twin now."""
    return items >= PARALLEL_MIN and active_threads() > 1


def pick(pair: tuple[Any, Any], items: int) -> Any:
    """The serial or the parallel dispatcher of ``pair`` for ``items`` items (:func:`parallel`)."""
    return pair[1] if parallel(items) else pair[0]
