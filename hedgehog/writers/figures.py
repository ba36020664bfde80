"""The ``figures`` writer: the PNG figures of a run (:func:`hedgehog.plotting.plot_run`), drawn at the end.

They are drawn from ``history.csv`` (and the frames, when there are any) when the writer is
closed, also after a failure, so a stopped run has its figures too. ``hedgehog plot DIR``
draws the same figures of any run folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import attrs

from hedgehog.errors import ValidationError
from hedgehog.writers import Writer

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


def _snapshots(value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValidationError("snapshots", f"must be an integer >= 1, got {value!r}")
    return value


@attrs.define
class Figures(Writer):
    """``figures/forces.png``, ``area.png``, ``compaction.png`` and ``snapshots.png`` of the run.

    Attributes:
        snapshots: most frames drawn in ``snapshots.png``, evenly spaced over the run.
    """

    requires: ClassVar[tuple[str, ...]] = ("history",)
    period: ClassVar[int] = 0  # type: ignore[misc]

    snapshots: int = attrs.field(default=6, converter=_snapshots)
    _out: Path | None = attrs.field(default=None, init=False)
    _made: list[Path] = attrs.field(factory=list, init=False)

    def open(self, sim: Simulation, out_dir: Path) -> None:
        self._out = Path(out_dir)
        self._made = []

    def files(self) -> tuple[str, ...]:
        return ("figures",)

    def write(self, sim: Simulation) -> None:
        """Nothing: the figures are drawn from the other writers' files at :meth:`close`."""

    def close(self) -> None:
        from hedgehog.plotting import plot_run

        if self._out is not None:
            self._made = plot_run(self._out, n_snapshots=self.snapshots)

    def outputs(self) -> list[Path]:
        return list(self._made)
