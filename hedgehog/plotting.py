"""Figures of a run (matplotlib, Agg, PNG): the paper's Figs. 3-6 and the compaction curve.

:func:`plot_run` reads a run folder (``history.csv`` and the ``frames.pvd``
frames), finished or still running, and writes ``figures/*.png``;
:func:`plot_snapshot` draws one state straight from a :class:`Simulation`.
No screen is needed: figures are drawn on :class:`matplotlib.figure.Figure`
objects with the Agg canvas, without pyplot.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import meshio
import numpy as np
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from hedgehog.io.atomic import atomic_path
from hedgehog.io.history import read_history
from hedgehog.io.vtk import CELL_SPIKE, CELL_WALL, frame_mesh, read_pvd

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from hedgehog.simulation import Simulation

MAX_SPIKES_DRAWN = 20_000
"""Above this many spikes a snapshot draws the polygons only (spike lines would be sub-pixel)."""

CMAP = "viridis"


def _save(fig: Figure, path: Path) -> Path:
    with atomic_path(path, fsync=False) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return path


def plot_mesh(mesh: meshio.Mesh, ax: Axes, *, vmin: float = 0.0, vmax: float | None = None,
              spikes: bool | None = None, cmap: str = CMAP) -> PolyCollection:
    """Draw a frame (a mesh in the layout of :mod:`hedgehog.io.vtk`) on ``ax``.

    Particles are filled by the mean plastic strain of their spikes, spikes
    (when ``spikes`` is true, default: at most ``MAX_SPIKES_DRAWN``) are coloured by
    their own plastic strain on the same scale, walls are black. Returns the
    polygon collection (for a colour bar).
    """
    pts = np.asarray(mesh.points)[:, :2]
    polys: list[np.ndarray] = []
    values: list[np.ndarray] = []
    seg_lines = np.zeros((0, 2), dtype=np.int64)
    kind = np.zeros(0, dtype=np.int64)
    line_eps = np.zeros(0)
    for k, block in enumerate(mesh.cells):
        eps = np.asarray(mesh.cell_data["plastic_strain"][k], dtype=float)
        if block.type == "polygon":
            polys.extend(pts[block.data])
            values.append(eps)
        elif block.type == "line":
            seg_lines = np.concatenate([seg_lines, block.data])
            kind = np.concatenate([kind, np.asarray(mesh.cell_data["cell_kind"][k])])
            line_eps = np.concatenate([line_eps, eps])
    vals = np.concatenate(values) if values else np.zeros(0)
    is_spike = kind == CELL_SPIKE
    if vmax is None:
        finite = np.concatenate([vals, line_eps[is_spike]])
        finite = finite[np.isfinite(finite)]
        vmax = max(float(finite.max()) if finite.size else 0.0, 1e-12)
    pc = PolyCollection(polys, array=vals, cmap=cmap, edgecolors="0.25", linewidths=0.3)
    pc.set_clim(vmin, vmax)
    ax.add_collection(pc)
    if spikes is None:
        spikes = int(is_spike.sum()) <= MAX_SPIKES_DRAWN
    if spikes and is_spike.any():
        lc = LineCollection(pts[seg_lines[is_spike]], array=line_eps[is_spike], cmap=cmap,
                            linewidths=0.6)
        lc.set_clim(vmin, vmax)
        ax.add_collection(lc)
    walls = kind == CELL_WALL
    if walls.any():
        ax.add_collection(LineCollection(pts[seg_lines[walls]], colors="k", linewidths=1.5))
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.03 * float(max(hi - lo))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return pc


def plot_snapshot(sim: Simulation, ax: Axes, **kwargs: Any) -> PolyCollection:
    """Draw the current state of ``sim`` on ``ax``, coloured by plastic strain (Figs. 3-4).

    Keyword arguments as :func:`plot_mesh`. Returns the polygon collection.
    """
    return plot_mesh(frame_mesh(sim), ax, **kwargs)


# -- history figures ---------------------------------------------------------------------
def _stage_marks(ax: Axes, hist: dict[str, np.ndarray]) -> None:
    stage = hist.get("stage")
    if stage is None or len(stage) < 2:
        return
    t = hist["time"]
    change = np.flatnonzero(stage[1:] != stage[:-1]) + 1
    for i in change:
        ax.axvline(t[i], color="0.6", linestyle=":", linewidth=0.8)
    starts = np.concatenate([[0], change])
    for i in starts:
        if stage[i]:
            ax.annotate(str(stage[i]), (t[i], 1.0), xycoords=("data", "axes fraction"),
                        xytext=(2, -10), textcoords="offset points", fontsize=7, color="0.4")


def _has(hist: dict[str, np.ndarray], *names: str) -> bool:
    return all(n in hist and np.isfinite(hist[n]).any() for n in names)


def plot_forces(hist: dict[str, np.ndarray], path: Path) -> Path:
    """Wall forces against time (the paper's Fig. 5): bottom vertical, left lateral, punch for reference.

    Compressive forces are drawn positive: ``-F_bottom_y``, ``-F_left_x``, ``F_top_y``.
    Without a die, the magnitude of the force on every wall.
    """
    fig = Figure(figsize=(6.4, 4.0), dpi=120, layout="constrained")
    ax = fig.add_subplot()
    t = hist["time"]
    if _has(hist, "F_bottom_y", "F_left_x"):
        ax.plot(t, -hist["F_bottom_y"], label="bottom wall, vertical ($-F_y$)")
        ax.plot(t, -hist["F_left_x"], label="left wall, lateral ($-F_x$)")
        if "F_top_y" in hist:
            ax.plot(t, hist["F_top_y"], "--", color="0.5", linewidth=1, label="punch, vertical ($F_y$)")
    else:
        for name in sorted({c[2:-2] for c in hist if c.startswith("F_") and c[-2:] in ("_x", "_y")}):
            ax.plot(t, np.hypot(hist[f"F_{name}_x"], hist[f"F_{name}_y"]), label=f"{name}, |F|")
    _stage_marks(ax, hist)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force on wall (N/m)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("Wall forces")
    return _save(fig, path)


def plot_area(hist: dict[str, np.ndarray], path: Path) -> Path:
    """Total particle area over its initial value against time (the paper's Fig. 6)."""
    fig = Figure(figsize=(6.4, 4.0), dpi=120, layout="constrained")
    ax = fig.add_subplot()
    ax.plot(hist["time"], hist["area_ratio"])
    _stage_marks(ax, hist)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("total particle area / initial area")
    ax.set_title("Particle area")
    return _save(fig, path)


def plot_compaction(hist: dict[str, np.ndarray], path: Path) -> Path:
    """Axial stress (punch force / die width, Pa) against relative density: the compaction curve."""
    fig = Figure(figsize=(6.4, 4.0), dpi=120, layout="constrained")
    ax = fig.add_subplot()
    rho, sig = hist["relative_density"], hist["axial_stress"]
    stage = hist.get("stage", np.full(len(rho), "", dtype=str))
    starts = np.concatenate([[0], np.flatnonzero(stage[1:] != stage[:-1]) + 1])
    ends = np.append(starts[1:], len(rho))
    colours: dict[str, Any] = {}
    for a, b in zip(starts, ends, strict=True):
        name = str(stage[a])
        first = name not in colours
        seg = slice(max(a - 1, 0), b)
        (line,) = ax.plot(rho[seg], sig[seg], ".-", markersize=2, color=colours.get(name),
                          label=(name or None) if first else None)
        colours.setdefault(name, line.get_color())
    ax.set_xlabel("relative density (particle area / die area)")
    ax.set_ylabel("axial stress (Pa)")
    if any(stage):
        ax.legend(fontsize=8)
    ax.set_title("Compaction curve")
    return _save(fig, path)


def run_frames(out_dir: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """``(time in s, path)`` of every existing frame of a run folder, from ``frames.pvd``.

    Without a ``frames.pvd``, the ``frames/frame_*.vtu`` files by name, with NaN times.
    """
    out = Path(out_dir)
    pvd = out / "frames.pvd"
    if pvd.exists():
        return [(t, f) for t, f in read_pvd(pvd) if f.exists()]
    return [(math.nan, f) for f in sorted((out / "frames").glob("frame_*.vtu"))]


def plot_snapshots(frames: list[tuple[float, Path]], path: Path, n: int = 6) -> Path:
    """Up to ``n`` frames, evenly spaced over the run, in a grid, on one plastic-strain scale (Figs. 3-4)."""
    pick = np.unique(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int))
    chosen = [(frames[i][0], meshio.read(frames[i][1])) for i in pick]
    vmax = 1e-12
    for _, mesh in chosen:
        for block in mesh.cell_data["plastic_strain"]:
            b = np.asarray(block, dtype=float)
            if np.isfinite(b).any():
                vmax = max(vmax, float(np.nanmax(b)))
    span = np.ptp(np.asarray(chosen[0][1].points)[:, :2], axis=0)
    aspect = float(np.clip(span[1] / span[0], 0.5, 3.0)) if span[0] > 0 else 1.0
    cols = min(3 if aspect < 1.3 else 6, len(chosen))
    rows = math.ceil(len(chosen) / cols)
    fig = Figure(figsize=(3.2 * cols + 0.8, 3.2 * aspect * rows + 0.4), dpi=120, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    pc = None
    for ax, (t, mesh) in zip(axes.ravel(), chosen, strict=False):
        pc = plot_mesh(mesh, ax, vmax=vmax)
        ax.set_title(f"t = {t:.4g} s" if math.isfinite(t) else "", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(chosen):]:
        ax.set_visible(False)
    if pc is not None:
        fig.colorbar(pc, ax=axes.ravel().tolist(), label="plastic strain $\\varepsilon_p$")
    return _save(fig, path)


def plot_run(out_dir: str | os.PathLike[str], *, n_snapshots: int = 6,
             figures_dir: str | os.PathLike[str] | None = None) -> list[Path]:
    """Draw the figures of a run folder into ``<out_dir>/figures`` (or ``figures_dir``); returns them.

    ``forces.png`` (Fig. 5), ``area.png`` (Fig. 6) and ``compaction.png`` need at
    least one complete line of ``history.csv``; ``snapshots.png`` (Figs. 3-4) at
    least one frame. What is missing is skipped, so this works on a run still in progress.
    """
    out = Path(out_dir)
    fig_dir = Path(figures_dir) if figures_dir is not None else out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    made: list[Path] = []
    hist = read_history(out / "history.csv")
    if hist and len(hist["time"]):
        made.append(plot_forces(hist, fig_dir / "forces.png"))
        made.append(plot_area(hist, fig_dir / "area.png"))
        if _has(hist, "relative_density", "axial_stress"):
            made.append(plot_compaction(hist, fig_dir / "compaction.png"))
    frames = run_frames(out)
    if frames:
        made.append(plot_snapshots(frames, fig_dir / "snapshots.png", n=n_snapshots))
    return made
