"""``hedgehog calibrate CALIBRATE.toml [--scheduler ADDRESS] [--workers N] [--out DIR] [--no-progress]``."""

from __future__ import annotations

import argparse
from typing import Any

from hedgehog.sweeps.cli import add_cluster_args, sigterm_as_interrupt


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from hedgehog.calibration.api import calibrate

    with sigterm_as_interrupt():
        calibrate(args.calibration, out=args.out, scheduler=args.scheduler, workers=args.workers,
                  progress=not args.no_progress, echo=print)
    return 0


def register(sub: Any) -> None:
    """Add the ``calibrate`` subcommand to the ``hedgehog`` subparsers ``sub``."""
    p = sub.add_parser("calibrate", help="fit law (or any config) parameters to target curves on Dask",
                       description="Fit config parameters to a target compaction curve (relative density "
                                   "against axial and lateral stress) with scipy.optimize.least_squares, "
                                   "every candidate run on every seed as Dask tasks; write calibration.json "
                                   "(fitted values, uncertainty from the spread over seeds), the fit "
                                   "history and a figure (docs/sweeps.md).")
    p.add_argument("calibration", metavar="CALIBRATE", help="calibration file (TOML, see docs/sweeps.md)")
    add_cluster_args(p)
    p.set_defaults(func=_cmd_calibrate)
