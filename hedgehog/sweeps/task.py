"""One run as a Dask task: validate, run into its own folder, summarise; never raise for a failed run.

:func:`execute` runs on a worker. A :class:`~hedgehog.errors.HedgehogError` (the run blew up,
a particle left the die, the particles do not fit) is a result, not a crash: it comes back as
a row with ``status = "failed"`` and the error, after the runner has written the run's outputs.
Anything else (a bug, a full disk) propagates, so that Dask's ``retries`` apply to it.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import attrs

from hedgehog.analysis import read_run_json, summarize_run
from hedgehog.errors import HedgehogError
from hedgehog.io.runinfo import write_run_json
from hedgehog.sweeps.record import POINT_FILE


@attrs.frozen
class RunSpec:
    """A run to make: its index and folder, the TOML document, the values that made it and its fingerprint.

    ``values`` maps dotted config keys to the values set on the base config (the swept or fitted
    ones); ``document`` is the complete config document; ``source`` is what ``run.json`` records
    as the config file.
    """

    index: int
    run_dir: str
    document: dict[str, Any]
    values: dict[str, Any]
    seed: int
    fingerprint: str
    source: str | None = None

    @property
    def label(self) -> str:
        return Path(self.run_dir).name


def _worker_name() -> str:
    try:
        from dask.distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def base_row(spec: RunSpec) -> dict[str, Any]:
    """The identifying columns of a run's row."""
    return {"run": spec.index, **spec.values, "seed": spec.seed, "run_dir": spec.run_dir,
            "fingerprint": spec.fingerprint}


def finished_row(spec: RunSpec, status: str, error: str | None, wall: float, reused: bool,
                 worker: str, heckel_min_fraction: float) -> dict[str, Any]:
    """A row with the run's summary quantities read back from its folder."""
    return {**base_row(spec), "status": status, "error": error, "wall_time": wall, "reused": reused,
            "worker": worker, **summarize_run(spec.run_dir, heckel_min_fraction)}


def reused_row(spec: RunSpec, heckel_min_fraction: float) -> dict[str, Any]:
    """The row of a run a previous sweep finished (its wall time is the one recorded in ``run.json``)."""
    info = read_run_json(spec.run_dir)
    wall = info.get("wall_clock")
    return finished_row(spec, "finished", None, float(wall) if isinstance(wall, int | float) else math.nan,
                        True, "", heckel_min_fraction)


def failed_row(spec: RunSpec, error: str, worker: str = "") -> dict[str, Any]:
    """The row of a run that never produced a result (the task itself failed, e.g. its worker died)."""
    return {**base_row(spec), "status": "failed", "error": error, "wall_time": math.nan, "reused": False,
            "worker": worker, **summarize_run(spec.run_dir)}


def execute(spec: RunSpec, heckel_min_fraction: float) -> dict[str, Any]:
    """Run ``spec`` on this worker and return its row (status ``finished``, ``stopped`` or ``failed``)."""
    from hedgehog.config import parse_config
    from hedgehog.runner import run

    # One Dask worker, one run, one thread: the step would otherwise take every core of the
    # machine in every worker (the config's [run] threads still wins).
    os.environ.setdefault("HEDGEHOG_THREADS", "1")
    clock = time.perf_counter()
    out = Path(spec.run_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_run_json(out / POINT_FILE, {"run": spec.index, "values": spec.values, "seed": spec.seed,
                                      "fingerprint": spec.fingerprint})
    worker = _worker_name()
    error: str | None = None
    try:
        cfg = parse_config(spec.document, source=spec.source)
        run(cfg, out, progress=False, overwrite=True)  # a point run again replaces its earlier outputs
    except HedgehogError as exc:
        error = " ".join(str(exc).split())
    status = read_run_json(out).get("status", "failed") if error is None else "failed"
    return finished_row(spec, status, error, time.perf_counter() - clock, False, worker, heckel_min_fraction)
