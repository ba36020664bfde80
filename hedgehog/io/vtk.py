"""ParaView output: one ``.vtu`` per frame through meshio, and a ``.pvd`` collection of all frames.

Layout of one frame (an UnstructuredGrid, see ``docs/output.md``):

Points (z = 0): the ``S`` spike tips in spike order, then the ``N`` particle
centres, then the two end points of each of the ``W`` walls.

Cells, in this order:

* one ``polygon`` cell per particle (its tips, counter-clockwise), grouped in
  one block per vertex count (ascending), particles in id order within a block;
* one ``line`` block holding first one line per spike (centre -> tip), in spike
  order, then one line per wall (``p0`` -> ``p1``).

Cell data (every array is defined on every cell; NaN or -1 where it does not apply):

==================  =======  ==========================================================
name                type     meaning
==================  =======  ==========================================================
``cell_kind``       int32    0 particle polygon, 1 spike, 2 wall
``particle_id``     int64    particle of the polygon or spike; -1 on walls
``spike_id``        int64    global spike index; -1 on polygons and walls
``wall_id``         int64    wall index; -1 on polygons and spikes
``plastic_strain``  float64  spike: eps_p; polygon: mean eps_p of its spikes; wall: NaN
``area_ratio``      float64  polygon: area / initial area; NaN elsewhere
``spike_force``     float64  spike: force of the last step (N/m); NaN elsewhere
``spike_length``    float64  spike: current length l_i (m); NaN elsewhere
``wall_force_x``    float64  wall: x force the particles exert on it (N/m); NaN elsewhere
``wall_force_y``    float64  wall: y force (N/m); NaN elsewhere
==================  =======  ==========================================================

The frame's simulated time is in the ``.pvd`` (meshio's VTU writer stores no
field data); the step number is in the file name.

Every ``.vtu`` and every version of the ``.pvd`` is written to a temporary file
and renamed over the target (:mod:`hedgehog.io.atomic`), so a kill never leaves
a truncated file and the ``.pvd`` lists only complete frames.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from hedgehog.errors import ValidationError
from hedgehog.io.atomic import atomic_path, atomic_write_text

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

CELL_POLYGON, CELL_SPIKE, CELL_WALL = 0, 1, 2
COMPRESSIONS = (None, "zlib", "lzma")
_FRAME_NAME = re.compile(r"frame_(\d+)\.vtu$")


def frame_step(name: str) -> int | None:
    """The step number of a frame file name (``frame_00000100.vtu`` -> 100); None for another name."""
    m = _FRAME_NAME.search(name)
    return int(m.group(1)) if m else None


def frame_mesh(sim: Simulation) -> meshio.Mesh:
    """The frame of the current state as a meshio mesh (layout in the module docstring)."""
    s = sim.state
    n, n_s, n_w = s.n_particles, s.n_spikes, len(sim.walls)
    w = sim.walls
    pts2 = np.concatenate([s.tips, s.center, np.stack([w.p0, w.p1], axis=1).reshape(-1, 2)])
    points = np.zeros((len(pts2), 3))
    points[:, :2] = pts2

    counts = np.diff(s.first)
    eps_p = s.plastic_strain
    mean_eps = np.bincount(s.owner, weights=eps_p, minlength=n) / np.maximum(counts, 1)
    ratio = sim.area / sim.initial_area

    cells: list[meshio.CellBlock] = []
    kind: list[np.ndarray] = []
    pid: list[np.ndarray] = []
    sid: list[np.ndarray] = []
    wid: list[np.ndarray] = []
    strain: list[np.ndarray] = []
    area: list[np.ndarray] = []
    sforce: list[np.ndarray] = []
    slen: list[np.ndarray] = []
    wfx: list[np.ndarray] = []
    wfy: list[np.ndarray] = []

    for k in np.unique(counts):
        members = np.flatnonzero(counts == k)
        conn = s.first[members][:, None] + np.arange(k)[None, :]
        m = len(members)
        cells.append(meshio.CellBlock("polygon", conn.astype(np.int64)))
        kind.append(np.full(m, CELL_POLYGON, dtype=np.int32))
        pid.append(members.astype(np.int64))
        sid.append(np.full(m, -1, dtype=np.int64))
        wid.append(np.full(m, -1, dtype=np.int64))
        strain.append(mean_eps[members])
        area.append(ratio[members])
        for lst in (sforce, slen, wfx, wfy):
            lst.append(np.full(m, np.nan))

    spike_lines = np.stack([n_s + s.owner, np.arange(n_s)], axis=1)
    wall_lines = n_s + n + np.arange(2 * n_w).reshape(n_w, 2)
    cells.append(meshio.CellBlock("line", np.concatenate([spike_lines, wall_lines]).astype(np.int64)))
    nan_w = np.full(n_w, np.nan)
    kind.append(np.concatenate([np.full(n_s, CELL_SPIKE), np.full(n_w, CELL_WALL)]).astype(np.int32))
    pid.append(np.concatenate([s.owner, np.full(n_w, -1)]).astype(np.int64))
    sid.append(np.concatenate([np.arange(n_s), np.full(n_w, -1)]).astype(np.int64))
    wid.append(np.concatenate([np.full(n_s, -1), np.arange(n_w)]).astype(np.int64))
    strain.append(np.concatenate([eps_p, nan_w]))
    area.append(np.full(n_s + n_w, np.nan))
    sforce.append(np.concatenate([s.force, nan_w]))
    slen.append(np.concatenate([s.length, nan_w]))
    nan_s = np.full(n_s, np.nan)
    wfx.append(np.concatenate([nan_s, w.force[:, 0]]))
    wfy.append(np.concatenate([nan_s, w.force[:, 1]]))

    cell_data = {"cell_kind": kind, "particle_id": pid, "spike_id": sid, "wall_id": wid,
                 "plastic_strain": strain, "area_ratio": area, "spike_force": sforce,
                 "spike_length": slen, "wall_force_x": wfx, "wall_force_y": wfy}
    return meshio.Mesh(points, cells, cell_data=cell_data)


def write_frame(path: str | os.PathLike[str], sim: Simulation, *, compression: str | None = None,
                fsync: bool = True) -> Path:
    """Write the current state to the ``.vtu`` file ``path`` atomically; returns the path."""
    mesh = frame_mesh(sim)
    with atomic_path(path, fsync=fsync) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=compression)
    return Path(path)


def pvd_text(entries: list[tuple[float, str]]) -> str:
    """A ParaView collection listing ``(time in s, file relative to the .pvd)`` entries."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def read_pvd(path: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """The ``(time in s, absolute file path)`` entries of a ``.pvd`` collection, in file order."""
    p = Path(path)
    root = ET.parse(p).getroot()
    return [(float(d.get("timestep", "nan")), p.parent / str(d.get("file")))
            for d in root.iter("DataSet")]


class VTKWriter:
    """Callback writing a ParaView frame every ``period`` steps into ``out_dir``.

    Frames go to ``<out_dir>/frames/frame_<step:08d>.vtu``; ``<out_dir>/frames.pvd``
    lists every frame with its simulated time (s) and is rewritten atomically
    after each frame. With ``append=True`` (a restart) the frames already listed
    in an existing ``frames.pvd`` are kept, except those at or after the time of
    the next frame written; otherwise the collection starts empty.
    ``compression`` is ``None`` (default: raw binary, about 0.1 s per frame of 10^4 particles of
    16 spikes, 31 MB), ``"zlib"`` (4x smaller files, 5x slower: meshio compresses at zlib's
    default level) or ``"lzma"``. See ``docs/performance.md``.
    """

    def __init__(self, out_dir: str | os.PathLike[str], period: int, *,
                 compression: str | None = None, append: bool = False, fsync: bool = True) -> None:
        if not isinstance(period, int | np.integer) or isinstance(period, bool) or period < 1:
            raise ValidationError("output.vtk.period", f"must be an integer >= 1, got {period!r}")
        if compression not in COMPRESSIONS:
            raise ValidationError("output.vtk.compression",
                                  f"must be one of {COMPRESSIONS}, got {compression!r}")
        self.period = int(period)
        self.out_dir = Path(out_dir)
        self.frames_dir = self.out_dir / "frames"
        self.pvd_path = self.out_dir / "frames.pvd"
        self.compression = compression
        self.fsync = fsync
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self._remove_stale_temporaries()
        self.entries: list[tuple[float, str]] = []
        if append and self.pvd_path.exists():
            for t, f in read_pvd(self.pvd_path):
                if f.exists():
                    self.entries.append((t, f.relative_to(self.out_dir).as_posix()))

    def _remove_stale_temporaries(self) -> None:
        """Delete temporary files a killed writer left (``.frame_*.vtu.*.tmp``, ``.frames.pvd.*.tmp``)."""
        stale = [*self.frames_dir.glob(".frame_*.vtu.*.tmp"), *self.out_dir.glob(".frames.pvd.*.tmp")]
        for f in stale:
            f.unlink(missing_ok=True)

    def frame_path(self, timestep: int) -> Path:
        return self.frames_dir / f"frame_{int(timestep):08d}.vtu"

    def __call__(self, sim: Simulation) -> None:
        self.write(sim)

    def write(self, sim: Simulation) -> Path:
        """Write the current state as a frame and update ``frames.pvd``; returns the frame's path."""
        path = write_frame(self.frame_path(sim.timestep), sim, compression=self.compression,
                           fsync=self.fsync)
        rel = path.relative_to(self.out_dir).as_posix()
        t = float(sim.time)
        self.entries = [(te, f) for te, f in self.entries if te < t and f != rel]
        self.entries.append((t, rel))
        atomic_write_text(self.pvd_path, pvd_text(self.entries), fsync=self.fsync)
        return path

    def keep_only(self, keep: Callable[[int], bool]) -> None:
        """Drop the frames whose step ``keep`` rejects: from ``frames.pvd`` and from ``frames/``.

        ``frames.pvd`` is rewritten first (atomically), so it never lists a deleted frame;
        ``keep_only(lambda step: False)`` empties the folder of an earlier run's frames.
        """
        self.entries = [(t, f) for t, f in self.entries
                        if (step := frame_step(f)) is None or keep(step)]
        atomic_write_text(self.pvd_path, pvd_text(self.entries), fsync=self.fsync)
        listed = {f for _, f in self.entries}
        for f in self.frames_dir.glob("frame_*.vtu"):
            step = frame_step(f.name)
            if step is not None and not keep(step) and f.relative_to(self.out_dir).as_posix() not in listed:
                f.unlink(missing_ok=True)

    def close(self) -> None:
        """Nothing is held open: every frame and the ``.pvd`` are complete after each write."""

