"""The ``hedgehog`` command: run, check and plot die compactions from a TOML config.

``hedgehog run CONFIG [--out DIR] [--steps N]``, ``hedgehog resume DIR [--steps N] [--previous]``,
``hedgehog check CONFIG``, ``hedgehog plot DIR``,
``hedgehog plugins``, ``hedgehog --version``. Errors hedgehog raises on purpose
(:class:`~hedgehog.errors.HedgehogError`) print one line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from hedgehog.errors import HedgehogError

EXIT_ERROR = 2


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
    run(cfg, args.out, progress=not args.no_progress, echo=print, max_steps=args.steps)
    return 0


def _cmd_resume(args: argparse.Namespace) -> int:
    from hedgehog.runner import resume

    resume(args.dir, steps=args.steps, previous=args.previous, progress=not args.no_progress, echo=print)
    return 0


def _steps(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {n}")
    return n


def _cmd_check(args: argparse.Namespace) -> int:
    from hedgehog import measures
    from hedgehog.config import load_config
    from hedgehog.regime import numbers
    from hedgehog.runner import build_simulation

    cfg = load_config(args.config)
    sim = build_simulation(cfg)
    d = numbers(sim, cfg.compact_velocity or 0.0)
    ip = cfg.integrator_params()
    print(f"{args.config}: valid")
    print(f"  {sim.n_particles} particles ({sim.state.n_spikes} spikes) in a die {cfg.die.width:g} x "
          f"{measures.punch_position(sim):.4g} m, relative density {measures.relative_density(sim):.4g}")
    print(f"  integrator {cfg.integrator.name}: " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float)
                                                              else f"{k} = {v}" for k, v in ip.items()))
    print(f"  broad phase {cfg.broad_phase.name}, constraint {cfg.constraint.name}")
    print(f"  kappa = {d['kappa']:.3g}, Lambda = {d['Lambda']:.3g} (docs/model.md §5)")
    print("  stages: " + ", ".join(f"{s.name} ({s.kind})" for s in cfg.die.stages))
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from hedgehog.errors import ValidationError
    from hedgehog.plotting import plot_run

    out = Path(args.dir)
    if not out.is_dir():
        raise ValidationError("DIR", f"{out} is not a directory (give a run's output folder)")
    made = plot_run(out)
    if not made:
        raise ValidationError("DIR", f"{out} has no history.csv lines and no frames to draw")
    for p in made:
        print(p)
    return 0


def _cmd_plugins(args: argparse.Namespace) -> int:
    from hedgehog.plugin_info import format_plugin_table

    print(format_plugin_table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hedgehog`` command."""
    parser = argparse.ArgumentParser(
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
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("resume", help="continue a run from its checkpoint",
                       description="Continue the run in DIR from DIR/checkpoint.npz (written every "
                                   "output.checkpoint_period steps, at stage ends and on Ctrl-C/SIGTERM): "
                                   "the state continues exactly, history.csv and the frames without a "
                                   "gap or a duplicate (docs/reliability.md).")
    p.add_argument("dir", metavar="DIR", help="output folder of `hedgehog run`")
    p.add_argument("--steps", metavar="N", type=_steps, default=None, help="run at most N more steps")
    p.add_argument("--previous", action="store_true",
                   help="resume from DIR/checkpoint.prev.npz (when checkpoint.npz is damaged)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_resume)

    p = sub.add_parser("check", help="validate a config without running it",
                       description="Validate a config (and place the particles) without running.")
    p.add_argument("config", metavar="CONFIG", help="TOML config file")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("plot", help="(re)draw the figures of a run folder",
                       description="Draw the figures of a finished or running output folder into "
                                   "DIR/figures.")
    p.add_argument("dir", metavar="DIR", help="output folder of `hedgehog run`")
    p.set_defaults(func=_cmd_plot)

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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(args.func(args))
    except HedgehogError as exc:
        message = " ".join(str(exc).split())
        print(f"hedgehog: error: {message}", file=sys.stderr)
        suggestion = getattr(exc, "suggestion", "")
        if suggestion:
            print(f"hedgehog: suggestion: {' '.join(suggestion.split())}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        signum = int(getattr(exc, "signum", 2))
        print("hedgehog: interrupted" + (" (a checkpoint was written; continue with `hedgehog resume "
                                         "DIR`)" if hasattr(exc, "signum") else ""), file=sys.stderr)
        return 128 + signum
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
