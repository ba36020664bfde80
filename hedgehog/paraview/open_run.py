"""Open a hedgehog run folder in ParaView with good defaults (a ``pvpython`` / ``paraview --script`` script).

    pvpython open_run.py DIR [--screenshot FILE.png] [--time T ...] [--size W H]
    HEDGEHOG_RUN_DIR=DIR paraview --script=open_run.py

(``hedgehog paraview DIR`` runs one of these.) It loads the four series of the run
(``particles.pvd``, ``centres.pvd``, ``spikes.pvd``, ``walls.pvd``, docs/output.md) as four
sources one can switch on and off, shows the particles coloured by the mean plastic strain
of their spikes on a scale fitted to the particles over all frames, the walls grey, the
spikes and centres loaded but hidden, a 2D view of the die, and an annotation with the time,
step, stage and relative density of the frame shown; it opens at the densest frame. With
``--screenshot`` it saves the view (at the densest frame, or at each ``--time``) as PNG
files and exits; without a screen, run it under ``xvfb-run``.

The script needs ParaView (5.10 or later) only, not hedgehog: ``pvpython`` has its own Python.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

#: The series a run folder holds, in the order they are loaded.
SERIES = ("particles", "centres", "spikes", "walls")
#: Shown when the run is opened; the others are loaded and hidden.
SHOWN = ("particles", "walls")
COLOUR_ARRAY = "plastic_strain_mean"
WALL_GREY = (0.45, 0.45, 0.45)
ANNOTATION = ("'t = %.4g s   step %d   %s   relative density %.3f' "
              "% (TimeValue[0], step[0], stage.GetValue(0), relative_density[0])")


def load(run_dir: Path) -> dict:
    """The ParaView readers of the run's series (those that exist), by series name."""
    from paraview import simple as pv

    sources = {}
    for name in SERIES:
        pvd = run_dir / f"{name}.pvd"
        if pvd.exists():
            sources[name] = pv.PVDReader(registrationName=name, FileName=str(pvd))
    if "particles" not in sources:
        raise SystemExit(f"open_run: {run_dir} has no particles.pvd (is it a hedgehog run folder?)")
    return sources


def densest_time(source: Any) -> float:
    """The time (s) of the frame with the largest relative density (field data), else the last one."""
    times = list(getattr(source, "TimestepValues", []) or [0.0])
    best, best_t = -1.0, times[-1]
    for t in times:
        source.UpdatePipeline(t)
        info = source.GetFieldDataInformation().GetArray("relative_density")
        value = info.GetRange()[0] if info is not None else float("nan")
        if value == value and value > best:
            best, best_t = value, t
    return best_t


def show(sources: dict, view: Any) -> dict:
    """Display every source in ``view`` with the defaults of the module docstring; returns the displays."""
    from paraview import simple as pv

    displays = {}
    for name, src in sources.items():
        d = pv.Show(src, view)
        displays[name] = d
        if name == "particles":
            pv.ColorBy(d, ("CELLS", COLOUR_ARRAY))
            d.RescaleTransferFunctionToDataRangeOverTime()
            lut = pv.GetColorTransferFunction(COLOUR_ARRAY)
            lut.ApplyPreset("Viridis (matplotlib)", True)
            lut.AutomaticRescaleRangeMode = "Never"
            bar = pv.GetScalarBar(lut, view)
            bar.Title = "mean plastic strain"
            bar.ComponentTitle = ""
            d.SetScalarBarVisibility(view, True)
        elif name == "walls":
            d.ColorArrayName = ["POINTS", ""]
            d.AmbientColor = d.DiffuseColor = list(WALL_GREY)
            d.LineWidth = 4.0
        elif name == "spikes":
            pv.ColorBy(d, ("CELLS", "plastic_strain"))
        if name not in SHOWN:
            pv.Hide(src, view)
    text = pv.PythonAnnotation(registrationName="time", Input=sources["particles"])
    text.ArrayAssociation = "Field Data"
    text.Expression = ANNOTATION
    td = pv.Show(text, view)
    td.WindowLocation = "Upper Center"
    td.FontSize = 14
    displays["time"] = td
    return displays


def frame_camera(view: Any, sources: dict) -> None:
    """A 2D view (parallel projection, looking down z) that fits the walls and particles."""
    from paraview import simple as pv

    view.InteractionMode = "2D"
    view.CameraParallelProjection = 1
    view.OrientationAxesVisibility = 0
    view.CameraPosition = [0.0, 0.0, 1.0]
    view.CameraFocalPoint = [0.0, 0.0, 0.0]
    view.CameraViewUp = [0.0, 1.0, 0.0]
    pv.ResetCamera(view)


def open_run(run_dir: str | os.PathLike[str], *, screenshot: str | None = None,
             times: list[float] | None = None, size: tuple[int, int] = (1400, 1000)) -> list[Path]:
    """Open ``run_dir`` (see the module docstring); with ``screenshot``, save PNGs and return their paths."""
    from paraview import simple as pv

    run = Path(run_dir).resolve()
    sources = load(run)
    view = pv.GetActiveViewOrCreate("RenderView")
    if screenshot:
        try:  # the palettes differ between ParaView versions; without this one the default is fine
            pv.LoadPalette("WhiteBackground")
        except (AttributeError, RuntimeError, ValueError):
            pass
    show(sources, view)
    scene = pv.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    dense = densest_time(sources["particles"])
    pv.Render(view)
    frame_camera(view, sources)
    scene.AnimationTime = dense
    pv.GetTimeKeeper().Time = dense
    pv.Render(view)
    if not screenshot:
        return []
    view.ViewSize = list(size)
    made = []
    chosen = times or [dense]
    out = Path(screenshot)
    for k, t in enumerate(chosen):
        scene.AnimationTime = t
        path = out if len(chosen) == 1 else out.with_name(f"{out.stem}_{k}{out.suffix}")
        pv.SaveScreenshot(str(path), view, ImageResolution=list(size))
        made.append(path)
    return made


def main(argv: list[str]) -> None:
    p = argparse.ArgumentParser(prog="open_run.py", description=__doc__.splitlines()[0])
    p.add_argument("dir", nargs="?", default=os.environ.get("HEDGEHOG_RUN_DIR"),
                   help="run folder (default: $HEDGEHOG_RUN_DIR)")
    p.add_argument("--screenshot", metavar="FILE.png", help="save the view and exit")
    p.add_argument("--time", type=float, nargs="+", metavar="T", help="times (s) of the screenshots")
    p.add_argument("--size", type=int, nargs=2, default=(1400, 1000), metavar=("W", "H"))
    args = p.parse_args(argv)
    if not args.dir:
        p.error("give the run folder (or set HEDGEHOG_RUN_DIR)")
    for path in open_run(args.dir, screenshot=args.screenshot, times=args.time, size=tuple(args.size)):
        print(path)


if __name__ == "__main__":  # pvpython passes the script's arguments; the GUI's --script passes none
    main(sys.argv[1:] if sys.argv and sys.argv[0].endswith(".py") else [])
