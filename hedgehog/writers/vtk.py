"""The ``vtk`` writer: ParaView frames of particles, centres, spikes and walls, one ``.pvd`` series each.

The files are :mod:`hedgehog.io.vtk` (contents and units in ``docs/output.md``); this class
is their life in a run: a fresh run deletes an earlier run's frames, a resumed one keeps the
frames up to the checkpoint's step (and measures displacements from the run's first frame).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import attrs

from hedgehog.errors import ValidationError
from hedgehog.writers import Damage, Writer, check_period, not_open

if TYPE_CHECKING:
    from hedgehog.io.vtk import VTKWriter
    from hedgehog.simulation import Simulation

#: ``compression``: raw appended binary frames (fastest) or zlib / lzma compressed ones (smaller).
COMPRESSIONS = ("none", "zlib", "lzma")


def _compression(value: str) -> str:
    if value not in COMPRESSIONS:
        raise ValidationError("compression", f"must be one of {list(COMPRESSIONS)}, got {value!r}")
    return value


@attrs.define
class VTKFrames(Writer):
    """ParaView frames of the state every ``period`` steps: ``particles.pvd``, ``centres.pvd``,
    ``spikes.pvd`` and ``walls.pvd``, each listing its frames with their times.

    Attributes:
        period: steps between two frames (shorthand key ``output.frame_period``).
        compression: ``"none"`` (raw appended binary, the fastest to write), ``"zlib"`` (about
            7x smaller, 2x slower to write) or ``"lzma"`` (shorthand key ``output.vtk_compression``).
    """

    period: int = attrs.field(default=100, converter=check_period, metadata={"unit": "steps"})
    compression: str = attrs.field(default="none", converter=_compression)
    _out: Path | None = attrs.field(default=None, init=False)
    _file: VTKWriter | None = attrs.field(default=None, init=False)
    _dt: float = attrs.field(default=0.0, init=False)

    def open(self, sim: Simulation, out_dir: Path) -> None:
        self._out = Path(out_dir)
        self._file = None
        self._dt = float(sim.dt)

    def files(self) -> tuple[str, ...]:
        from hedgehog.io.datasets import SERIES
        from hedgehog.io.vtk import LEGACY_PVD, ORIGIN

        return (*(f"{name}.pvd" for name in SERIES), "frames", ORIGIN, LEGACY_PVD)

    def check(self, step: int) -> list[Damage]:
        """Damage of the ``.pvd`` files and of ``frames/`` up to ``step`` (:mod:`.frames_damage`)."""
        from hedgehog.writers.frames_damage import frames_damage

        if self._out is None:
            raise not_open("output.vtk")
        return frames_damage(self._out, self.period, step)

    def repair(self, step: int) -> None:
        from hedgehog.writers.frames_damage import repair_frames

        if self._out is None:
            raise not_open("output.vtk")
        repair_frames(self._out, self.period, step, self._dt)

    def _writer(self, *, append: bool) -> VTKWriter:
        from hedgehog.io.vtk import VTKWriter  # imported when frames are written, not to parse a config

        if self._out is None:
            raise not_open("output.vtk")
        return VTKWriter(self._out, self.period, append=append,
                         compression=None if self.compression == "none" else self.compression)

    def resume(self, step: int) -> None:
        """Keep the frames before ``step``, and the one at ``step`` if it is in the period."""
        self._file = self._writer(append=True)
        self._file.keep_only(lambda s: s < step or (s == step and s % self.period == 0), spare=step)

    def write(self, sim: Simulation) -> None:
        if self._file is None:
            self._file = self._writer(append=False)
            self._file.clear()
        self._file.write(sim)

    def outputs(self) -> list[Path]:
        if self._file is None:
            return []
        return [p for p in self._file.pvd_paths if p.exists()]

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
