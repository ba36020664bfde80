"""ParaView output of a run: four series of ``.vtu`` frames, each listed with its times in a ``.pvd``.

``<out_dir>/particles.pvd``, ``centres.pvd``, ``spikes.pvd`` and ``walls.pvd`` list the frames
``<out_dir>/frames/<series>_<step:08d>.vtu`` of the datasets of :mod:`hedgehog.io.datasets`
(what each holds, with units: ``docs/output.md``); the file format is :mod:`hedgehog.io.vtu`.

Every ``.vtu`` and every version of a ``.pvd`` is written to a temporary file and renamed
over the target (:mod:`hedgehog.io.atomic`); the ``.pvd`` files are rewritten after all four
frames of a step are complete, so a kill never leaves a truncated file and a ``.pvd`` lists
only complete frames. The centres the displacements are measured from (those of the first
frame) are kept in ``<out_dir>/displacement_origin.npy``, so that a resumed run measures
from the same origin even when frames were lost.
"""

from __future__ import annotations

import io
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hedgehog.errors import ValidationError
from hedgehog.io.atomic import atomic_write_bytes, atomic_write_text
from hedgehog.io.datasets import SERIES, FrameData, frame_grid
from hedgehog.io.vtu import COMPRESSORS, VTUError, pvd_text, read_pvd, read_vtu, write_vtu

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

#: Compressions of the frames: None (raw appended binary, the default), "zlib", "lzma".
COMPRESSIONS = (None, *COMPRESSORS)
_FRAME_NAME = re.compile(r"(?:frame|particles|centres|spikes|walls)_(\d+)\.vtu$")
#: The single collection and frame names of hedgehog 0.1 (removed when a fresh run starts).
LEGACY_PVD = "frames.pvd"
#: The origin of the displacements, (N, 2) centres (m), a numpy ``.npy`` beside the collections.
ORIGIN = "displacement_origin.npy"

__all__ = ["COMPRESSIONS", "SERIES", "VTKWriter", "frame_step", "read_pvd", "write_frame"]


