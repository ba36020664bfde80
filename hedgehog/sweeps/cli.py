"""``hedgehog sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--out DIR] [--no-progress]``.

Registered on the ``hedgehog`` command by :func:`register`; importing this module does not
import Dask (the command does, when it runs).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
from collections.abc import Iterator
from typing import Any

from hedgehog._validate import int_arg


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a batch system's stop) raises KeyboardInterrupt, so the table is written and the
    local cluster shut down as on Ctrl-C; the previous handler is restored afterwards."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


#: ``--workers``: an integer >= 1.
workers_arg = int_arg(1)


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers``, ``--out``, ``--no-progress`` (shared with ``hedgehog calibrate``)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="address of a running Dask scheduler (tcp://host:8786); default: a local cluster")
    where.add_argument("--workers", metavar="N", type=workers_arg, default=None,
                       help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: the file's 'out', "
                                                             "else <file stem>_out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from hedgehog.sweeps.api import check_failures, sweep

    with sigterm_as_interrupt():
        df = sweep(args.sweep, out=args.out, scheduler=args.scheduler, workers=args.workers,
                   progress=not args.no_progress, echo=print)
    check_failures(df)
    return 0


def register(sub: Any) -> None:
    """Add the ``sweep`` subcommand to the ``hedgehog`` subparsers ``sub``."""
    p = sub.add_parser("sweep", help="run a parameter sweep of die compactions on Dask",
                       description="Run every run of a sweep (a base config and axes over dotted config "
                                   "keys: a grid, a Latin hypercube, seeds) as Dask tasks; write a results "
                                   "table (Parquet and CSV), a figure and each run's folder. Runs an earlier "
                                   "invocation finished are skipped (docs/sweeps.md).")
    p.add_argument("sweep", metavar="SWEEP", help="sweep file (TOML, see docs/sweeps.md)")
    add_cluster_args(p)
    p.set_defaults(func=_cmd_sweep)
