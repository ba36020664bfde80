"""``hedgehog.sweep(...)``: run a sweep on Dask and return its results table.

Output folder (``out``)::

    sweep.json            the design: base config, swept keys, every run's values, seed and fingerprint
    results.parquet       one row per run (hedgehog.sweeps.table), rewritten atomically after every run
    results.csv           the same table as CSV
    compaction_curves.png every run's compaction curve and Heckel plot, coloured by a swept value
    runs/run_0000/        each run's own output folder (run.json, history.csv, ...; docs/output.md)
"""

from __future__ import annotations

import datetime as _dt
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from hedgehog.errors import HedgehogError
from hedgehog.io.runinfo import write_run_json
from hedgehog.sweeps import table
from hedgehog.sweeps.execute import dask_client, n_workers, run_specs
from hedgehog.sweeps.record import is_done
from hedgehog.sweeps.spec import SweepSpec, load_sweep, parse_sweep
from hedgehog.sweeps.task import base_row, reused_row

FIGURE = "compaction_curves.png"


class SweepError(HedgehogError):
    """Some runs of a sweep failed (each is a row of the table with its error)."""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def resolve(spec: str | Path | Mapping[str, Any] | SweepSpec, out: str | Path | None) -> SweepSpec:
    """A :class:`SweepSpec` from a sweep file, a sweep document or a spec, with absolute run folders."""
    if isinstance(spec, SweepSpec):
        s = spec
    elif isinstance(spec, Mapping):
        s = parse_sweep(spec, None, out)
    else:
        s = load_sweep(spec, out)
    return s


def pending_row(spec: Any) -> dict[str, Any]:
    return {**base_row(spec), "status": "pending", "error": None, "reused": False}


def sweep(spec: str | Path | Mapping[str, Any] | SweepSpec, *, out: str | Path | None = None,
          scheduler: str | None = None, workers: int | None = None, client: Any = None,
          progress: bool = True, echo: Callable[[str], None] | None = None) -> Any:
    """Run every run of the sweep ``spec`` (a ``SWEEP.toml`` path or its parsed document) on Dask.

    ``scheduler`` is a Dask scheduler address (``tcp://host:port``); without it a
    :class:`~dask.distributed.LocalCluster` of ``workers`` single-threaded processes is
    started (``client``: use an existing :class:`~dask.distributed.Client`). Runs already
    finished by an earlier call (same folder, same resolved config) are not run again.
    Returns the results table as a :class:`pandas.DataFrame` (also written to ``out``);
    failed runs are rows with ``status = "failed"`` and their ``error``.
    """
    s = resolve(spec, out)
    out_dir = s.out_dir.absolute()
    s = _absolute(s, out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clock = time.perf_counter()
    rows: dict[int, dict[str, Any]] = {}
    todo = []
    for r in s.runs:
        if is_done(r.run_dir, r.fingerprint):
            rows[r.index] = reused_row(r, s.heckel_min_fraction)
        else:
            rows[r.index] = pending_row(r)
            todo.append(r)
    info: dict[str, Any] = {
        "description": s.description, "sweep_file": s.path, "axes": list(s.axes), "colour_by": s.colour_by,
        "base": s.base, "started": _now(), "status": "running", "scheduler": scheduler or "LocalCluster",
        "runs": [{"run": r.index, "values": r.values, "seed": r.seed, "fingerprint": r.fingerprint,
                  "run_dir": r.run_dir} for r in s.runs],
        "reused": len(s.runs) - len(todo),
    }
    import hedgehog

    info["hedgehog_version"] = hedgehog.__version__
    write_run_json(out_dir / "sweep.json", info)

    def record(row: dict[str, Any]) -> None:
        rows[int(row["run"])] = row
        table.write(table.frame(rows.values(), s.axes), out_dir)

    table.write(table.frame(rows.values(), s.axes), out_dir)
    status = "failed"
    try:
        if todo:
            with dask_client(scheduler, workers, client) as c:
                info["workers"] = n_workers(c)
                write_run_json(out_dir / "sweep.json", info)
                run_specs(c, todo, heckel_min_fraction=s.heckel_min_fraction, on_row=record,
                          progress=progress, desc="sweep")
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        for r in todo:  # a run that finished on its worker, whose result never reached this client
            if rows[r.index]["status"] == "pending" and is_done(r.run_dir, r.fingerprint):
                rows[r.index] = {**reused_row(r, s.heckel_min_fraction), "reused": False}
        df = table.frame(rows.values(), s.axes)
        table.write(df, out_dir)
        from hedgehog.sweeps.figure import plot_curves

        figure = plot_curves(list(df.to_dict("records")), s.colour_by, out_dir / FIGURE,
                             title=s.description)
        counts = df["status"].value_counts().to_dict()
        info.update(status=status, finished=_now(), wall_clock=time.perf_counter() - clock, counts=counts)
        write_run_json(out_dir / "sweep.json", info)
    if echo is not None:
        echo(summary(df, out_dir, figure, info))
    return df


def _absolute(s: SweepSpec, out_dir: Path) -> SweepSpec:
    import attrs

    runs = tuple(attrs.evolve(r, run_dir=str(out_dir / "runs" / Path(r.run_dir).name)) for r in s.runs)
    return attrs.evolve(s, out_dir=out_dir, runs=runs)


def summary(df: Any, out_dir: Path, figure: Path | None, info: Mapping[str, Any]) -> str:
    """What ``hedgehog sweep`` prints at the end."""
    n = len(df)
    finished = int((df["status"] == "finished").sum())
    reused = int(df["reused"].fillna(False).astype(bool).sum())
    failed = int((df["status"] == "failed").sum())
    lines = [f"hedgehog sweep: {n} runs: {finished} finished ({reused} reused from an earlier sweep), "
             f"{failed} failed, {n - finished - failed} other; {info.get('wall_clock', 0.0):.1f} s"
             + (f" on {info['workers']} workers" if "workers" in info else " (nothing left to run)")]
    for _, row in df[df["status"] == "failed"].iterrows():
        lines.append(f"  run {row['run']} failed: {row['error']}")
    lines.append(f"table: {out_dir / 'results.parquet'}, {out_dir / 'results.csv'}")
    if figure is not None:
        lines.append(f"figure: {figure}")
    return "\n".join(lines)


def check_failures(df: Any) -> None:
    """SweepError when a run of the table did not finish (after everything was written)."""
    bad = df[df["status"] != "finished"]
    if len(bad):
        first = bad.iloc[0]
        raise SweepError(f"{len(bad)} of {len(df)} runs did not finish (first: run {first['run']}, "
                         f"{first['status']}: {first['error']}); see the table's status and error columns")
