"""How many threads the compiled step uses: chosen once, when the simulation is built.

The count comes, in this order of precedence, from the config (``[run] threads``, which the
runner hands to the builder), the builder (:meth:`SimulationBuilder.threads
<hedgehog.SimulationBuilder.threads>`), the environment variable ``HEDGEHOG_THREADS``, and
otherwise every core numba may use (``numba.config.NUMBA_NUM_THREADS``, the number of CPUs
unless ``NUMBA_NUM_THREADS`` says otherwise). Results do not depend on it: every kernel
gathers per particle in spike order and every sum runs over fixed blocks of spikes, so one
thread and many give the same bits (docs/performance.md).

numba runs the parallel kernels on its TBB threading layer when the ``tbb`` package is
installed (a dependency on x86-64; numba picks it first): TBB's workers spin briefly before they
sleep, so a step's ~10 parallel regions do not each pay a wake-up from the operating system,
and it is thread- and fork-safe. Without TBB (other machines, or ``NUMBA_THREADING_LAYER=omp``)
numba uses OpenMP, and importing this module sets ``OMP_WAIT_POLICY=PASSIVE`` unless the
environment sets it: OpenMP's threads otherwise spin between parallel regions, and on a
machine whose cores are busy with other work the spinning thread keeps the working one waiting
(measured: two threads five times slower than one at 10^4 particles on a loaded two-core
machine). A passive wake-up costs 70-140 us a region (TBB: 16-27 us; ``benchmarks/bench_wakeup.py``,
docs/performance.md "Threads").
"""

from __future__ import annotations

import os

from hedgehog.errors import ValidationError

#: The environment variable read when neither the config nor the builder sets the count.
ENV = "HEDGEHOG_THREADS"

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def available() -> int:
    """The most threads numba may run (``NUMBA_NUM_THREADS``, fixed when numba is imported)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def check(field: str, value: object) -> int:
    """``value`` as a thread count in ``[1, available()]``, else a ValidationError naming ``field``."""
    limit = available()
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise ValidationError(field, f"must be an integer in [1, {limit}], got {value!r}")
    try:
        n = int(value)
    except ValueError:
        raise ValidationError(field, f"must be an integer in [1, {limit}], got {value!r}") from None
    if not 1 <= n <= limit:
        raise ValidationError(field, f"must be an integer in [1, {limit}] (the cores numba may use; "
                                     f"NUMBA_NUM_THREADS raises the limit), got {n}")
    return n


def resolve(requested: int | None) -> int:
    """The thread count of a new simulation: ``requested`` if given, else ``HEDGEHOG_THREADS``, else all."""
    if requested is not None:
        return check("threads", requested)
    env = os.environ.get(ENV, "").strip()
    if env:
        return check(ENV, env)
    return available()


def activate(threads: int) -> None:
    """Make numba's parallel kernels called from this thread use ``threads`` threads."""
    import numba

    from hedgehog.compiled import active_threads

    if active_threads() != threads:
        numba.set_num_threads(threads)
