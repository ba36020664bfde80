"""Figures of a run (matplotlib, Agg, PNG): the paper's Figs. 3-6, wall forces, compaction and Heckel curves.

:func:`plot_run` reads a run folder (``history.csv`` and the ``particles``, ``spikes`` and
``walls`` frames of :mod:`hedgehog.io.vtk`), finished or still running, and writes
``figures/*.png``; :func:`plot_snapshot` draws one state straight from a :class:`Simulation`.
No screen is needed: figures are :class:`matplotlib.figure.Figure` objects on the Agg
canvas, without pyplot. Each ``*_figure`` function returns its figure (for a notebook or a
test); ``plot_*`` saves it atomically.

Legibility: stage names are a legend of shaded spans (never text over text); snapshots
colour every particle by the mean plastic strain of its spikes on a scale fitted to the
particles, without outlines from :data:`ZOOM_MIN` particles on, always include the densest
frame, and add a zoom with outlines and spikes where the particles are small.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from hedgehog.analysis import HECKEL_MIN_FRACTION, CompactionCurve, HeckelFit, heckel_fit, read_curve
from hedgehog.errors import ValidationError
from hedgehog.io.atomic import atomic_path
from hedgehog.io.history import read_history
from hedgehog.io.vtk import frame_step
from hedgehog.io.vtu import VTUError, read_pvd, read_vtu

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from hedgehog.simulation import Simulation

CMAP = "viridis"
#: From this many particles on, snapshots draw no outlines (they would hide the colours) and get a zoom.
ZOOM_MIN = 100
#: Above this many spikes a panel draws no spikes (they would be sub-pixel).
MAX_SPIKES_DRAWN = 5_000
#: Light fills of the stage spans, in stage order.
STAGE_COLOURS = ("#dbe9f6", "#fde2c8", "#e0f0d8", "#eadcf0", "#f7e1e1", "#f0ecd0")


def _save(fig: Figure, path: Path) -> Path:
    with atomic_path(path, fsync=False) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return path


# -- one state ------------------------------------------------------------------------------
@attrs.frozen(eq=False)
class Snapshot:
    """What a snapshot panel draws of one state: particle polygons and values, spikes, walls, labels."""

    polygons: list[np.ndarray]       #: per particle, its tips (k, 2) counter-clockwise (m)
    value: np.ndarray                #: (N,) mean plastic strain of each particle's spikes
    centers: np.ndarray              #: (N, 2) (m)
    walls: np.ndarray                #: (W, 2, 2) wall segments (m)
    spikes: np.ndarray | None = None  #: (S, 2, 2) centre-to-tip segments (m), when read
    time: float = math.nan           #: s
    step: int = -1
    stage: str = ""
    density: float = math.nan        #: relative density

    @property
    def radius(self) -> float:
        """Median distance (m) of a tip from its centre."""
        if not self.polygons:
            return 1.0
        r = [np.median(np.hypot(*(poly - c).T)) for poly, c in zip(self.polygons, self.centers, strict=True)]
        return float(np.median(r))


def snapshot_of_sim(sim: Simulation, *, spikes: bool = True) -> Snapshot:
    """The :class:`Snapshot` of the current state of ``sim``."""
    from hedgehog import measures

    s = sim.state
    tips = s.tips
    polygons = [tips[s.first[p]:s.first[p + 1]] for p in range(s.n_particles)]
    value = np.bincount(s.owner, weights=s.plastic_strain, minlength=s.n_particles) / np.maximum(
        np.diff(s.first), 1)
    b = sim.boundary
    return Snapshot(polygons=polygons, value=value, centers=s.center.copy(),
                    walls=np.stack([b.p0, b.p1], axis=1),
                    spikes=np.stack([s.center[s.owner], tips], axis=1) if spikes else None,
                    time=sim.time, step=sim.timestep, stage=measures.stage(sim),
                    density=measures.relative_density(sim))


def _field(grid: Any, name: str, default: Any) -> Any:
    v = grid.field_data.get(name)
    if v is None or len(v) == 0:
        return default
    return v[0]


def read_snapshot(paths: dict[str, Path], *, spikes: bool = True) -> Snapshot:
    """The :class:`Snapshot` of one frame, from its ``particles`` (and ``walls``, ``spikes``) files."""
    g = read_vtu(paths["particles"], arrays=["particle_id", "plastic_strain_mean", "TimeValue", "step",
                                             "stage", "relative_density"])
    pid = np.asarray(g.cell_data["particle_id"])
    pts = np.asarray(g.points)[:, :2]
    tips = np.asarray(g.connectivity)[1::3]
    cut = np.flatnonzero(np.diff(pid)) + 1
    polygons = [pts[t] for t in np.split(tips, cut)] if len(pid) else []
    starts = np.concatenate([[0], cut]).astype(np.int64) if len(pid) else np.zeros(0, dtype=np.int64)
    n = len(starts)
    value = np.asarray(g.cell_data["plastic_strain_mean"])[starts]
    walls = np.zeros((0, 2, 2))
    if "walls" in paths and paths["walls"].exists():
        w = read_vtu(paths["walls"], arrays=())
        walls = np.asarray(w.points)[:, :2].reshape(-1, 2, 2)
    segs = None
    if spikes and "spikes" in paths and paths["spikes"].exists():
        sp = read_vtu(paths["spikes"], arrays=())
        conn = np.asarray(sp.connectivity).reshape(-1, 2)
        segs = np.asarray(sp.points)[:, :2][conn]
    return Snapshot(polygons=polygons, value=value, centers=pts[:n], walls=walls, spikes=segs,
                    time=float(_field(g, "TimeValue", math.nan)), step=int(_field(g, "step", -1)),
                    stage=str(_field(g, "stage", "")), density=float(_field(g, "relative_density", math.nan)))


def draw_snapshot(snap: Snapshot, ax: Axes, *, vmin: float = 0.0, vmax: float | None = None,
                  outlines: bool | None = None, spikes: bool | None = None, cmap: str = CMAP,
                  limits: tuple[float, float, float, float] | None = None) -> PolyCollection:
    """Draw ``snap`` on ``ax``: particles filled by their mean plastic strain, walls grey; returns the fill.

    ``vmax`` defaults to the largest particle value; ``outlines`` (default: below
    :data:`ZOOM_MIN` particles) draws thin particle outlines; ``spikes`` (default: up to
    :data:`MAX_SPIKES_DRAWN`) thin dark spike lines; ``limits`` ``(x0, x1, y0, y1)`` (m)
    default to the walls' and particles' extent.
    """
    n = len(snap.polygons)
    if vmax is None:
        vmax = max(float(np.max(snap.value)) if n else 0.0, 1e-12)
    if outlines is None:
        outlines = n < ZOOM_MIN
    pc = PolyCollection(snap.polygons, array=snap.value, cmap=cmap,
                        edgecolors="0.2" if outlines else "face", linewidths=0.3 if outlines else 0.0)
    pc.set_clim(vmin, vmax)
    ax.add_collection(pc)
    if spikes is None:
        spikes = snap.spikes is not None and len(snap.spikes) <= MAX_SPIKES_DRAWN
    if spikes and snap.spikes is not None:
        ax.add_collection(LineCollection(snap.spikes, colors="0.1", linewidths=0.3, alpha=0.6))  # type: ignore[arg-type]
    if len(snap.walls):
        ax.add_collection(LineCollection(snap.walls, colors="0.45", linewidths=2.0))  # type: ignore[arg-type]
    if limits is None:
        pts = np.concatenate([*snap.polygons, snap.walls.reshape(-1, 2)]) if n or len(snap.walls) \
            else np.zeros((1, 2))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.02 * float(max(hi - lo)) or 1.0
        limits = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    ax.set_xlim(limits[0], limits[1])
    ax.set_ylim(limits[2], limits[3])
    ax.set_aspect("equal")
    return pc


def plot_snapshot(sim: Simulation, ax: Axes, **kwargs: Any) -> PolyCollection:
    """Draw the current state of ``sim`` on ``ax`` (keyword arguments as :func:`draw_snapshot`)."""
    pc = draw_snapshot(snapshot_of_sim(sim), ax, **kwargs)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return pc


def _title(snap: Snapshot) -> str:
    head = f"t = {snap.time:.4g} s" if math.isfinite(snap.time) else f"step {snap.step}"
    if snap.stage:
        head += f", {snap.stage}"
    return head + (f"\nrelative density {snap.density:.3f}" if math.isfinite(snap.density) else "")


# -- the frames of a run folder --------------------------------------------------------------
@attrs.frozen
class FrameFiles:
    """The files of one frame of a run folder: its time (s), step and ``.vtu`` per series."""

    time: float
    step: int
    paths: dict[str, Path]


def run_frames(out_dir: str | os.PathLike[str]) -> list[FrameFiles]:
    """Every existing frame of a run folder, from ``particles.pvd``.

    Without a ``particles.pvd``, the ``frames/particles_*.vtu`` files by name, with NaN times.
    """
    out = Path(out_dir)
    pvd = out / "particles.pvd"
    listed = [(t, f) for t, f in read_pvd(pvd) if f.exists()] if pvd.exists() else \
        [(math.nan, f) for f in sorted((out / "frames").glob("particles_*.vtu"))]
    frames = []
    for t, f in listed:
        step = frame_step(f.name)
        if step is None:
            continue
        paths = {name: f.with_name(f"{name}_{step:08d}.vtu") for name in ("particles", "spikes", "walls")}
        frames.append(FrameFiles(time=t, step=step, paths=paths))
    return frames


def _densities(frames: list[FrameFiles]) -> np.ndarray:
    out = np.full(len(frames), np.nan)
    for k, f in enumerate(frames):
        try:
            g = read_vtu(f.paths["particles"], arrays=["relative_density"], geometry=False)
        except (OSError, VTUError):
            continue
        out[k] = float(_field(g, "relative_density", math.nan))
    return out


def pick_frames(densities: np.ndarray, n: int) -> list[int]:
    """Indices of up to ``n`` frames evenly spaced over the run, the densest always among them."""
    m = len(densities)
    if m == 0:
        return []
    pick = set(np.linspace(0, m - 1, min(n, m)).round().astype(int).tolist())
    if np.isfinite(densities).any():
        dense = int(np.nanargmax(densities))
        if dense not in pick:
            inner = [p for p in pick if p not in (0, m - 1)] or sorted(pick)
            pick.discard(min(inner, key=lambda p: abs(p - dense)))
            pick.add(dense)
    return sorted(pick)


def _zoom_window(snap: Snapshot) -> tuple[float, float, float, float]:
    """A square of 10 particle radii, filled with particles, around the most strained particle it can hold."""
    h = 5.0 * snap.radius
    if not len(snap.value):
        return (-h, h, -h, h)
    lo, hi = snap.centers.min(axis=0) + h, snap.centers.max(axis=0) - h
    inside = np.all((snap.centers >= lo) & (snap.centers <= hi), axis=1)
    value = np.where(inside, snap.value, -np.inf) if inside.any() else snap.value
    c = snap.centers[int(np.argmax(value))]
    return (c[0] - h, c[0] + h, c[1] - h, c[1] + h)


def snapshots_figure(frames: list[FrameFiles], n: int = 6) -> Figure:
    """Up to ``n`` frames on one plastic-strain scale fitted to the particles (the paper's Figs. 3-4).

    The densest frame is always drawn; with :data:`ZOOM_MIN` particles or more a zoom of it,
    with outlines and spikes, is added at the right, its square framed in the densest panel.
    """
    dens = _densities(frames)
    pick = pick_frames(dens, n)
    dense = int(np.nanargmax(dens)) if np.isfinite(dens).any() else pick[-1]
    first = read_snapshot(frames[pick[0]].paths, spikes=False)
    small = len(first.polygons) < ZOOM_MIN
    snaps = {k: read_snapshot(frames[k].paths, spikes=small or k == dense) for k in pick}
    vmax = max([1e-12, *(float(np.max(s.value)) for s in snaps.values() if len(s.value))])
    allpts = np.concatenate([np.concatenate([*s.polygons, s.walls.reshape(-1, 2)]) for s in snaps.values()])
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    pad = 0.02 * float(max(hi - lo)) or 1.0
    limits = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    span = hi - lo
    aspect = float(np.clip(span[1] / span[0], 0.4, 3.0)) if span[0] > 0 else 1.0
    zoom = not small
    cols = min(3 if aspect < 1.5 else 6, len(pick))
    rows = math.ceil(len(pick) / cols)
    w = 3.2 if small else 4.2
    fig = Figure(figsize=(w * (cols + zoom) + 1.0, w * aspect * rows + 0.6), dpi=150, layout="constrained")
    grid = fig.add_gridspec(rows, cols + zoom)
    pc = None
    for j, k in enumerate(pick):
        ax = fig.add_subplot(grid[j // cols, j % cols])
        snap = snaps[k]
        pc = draw_snapshot(snap, ax, vmax=vmax, spikes=small, limits=limits)
        ax.set_title(_title(snap), fontsize=9)
        ax.tick_params(labelsize=7)
        if k == dense and zoom:
            window = _zoom_window(snap)
            zax = fig.add_subplot(grid[:, cols])
            draw_snapshot(snap, zax, vmax=vmax, outlines=True, spikes=True, limits=window)
            zax.set_title(f"zoom of t = {snap.time:.4g} s (densest): the framed square", fontsize=9)
            zax.tick_params(labelsize=7)
            ax.add_patch(Rectangle((window[0], window[2]), window[1] - window[0], window[3] - window[2],
                                   fill=False, edgecolor="black", linewidth=1.2, zorder=5))
    if pc is not None:
        fig.colorbar(pc, ax=fig.axes, label="mean plastic strain of a particle's spikes", shrink=0.8)
    fig.suptitle("Particles coloured by plastic strain (x, y in m)", fontsize=10)
    return fig


def plot_snapshots(frames: list[FrameFiles], path: Path, n: int = 6) -> Path:
    """:func:`snapshots_figure` saved to ``path``."""
    return _save(snapshots_figure(frames, n), path)


# -- history figures ---------------------------------------------------------------------
def _stage_runs(hist: dict[str, np.ndarray]) -> list[tuple[str, int, int]]:
    """``(stage, first line, line after the last)`` of every run of equal stage names."""
    stage = hist.get("stage")
    if stage is None or not len(stage):
        return []
    change = np.flatnonzero(stage[1:] != stage[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.append(change, len(stage))
    return [(str(stage[a]), int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _stage_spans(ax: Axes, hist: dict[str, np.ndarray]) -> list[Patch]:
    """Shade every stage over time; returns one legend handle per stage name (labels never overlap)."""
    runs = [r for r in _stage_runs(hist) if r[0]]
    t = hist["time"]
    colours: dict[str, str] = {}
    for name, a, b in runs:
        colour = colours.setdefault(name, STAGE_COLOURS[len(colours) % len(STAGE_COLOURS)])
        ax.axvspan(t[max(a - 1, 0)], t[b - 1], color=colour, linewidth=0, zorder=0)
    return [Patch(facecolor=c, label=f"stage: {name}") for name, c in colours.items()]


def _has(hist: dict[str, np.ndarray], *names: str) -> bool:
    return all(n in hist and np.isfinite(hist[n]).any() for n in names)


def _legend(ax: Axes, extra: Sequence[Patch] = ()) -> None:
    handles = [*ax.get_legend_handles_labels()[0], *extra]
    if handles:
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0)


DIE = ("bottom", "right", "top", "left")
#: Compressive (normal) force on each die wall: its sign and component.
_NORMAL = {"bottom": (-1.0, "y"), "top": (1.0, "y"), "left": (-1.0, "x"), "right": (1.0, "x")}


def forces_figure(hist: dict[str, np.ndarray]) -> Figure:
    """The wall forces and their balance against time (the paper's Fig. 5, with all four walls).

    Top: the compressive normal force on each die wall (``-F_bottom_y``, ``F_top_y``,
    ``-F_left_x``, ``F_right_x``). Bottom: the net force of the walls in each direction,
    ``F_top_y + F_bottom_y`` and ``F_right_x + F_left_x``: zero in a quasi-static compact
    with frictionless walls (docs/model.md §5); otherwise the drag carries the difference.
    Without a die, the magnitude of the force on every wall.
    """
    t = hist["time"]
    die = _has(hist, *(f"F_{w}_{_NORMAL[w][1]}" for w in DIE))
    fig = Figure(figsize=(7.6, 5.6 if die else 4.0), dpi=120, layout="constrained")
    if die:
        ax, bx = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    else:
        ax, bx = fig.add_subplot(), None
    spans = _stage_spans(ax, hist)
    if die:
        for w, style in zip(DIE, ("-", "-", "--", "-"), strict=True):
            sign, comp = _NORMAL[w]
            ax.plot(t, sign * hist[f"F_{w}_{comp}"], style, linewidth=1.2,
                    label=f"{w}{' (punch)' if w == 'top' else ''}: {'-' if sign < 0 else ''}F_{comp}")
        ax.set_ylabel("compressive force on wall (N/m)")
        assert bx is not None
        _stage_spans(bx, hist)
        bx.axhline(0.0, color="0.5", linewidth=0.6)
        bx.plot(t, hist["F_top_y"] + hist["F_bottom_y"], label="vertical: F_top_y + F_bottom_y")
        bx.plot(t, hist["F_right_x"] + hist["F_left_x"], label="horizontal: F_right_x + F_left_x")
        bx.set_ylabel("net wall force (N/m)")
        bx.set_xlabel("time (s)")
        _legend(bx)
    else:
        names = sorted({c[2:-2] for c in hist if c.startswith("F_") and c[-2:] in ("_x", "_y")})
        for name in names:
            ax.plot(t, np.hypot(hist[f"F_{name}_x"], hist[f"F_{name}_y"]), label=f"{name}, |F|")
        ax.set_ylabel("force on wall (N/m)")
        ax.set_xlabel("time (s)")
    _legend(ax, spans)
    ax.set_title("Wall forces and their balance" if die else "Wall forces", fontsize=10)
    return fig


def plot_forces(hist: dict[str, np.ndarray], path: Path) -> Path:
    """:func:`forces_figure` saved to ``path``."""
    return _save(forces_figure(hist), path)


def area_figure(hist: dict[str, np.ndarray]) -> Figure:
    """Total particle area over its initial value against time (the paper's Fig. 6)."""
    fig = Figure(figsize=(7.0, 3.8), dpi=120, layout="constrained")
    ax = fig.add_subplot()
    spans = _stage_spans(ax, hist)
    ax.plot(hist["time"], hist["area_ratio"], color="C0", label="total area / initial")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("total particle area / initial area")
    ax.set_title("Particle area", fontsize=10)
    _legend(ax, spans)
    return fig


def plot_area(hist: dict[str, np.ndarray], path: Path) -> Path:
    """:func:`area_figure` saved to ``path``."""
    return _save(area_figure(hist), path)


def heckel_y(density: np.ndarray) -> np.ndarray:
    """``ln(1 / (1 - D))`` of relative densities ``D < 1``, the ordinate of the Heckel plot."""
    return -np.log1p(-np.asarray(density, dtype=float))


def compaction_figure(curve: CompactionCurve, min_fraction: float = HECKEL_MIN_FRACTION
                      ) -> tuple[Figure, HeckelFit]:
    """The compaction curve (axial stress against relative density, by stage) beside the Heckel plot.

    Heckel plot: ``ln(1/(1-D))`` against the axial stress on the loading branch
    (:meth:`hedgehog.analysis.CompactionCurve.loading_branch`), with the line of
    :func:`hedgehog.analysis.heckel_fit` above ``min_fraction`` of the peak stress (returned too).
    """
    fig = Figure(figsize=(10.0, 4.0), dpi=120, layout="constrained")
    ax, hx = fig.subplots(1, 2)
    rho, sig = curve.density, curve.axial_stress
    for k, (name, a, b) in enumerate(_stage_runs({"stage": curve.stage}) or [("", 0, len(rho))]):
        seg = slice(max(a - 1, 0), b)
        ax.plot(rho[seg], sig[seg], ".-", markersize=2, linewidth=0.8, color=f"C{k % 10}",
                label=f"stage: {name}" if name else None)
    ax.set_xlabel("relative density D (particle area / die area)")
    ax.set_ylabel("axial stress (Pa)")
    ax.set_title("Compaction curve", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left")
    d, s, _ = curve.loading_branch()
    fit = heckel_fit(d, s, min_fraction)
    fitted = s >= min_fraction * float(np.max(s)) if len(s) else np.zeros(0, dtype=bool)
    hx.plot(s[~fitted], heckel_y(d[~fitted]), ".", markersize=2, color="0.65",
            label=f"loading, below {min_fraction:.0%} of the peak stress")
    hx.plot(s[fitted], heckel_y(d[fitted]), ".", markersize=2, color="0.15", label="loading, fitted")
    if math.isfinite(fit.slope):
        x = np.linspace(min_fraction * float(np.max(s)), float(np.max(s)), 50)
        hx.plot(x, fit.slope * x + fit.intercept, "-", color="C3", linewidth=1.5,
                label=f"fit: k = {fit.slope:.3g} 1/Pa\n"
                      f"1/k = {fit.yield_pressure:.3g} Pa, R$^2$ = {fit.r2:.3f}")
    hx.set_xlabel("axial stress (Pa)")
    hx.set_ylabel("ln(1 / (1 - D))")
    hx.set_title("Heckel plot", fontsize=10)
    if hx.get_legend_handles_labels()[0]:
        hx.legend(fontsize=7, loc="lower right")
    return fig, fit


def plot_compaction(curve: CompactionCurve, path: Path) -> Path:
    """:func:`compaction_figure` saved to ``path``."""
    return _save(compaction_figure(curve)[0], path)


def plot_run(out_dir: str | os.PathLike[str], *, n_snapshots: int = 6,
             figures_dir: str | os.PathLike[str] | None = None) -> list[Path]:
    """Draw the figures of a run folder into ``<out_dir>/figures`` (or ``figures_dir``); returns them.

    ``forces.png``, ``area.png`` and ``compaction.png`` need at least one complete line of
    ``history.csv`` (the last two a die); ``snapshots.png`` at least one frame. What is
    missing is skipped, so this works on a run still in progress.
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
            try:
                made.append(plot_compaction(read_curve(out), fig_dir / "compaction.png"))
            except ValidationError:  # a history without the die's wall columns
                pass
    frames = run_frames(out)
    if frames:
        made.append(plot_snapshots(frames, fig_dir / "snapshots.png", n=n_snapshots))
    return made