def write_origin(out_dir: Path, centres: np.ndarray, *, fsync: bool = True) -> Path:
    """Keep ``centres`` (N, 2) (m), the displacements' origin, in ``out_dir/``:data:`ORIGIN`, atomically."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(centres, dtype=np.float64), allow_pickle=False)
    return atomic_write_bytes(Path(out_dir) / ORIGIN, buf.getvalue(), fsync=fsync)


def first_centres(out_dir: Path) -> np.ndarray | None:
    """The centres (N, 2) (m) of the first frame ``centres.pvd`` lists in ``out_dir``, or None."""
    try:
        listed = read_pvd(Path(out_dir) / "centres.pvd")
        grid = read_vtu(listed[0][1], arrays=["center"], geometry=False)
        return np.array(grid.point_data["center"])[:, :2]
    except (OSError, VTUError, KeyError, ValueError, IndexError, ET.ParseError):
        return None


def frame_step(name: str) -> int | None:
    """The step number of a frame file name (``particles_00000100.vtu`` -> 100); None for another name."""
    m = _FRAME_NAME.search(name)
    return int(m.group(1)) if m else None


def write_frame(directory: str | os.PathLike[str], sim: Simulation, *, step: int | None = None,
                reference: np.ndarray | None = None, compression: str | None = None,
                fsync: bool = True) -> dict[str, Path]:
    """Write every dataset of the current state into ``directory`` as ``<series>_<step:08d>.vtu``.

    ``reference``: the centres (N, 2) (m) the displacements are measured from (default: the
    current ones). Returns the paths by series name. The datasets are built and written one at a
    time, so that only one mesh is held at once.
    """
    k = sim.timestep if step is None else int(step)
    out = Path(directory)
    d = FrameData(sim, reference)
    return {name: write_vtu(out / f"{name}_{k:08d}.vtu", frame_grid(d, name), compression=compression,
                            fsync=fsync)
            for name in SERIES}


class VTKWriter:
    """Callback writing the four ParaView datasets of the state every ``period`` steps into ``out_dir``.

    The displacements are measured from the centres of the first frame of the series: the
    first this writer writes (kept in :data:`ORIGIN`) or, with ``append=True`` (a restart),
    those of :data:`ORIGIN`, else of the first frame listed in an existing ``centres.pvd``.
    With ``append=True`` the frames already listed are kept,
    except those at or after the time of the next frame written; otherwise the collections
    start empty. ``compression``: None (raw appended binary: the fastest to write),
    ``"zlib"`` (about 7x smaller, 2x slower to write) or ``"lzma"`` (smallest, slowest); the
    cost is measured in ``docs/output.md``.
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
        self.compression = compression
        self.fsync = fsync
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self._remove_stale_temporaries()
        self.entries: dict[str, list[tuple[float, str]]] = {name: [] for name in SERIES}
        #: centres (N, 2) (m) of the series' first frame, the origin of the displacements
        self.reference: np.ndarray | None = None
        #: step whose frames :meth:`keep_only` took off the lists but left on disk (see there)
        self.spare: int | None = None
        if append:
            for name in SERIES:
                if self.pvd_path(name).exists():
                    self.entries[name] = [(t, f.relative_to(self.out_dir).as_posix())
                                          for t, f in read_pvd(self.pvd_path(name)) if f.exists()]
            self.reference = self._read_reference()

    def pvd_path(self, name: str = "particles") -> Path:
        """The collection of series ``name``."""
        return self.out_dir / f"{name}.pvd"

    @property
    def pvd_paths(self) -> list[Path]:
        return [self.pvd_path(name) for name in SERIES]

    def frame_path(self, timestep: int, name: str = "particles") -> Path:
        return self.frames_dir / f"{name}_{int(timestep):08d}.vtu"

    def _read_reference(self) -> np.ndarray | None:
        """The displacements' origin: :data:`ORIGIN`, else the first listed ``centres`` frame, or None."""
        try:
            origin = np.load(self.out_dir / ORIGIN, allow_pickle=False)
            if origin.ndim == 2 and origin.shape[1] == 2 and origin.dtype == np.float64:
                return origin
        except (OSError, ValueError):
            pass
        return first_centres(self.out_dir)

    def _remove_stale_temporaries(self) -> None:
        """Delete the temporaries a killed writer left: ``.<series>_*.vtu.*.tmp``, ``.<series>.pvd.*.tmp``."""
        for name in (*SERIES, "frame"):
            stale = [*self.frames_dir.glob(f".{name}_*.vtu.*.tmp"), *self.out_dir.glob(f".{name}*.pvd.*.tmp")]
            for f in stale:
                f.unlink(missing_ok=True)

    def __call__(self, sim: Simulation) -> None:
        self.write(sim)

    def write(self, sim: Simulation) -> dict[str, Path]:
        """Write the current state's datasets and update the ``.pvd`` files; returns the frames by series."""
        if self.reference is None or len(self.reference) != sim.n_particles:
            self.reference = sim.state.center.copy()
            write_origin(self.out_dir, self.reference, fsync=self.fsync)
        spare = self._take_spare(sim)
        paths = spare or write_frame(self.frames_dir, sim, reference=self.reference,
                                     compression=self.compression, fsync=self.fsync)
        t = float(sim.time)
        for name, path in paths.items():
            rel = path.relative_to(self.out_dir).as_posix()
            self.entries[name] = [(te, f) for te, f in self.entries[name] if te < t and f != rel]
            self.entries[name].append((t, rel))
        self._write_pvds()
        return paths

    def _spare_paths(self) -> dict[str, Path]:
        return {} if self.spare is None else {name: self.frame_path(self.spare, name) for name in SERIES}

    def _take_spare(self, sim: Simulation) -> dict[str, Path] | None:
        """The spare frames if they are this state's (same step, no evaluation at hand); else delete them."""
        spare = self._spare_paths()
        self.spare = None
        if spare and sim.last is None and all(p.exists() for p in spare.values()) and \
                frame_step(spare["particles"].name) == sim.timestep:
            return spare
        self._delete(spare.values())
        return None

    def _delete(self, paths: Iterable[Path]) -> None:
        listed = {f for e in self.entries.values() for _, f in e}
        for p in paths:
            if p.relative_to(self.out_dir).as_posix() not in listed:
                p.unlink(missing_ok=True)

    def _write_pvds(self) -> None:
        for name in SERIES:
            atomic_write_text(self.pvd_path(name), pvd_text(self.entries[name]), fsync=self.fsync)

    def keep_only(self, keep: Callable[[int], bool], *, spare: int | None = None) -> None:
        """Drop the frames whose step ``keep`` rejects: from the ``.pvd`` files and from ``frames/``.

        The ``.pvd`` files are rewritten first (atomically), so none lists a deleted frame;
        frames of hedgehog 0.1's single series (``frame_<step>.vtu``) are dropped the same way.
        The frames of step ``spare`` (a restart's step) leave the lists but stay on disk until
        the next write: they were written while the step's evaluation (``sim.last``: force
        directions, velocities) was known, so a next write of that very step without one (a
        finished run resumed, which writes its last state again) lists them again instead of
        writing a poorer copy; any other write, and :meth:`close`, deletes them.
        """
        if spare is not None and not keep(spare) and all(
                self.frame_path(spare, name).exists() for name in SERIES):
            self.spare = spare
        for name in SERIES:
            self.entries[name] = [(t, f) for t, f in self.entries[name]
                                  if (step := frame_step(f)) is None or keep(step)]
        self._write_pvds()
        listed = {f for e in self.entries.values() for _, f in e}
        for f in self.frames_dir.glob("*.vtu"):
            step = frame_step(f.name)
            if step is not None and not keep(step) and step != self.spare and \
                    f.relative_to(self.out_dir).as_posix() not in listed:
                f.unlink(missing_ok=True)

    def clear(self) -> None:
        """Delete every frame of an earlier run in the folder (a fresh run's start), hedgehog 0.1's too."""
        self.keep_only(lambda step: False)
        (self.out_dir / LEGACY_PVD).unlink(missing_ok=True)
        (self.out_dir / ORIGIN).unlink(missing_ok=True)
        self.reference = None

    def close(self) -> None:
        """Delete spare frames no write took (every frame and ``.pvd`` is complete after each write)."""
        self._delete(self._spare_paths().values())
        self.spare = None
