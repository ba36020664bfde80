"""The ``vtk`` writer: ParaView frames ``frames/frame_<step>.vtu`` and their collection ``frames.pvd``.

The file format is :mod:`hedgehog.io.vtk` (layout in ``docs/output.md``); this class is
its life in a run: a fresh run deletes an earlier run's frames, a resumed one keeps the
frames up to the checkpoint's step.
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

#: ``compression``: raw binary frames (fast) or meshio's zlib / lzma (smaller).
COMPRESSIONS = ("none", "zlib", "lzma")


def _compression(value: str) -> str:
    if value not in COMPRESSIONS:
        raise ValidationError("compression", f"must be one of {list(COMPRESSIONS)}, got {value!r}")
    return value


@attrs.define
class VTKFrames(Writer):
    """A ParaView frame of the state every ``period`` steps, listed with its time in ``frames.pvd``.

    Attributes:
        period: steps between two frames (shorthand key ``output.frame_period``).
        compression: ``"none"`` (raw binary, about 5x faster to write), ``"zlib"`` (about 4x
            smaller) or ``"lzma"`` (shorthand key ``output.vtk_compression``).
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
        return ("frames.pvd", "frames")

    def check(self, step: int) -> list[Damage]:
        """Damage of ``frames.pvd`` and ``frames/`` up to ``step`` (:mod:`hedgehog.writers.frames_damage`)."""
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
        from hedgehog.io.vtk import VTKWriter  # meshio: imported when frames are written, not to parse

        if self._out is None:
            raise not_open("output.vtk")
        return VTKWriter(self._out, self.period, append=append,
                         compression=None if self.compression == "none" else self.compression)

    def resume(self, step: int) -> None:
        """Keep the frames before ``step``, and the one at ``step`` if it is in the period."""
        self._file = self._writer(append=True)
        self._file.keep_only(lambda s: s < step or (s == step and s % self.period == 0))

    def write(self, sim: Simulation) -> None:
        if self._file is None:
            self._file = self._writer(append=False)
            self._file.keep_only(lambda s: False)
        self._file.write(sim)

    def outputs(self) -> list[Path]:
        return [self._file.pvd_path] if self._file is not None and self._file.pvd_path.exists() else []
