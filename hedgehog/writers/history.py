"""The ``history`` writer: ``history.csv``, one line of measured quantities every ``period`` steps.

The file format is :mod:`hedgehog.io.history` (columns in ``docs/output.md``); this class is
its life in a run: a fresh run starts the file afresh, a resumed one keeps the lines up to
the checkpoint's step.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import attrs

from hedgehog.io.history import HistoryWriter, columns_for, history_damage, repair_history, scan_history
from hedgehog.writers import Damage, Writer, check_period, not_open

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

FILE = "history.csv"


@attrs.define
class HistoryCSV(Writer):
    """One ``history.csv`` line of the measured quantities every ``period`` steps.

    Attributes:
        period: steps between two lines (shorthand key ``output.history_period``).
        fsync: also force every line to disk (survives a power cut; costs a disk flush per line).
    """

    period: int = attrs.field(default=10, converter=check_period, metadata={"unit": "steps"})
    fsync: bool = attrs.field(default=False, validator=attrs.validators.instance_of(bool))
    _path: Path | None = attrs.field(default=None, init=False)
    _walls: list[str] = attrs.field(factory=list, init=False)
    _equilibrium: bool = attrs.field(default=False, init=False)
    _friction: bool = attrs.field(default=False, init=False)
    _file: HistoryWriter | None = attrs.field(default=None, init=False)

    def open(self, sim: Simulation, out_dir: Path) -> None:
        from hedgehog.regime import explicit

        self._path = Path(out_dir) / FILE
        self._walls = list(sim.walls.names)
        self._equilibrium = not explicit(sim)
        self._friction = sim.friction is not None
        self._file = None

    def _writer(self, **kwargs: object) -> HistoryWriter:
        if self._path is None:
            raise not_open("output.history")
        return HistoryWriter(self._path, self.period, fsync=self.fsync, **kwargs)  # type: ignore[arg-type]

    def files(self) -> tuple[str, ...]:
        return (FILE,)

    def check(self, step: int) -> list[Damage]:
        """Damage of ``history.csv`` up to ``step``: unparsable lines, missing lines, another header."""
        if self._path is None:
            raise not_open("output.history")
        scan = scan_history(self._path, columns_for(self._walls, self._equilibrium, self._friction), step)
        found = history_damage(scan, self.period, step)
        return [Damage(self._path, problem, repair) for problem, repair in found]

    def repair(self, step: int) -> None:
        """Keep this run's header and the intact lines up to ``step`` (the original as "
          "``history.csv.damaged``)."""
        if self._path is None:
            raise not_open("output.history")
        repair_history(self._path, columns_for(self._walls, self._equilibrium, self._friction), step)

    def resume(self, step: int) -> None:
        """Keep the lines up to ``step`` (the line at ``step`` only if it is in the period)."""
        keep_to = step if step % self.period == 0 else step - 1
        self._file = self._writer(append=True, resume_step=keep_to)
        self._file.open(self._walls, self._equilibrium, self._friction)

    def write(self, sim: Simulation) -> None:
        if self._file is None:
            self._file = self._writer()
        self._file.write(sim)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()

    def outputs(self) -> list[Path]:
        return [self._path] if self._path is not None and self._path.exists() else []
