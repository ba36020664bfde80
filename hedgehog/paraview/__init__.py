"""Open a run folder in ParaView with good defaults: ``hedgehog paraview DIR``.

The work is done by the ``pvpython`` script :data:`SCRIPT` (``hedgehog/paraview/open_run.py``,
which needs only ParaView): the GUI runs it at start-up (``paraview --script``), ``pvpython``
runs it to save screenshots. This module finds the executables and builds the command.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from hedgehog.errors import HedgehogError, ValidationError

#: The ParaView script that opens a run (runs under pvpython or the GUI's Python).
SCRIPT = Path(__file__).with_name("open_run.py")


class ParaViewNotFound(HedgehogError):
    """Neither the executable given nor one on ``PATH`` was found."""


def find(name: str, given: str | None = None) -> str:
    """The path of the ParaView executable ``name`` (``pvpython`` or ``paraview``), or ``given``."""
    exe = shutil.which(given or name)
    if exe is None:
        raise ParaViewNotFound(
            f"{given or name} not found: install ParaView 5.10 or later and put {name} on PATH (or give "
            f"--{name} PATH); meanwhile open DIR/particles.pvd and DIR/walls.pvd in ParaView by hand "
            f"(docs/output.md), or run {SCRIPT} there (View > Python Shell > Run Script, with "
            "HEDGEHOG_RUN_DIR=DIR set before ParaView starts)")
    return exe


def command(run_dir: str | os.PathLike[str], *, screenshot: str | None = None,
            times: Sequence[float] | None = None, size: tuple[int, int] | None = None,
            pvpython: str | None = None, paraview: str | None = None) -> tuple[list[str], dict[str, str]]:
    """The command (and its environment) that opens ``run_dir``: the GUI, or pvpython for ``screenshot``.

    pvpython runs under ``xvfb-run`` when there is no display and ``xvfb-run`` exists, on a 24-bit
    screen at least as large as the screenshot (ParaView's renderer needs both).
    """
    run = Path(run_dir).resolve()
    if not (run / "particles.pvd").is_file():
        raise ValidationError("DIR", f"{run} has no particles.pvd (give the output folder of `hedgehog run`)")
    env = dict(os.environ, HEDGEHOG_RUN_DIR=str(run))
    if screenshot is None:
        return [find("paraview", paraview), f"--script={SCRIPT}"], env
    cmd = [find("pvpython", pvpython), str(SCRIPT), str(run), "--screenshot", str(Path(screenshot).resolve())]
    if times:
        cmd += ["--time", *(repr(float(t)) for t in times)]
    if size:
        cmd += ["--size", str(int(size[0])), str(int(size[1]))]
    if not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY") and shutil.which("xvfb-run"):
        w, h = size or (1400, 1000)
        screen = f"-screen 0 {max(int(w), 1920)}x{max(int(h), 1200)}x24"
        cmd = [str(shutil.which("xvfb-run")), "-a", "-s", screen, *cmd]
    return cmd, env


def launch(run_dir: str | os.PathLike[str], *, dry_run: bool = False, **options: object) -> int:
    """Run :func:`command` (print it only with ``dry_run``); returns its exit status."""
    cmd, env = command(run_dir, **options)  # type: ignore[arg-type]
    if dry_run:
        print(" ".join(cmd))
        return 0
    return subprocess.run(cmd, env=env, check=False).returncode
