"""The ``hedgehog`` command: run, check and plot die compactions from a TOML config.

``hedgehog run CONFIG [--out DIR] [--steps N] [--overwrite] [--force] [--no-progress]``,
``hedgehog resume DIR [--steps N] [--previous] [--repair] [--force] [--no-progress]``,
``hedgehog check CONFIG [--place] [--force]``, ``hedgehog plot DIR``,
``hedgehog paraview DIR [--screenshot PNG]``, ``hedgehog sweep SWEEP``,
``hedgehog calibrate CALIBRATE``, ``hedgehog plugins``, ``hedgehog --version``. Every error
a user can cause (a :class:`~hedgehog.errors.HedgehogError`, a bad argument, a file system that refuses a
write, memory that runs out) prints one line ``hedgehog: error: ...`` to stderr, at most
one more ``hedgehog: suggestion: ...``, and exits with status 1; never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from hedgehog._validate import int_arg
from hedgehog.errors import HedgehogError

#: Exit status of every error a user can cause (docs/reliability.md).
EXIT_ERROR = 1
#: ``hedgehog check`` places the particles when that is estimated to take at most this long (s).
CHECK_PLACE_SECONDS = 20.0


class UsageError(HedgehogError):
    """A command line argparse refuses: an unknown option, a missing or malformed argument."""

    def __init__(self, message: str, prog: str) -> None:
        self.suggestion = f"see `{prog} --help`"
        super().__init__(message)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`UsageError` (one line, exit status 1), not SystemExit 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}", self.prog)


def _version() -> str:
    """``hedgehog-dem X (hedgehog-dem-plugins Y)``: the distributions behind the command."""
    from importlib.metadata import PackageNotFoundError, version

    import hedgehog

    try:
        plugins = f"hedgehog-dem-plugins {version('hedgehog-dem-plugins')}"
    except PackageNotFoundError:
        plugins = "hedgehog-dem-plugins not installed"
    return f"{hedgehog.DISTRIBUTION} {hedgehog.__version__} ({plugins})"


def _cmd_run(args: argparse.Namespace) -> int:
    from hedgehog.config import load_config
    from hedgehog.runner import run

    cfg = load_config(args.config)
    key = "--out" if args.out is not None else ("output.dir" if cfg.output.dir else None)
    run(cfg, args.out, progress=not args.no_progress, echo=print, max_steps=args.steps,
        overwrite=args.overwrite, force=args.force, out_key=key)
    return 0


def _cmd_resume(args: argparse.Namespace) -> int:
    from hedgehog.runner import resume

    resume(args.dir, steps=args.steps, previous=args.previous, repair=args.repair,
           progress=not args.no_progress, echo=print, force=args.force)
    return 0


_steps = int_arg(0)


def _cmd_check(args: argparse.Namespace) -> int:
    """Validate, estimate, and place the particles when that is quick (or with ``--place``)."""
    from hedgehog import measures
    from hedgehog.config import load_config
    from hedgehog.regime import numbers
    from hedgehog.runner import build_simulation, check_memory

    cfg = load_config(args.config)
    est = check_memory(cfg, force=args.force)
    ip = cfg.integrator_params()
    place = args.place or est.build_seconds <= CHECK_PLACE_SECONDS
    sim = build_simulation(cfg, force=args.force) if place else None
    print(f"{args.config}: valid" + ("" if place else " (particles not placed)"))
    if sim is not None:
        d = numbers(sim, cfg.compact_velocity or 0.0)
        print(f"  {sim.n_particles} particles ({sim.state.n_spikes} spikes) in a die {cfg.die.width:g} x "
              f"{measures.punch_position(sim):.4g} m, relative density {measures.relative_density(sim):.4g}")
    else:
        print(f"  {est.n_particles} particles ({est.n_spikes} spikes) in a die {cfg.die.width:g} m wide; "
              f"placing them takes about {est.build_seconds:.3g} s: not tried (`hedgehog check --place` "
              "places them)")
    print(f"  integrator {cfg.integrator.name}: " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float)
                                                              else f"{k} = {v}" for k, v in ip.items()))
    print(f"  broad phase {cfg.broad_phase.name}, constraint {cfg.constraint.name}")
    if sim is not None:
        print(f"  kappa = {d['kappa']:.3g}, Lambda = {d['Lambda']:.3g} (docs/model.md §5)")
    print("  stages: " + ", ".join(f"{s.name} ({s.kind})" for s in cfg.die.stages))
    print(f"  estimate: {est.format()}")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from hedgehog.errors import ValidationError
    from hedgehog.plotting import plot_run

    out = Path(args.dir)
    if not out.is_dir():
        raise ValidationError("DIR", f"{out} is not a directory (give a run's output folder)")
    try:
        made = plot_run(out)
    except (SyntaxError, ValueError, KeyError, IndexError) as exc:  # ET.ParseError is a SyntaxError
        raise ValidationError("DIR", f"{out}: its files cannot be drawn ({type(exc).__name__}: {exc})",
                              suggestion=f"`hedgehog resume {out}` says what is damaged; `--repair` "
                                         "repairs it") from None
    if not made:
        raise ValidationError("DIR", f"{out} has no history.csv lines and no frames to draw")
    for p in made:
        print(p)
    return 0


def _cmd_paraview(args: argparse.Namespace) -> int:
    from hedgehog.paraview import launch

    return launch(args.dir, dry_run=args.dry_run, screenshot=args.screenshot, times=args.time,
                    size=args.size, pvpython=args.pvpython, paraview=args.paraview)


def _cmd_plugins(args: argparse.Namespace) -> int:
    from hedgehog.plugin_info import format_plugin_table

    print(format_plugin_table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hedgehog`` command."""
    parser = _Parser(
        prog="hedgehog",
        description="Discrete-element simulation of powder compaction with deformable 'hedgehog' "
                    "particles (stars of elasto-plastic spikes).")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run a die compaction from a TOML config",
                       description="Run a die compaction: progress bar, output folder (VTK frames, "
                                   "history.csv, figures, run.json) and a summary with the quasi-static "
                                   "diagnostics.")
    p.add_argument("config", metavar="CONFIG", help="TOML config file (see docs/config.md)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: output.dir, else <config stem>_out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--steps", metavar="N", type=_steps, default=None,
                   help="stop after N steps (a checkpoint is written; continue with `hedgehog resume`)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the outputs of an earlier run in the folder (they are moved aside and "
                        "deleted first); without it such a folder is refused")
    p.add_argument("--force", action="store_true",
                   help="run even if the memory estimate exceeds the memory available")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("resume", help="continue a run from its checkpoint",
                       description="Continue the run in DIR from DIR/checkpoint.npz (written every "
                                   "output.checkpoint_period steps or output.checkpoint_interval "
                                   "seconds, at stage ends and on Ctrl-C/SIGTERM): "
                                   "the state continues exactly, history.csv and the frames without a "
                                   "gap or a duplicate (docs/reliability.md).")
    p.add_argument("dir", metavar="DIR", help="output folder of `hedgehog run`")
    p.add_argument("--steps", metavar="N", type=_steps, default=None, help="run at most N more steps")
    p.add_argument("--previous", action="store_true",
                   help="resume from DIR/checkpoint.prev.npz (when checkpoint.npz is damaged)")
    p.add_argument("--repair", action="store_true",
                   help="repair what resume found damaged (history.csv, .pvd files, frames/, run.json): keep "
                        "what is intact up to the checkpoint's step, set damaged files aside")
    p.add_argument("--force", action="store_true",
                   help="resume even if the memory estimate exceeds the memory available")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_resume)

    p = sub.add_parser("check", help="validate a config without running it",
                       description="Validate a config, estimate its memory and time, and place the "
                                   f"particles when that takes at most about {CHECK_PLACE_SECONDS:g} s.")
    p.add_argument("config", metavar="CONFIG", help="TOML config file")
    p.add_argument("--place", action="store_true", help="place the particles however long it takes")
    p.add_argument("--force", action="store_true",
                   help="check even if the memory estimate exceeds the memory available")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("plot", help="(re)draw the figures of a run folder",
                       description="Draw the figures of a finished or running output folder into "
                                   "DIR/figures.")
    p.add_argument("dir", metavar="DIR", help="output folder of `hedgehog run`")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("paraview", help="open a run folder in ParaView with good defaults",
                       description="Open the particles, centres, spikes and walls of a run in ParaView: "
                                   "particles coloured by mean plastic strain, walls grey, time, stage "
                                   "and density shown, at the densest frame. With --screenshot, pvpython "
                                   "saves PNGs instead (docs/output.md).")
    p.add_argument("dir", metavar="DIR", help="output folder of `hedgehog run`")
    p.add_argument("--screenshot", metavar="PNG", default=None,
                   help="save the view to PNG with pvpython and exit (several files with --time)")
    p.add_argument("--time", metavar="T", type=float, nargs="+", default=None,
                   help="simulated times (s) of the screenshots (default: the densest frame)")
    p.add_argument("--size", metavar=("W", "H"), type=int, nargs=2, default=None, help="screenshot pixels")
    p.add_argument("--pvpython", metavar="EXE", default=None, help="pvpython to use (default: on PATH)")
    p.add_argument("--paraview", metavar="EXE", default=None, help="paraview to use (default: on PATH)")
    p.add_argument("--dry-run", action="store_true", help="print the command instead of running it")
    p.set_defaults(func=_cmd_paraview)

    p = sub.add_parser("plugins", help="list the installed spike laws, integrators, broad phases, "
                                       "constraints, writers",
                       description="List every installed implementation with its distribution, version "
                                   "and parameters.")
    p.set_defaults(func=_cmd_plugins)

    from hedgehog.calibration.cli import register as register_calibrate
    from hedgehog.sweeps.cli import register as register_sweep

    register_sweep(sub)
    register_calibrate(sub)
    return parser


def _report(message: str, suggestion: str = "") -> int:
    """Print the error (and suggestion) as one line each on stderr; returns :data:`EXIT_ERROR`."""
    print(f"hedgehog: error: {' '.join(message.split())}", file=sys.stderr)
    if suggestion:
        print(f"hedgehog: suggestion: {' '.join(suggestion.split())}", file=sys.stderr)
    return EXIT_ERROR


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except HedgehogError as exc:
        return _report(str(exc), exc.suggestion)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_ERROR
    try:
        return int(args.func(args))
    except HedgehogError as exc:
        return _report(str(exc), exc.suggestion)
    except MemoryError:
        return _report("out of memory", "run fewer particles or spikes, or on a larger machine")
    except OSError as exc:
        if isinstance(exc, BrokenPipeError):  # output piped into e.g. `head`, which closed early
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        where = f"{exc.filename}: " if exc.filename else ""
        return _report(f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt as exc:
        signum = int(getattr(exc, "signum", 2))
        print("hedgehog: interrupted" + (" (a checkpoint was written; continue with `hedgehog resume "
                                         "DIR`)" if hasattr(exc, "signum") else ""), file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
