"""Runs as tasks on Dask (``dask.distributed``): a local cluster by default, or a scheduler by address.

Each run is one task (:func:`hedgehog.sweeps.task.execute`) submitted as a future;
results are collected with :func:`~dask.distributed.as_completed` as they finish, so each
finished run is recorded at once. Dask's own mechanisms carry the faults: a task whose worker
dies is rescheduled on another worker (up to the scheduler's ``allowed-failures``, then it
fails with ``KilledWorker`` and becomes a failed row), and a task that raises an unexpected
exception is retried ``retries`` times. A run that fails for a hedgehog reason is a result (a
failed row), not an exception, so it is not retried: runs are deterministic.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from hedgehog.errors import HedgehogError, ValidationError
from hedgehog.sweeps.task import RunSpec, execute, failed_row

#: Extra attempts of a task that raised something other than a HedgehogError.
DEFAULT_RETRIES = 1
#: Seconds to wait for a scheduler given by address.
CONNECT_TIMEOUT = 15


class SchedulerError(HedgehogError):
    """The Dask scheduler cannot be reached or started."""


def default_workers() -> int:
    """One worker process per core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: Any, scheduler: str | None) -> int | None:
    """``workers`` validated (an integer >= 1, and only for a local cluster)."""
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError("--workers", f"must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        raise ValidationError("--workers", "applies to the local cluster only; with --scheduler the "
                                           "cluster's own workers run the tasks")
    return workers


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, client: Any = None
                ) -> Iterator[Any]:
    """A :class:`dask.distributed.Client`: ``client`` itself, one connected to ``scheduler``
    (``tcp://host:port``), or one of a new :class:`~dask.distributed.LocalCluster` of ``workers``
    single-threaded worker processes (default: one per core), closed on exit."""
    if client is not None:
        yield client
        return
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the 'sweep' extra is installed with 'dev'
        raise SchedulerError(f"dask.distributed is not installed ({exc}); install hedgehog[sweep]") from None
    check_workers(workers, scheduler)
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise SchedulerError(f"cannot connect to the Dask scheduler at {scheduler!r}: "
                                 f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
        with c:
            yield c
        return
    n = workers if workers is not None else default_workers()
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as c:
        yield c


def n_workers(client: Any) -> int:
    """Workers connected to the client's scheduler now."""
    try:
        return len(client.scheduler_info(n_workers=-1)["workers"])
    except TypeError:  # older distributed: no n_workers argument
        return len(client.scheduler_info()["workers"])


def task_key(spec: RunSpec) -> str:
    """The Dask key of a run: its folder name and fingerprint (a resubmitted identical run shares it)."""
    return f"hedgehog-run-{spec.label}-{spec.fingerprint[:16]}"


def run_specs(client: Any, specs: Sequence[RunSpec], *, heckel_min_fraction: float,
              on_row: Callable[[dict[str, Any]], None] | None = None, progress: bool = False,
              retries: int = DEFAULT_RETRIES, desc: str = "runs") -> list[dict[str, Any]]:
    """Submit every spec as a task, return the rows in the order they finished.

    ``on_row`` is called with each row as soon as its run ends (to record it). On
    KeyboardInterrupt the remaining tasks are cancelled and the interrupt propagates.
    """
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    if not specs:
        return []
    futures = {client.submit(execute, s, heckel_min_fraction, key=task_key(s), pure=False,
                             retries=retries): s for s in specs}
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=len(specs), unit="run", desc=desc, disable=not progress, dynamic_ncols=True)
    try:
        for fut in as_completed(futures):
            spec = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # the task failed on Dask's side (KilledWorker, a bug, ...)
                row = failed_row(spec, f"{type(exc).__name__}: {' '.join(str(exc).split())}")
            rows.append(row)
            if on_row is not None:
                on_row(row)
            bar.update()
            bar.set_postfix(failed=sum(r["status"] != "finished" for r in rows), refresh=False)
    except BaseException:
        client.cancel(list(futures), force=True)
        raise
    finally:
        bar.close()
    return rows
