"""Writers: what a run leaves in its output folder, one writer per kind of file.

The interface
-------------
A :class:`Writer` records the state of a simulation into files of one run folder. Its
parameters are its constructor's (a config gives them in ``[output.<name>]``); it touches
no file before :meth:`~Writer.open`. The runner (:mod:`hedgehog.runner`) drives every
writer the same way:

1. ``open(sim, out_dir)`` binds the writer to the folder (which exists). Nothing is written
   or deleted yet.
2. To continue a run from its checkpoint at step ``k``, ``resume(k)``: the writer trims
   what it wrote after step ``k``, so that the continued files have no gap and no
   duplicate (a line or frame the stopped run wrote at ``k`` out of its period goes too,
   because the continued run writes ``k`` again only when ``k`` is in the period). Without
   ``resume`` the run is fresh, and the first write replaces whatever an earlier run left
   in the folder.
3. ``write(sim)`` records the current state: for a fresh run first at the initial state,
   then after every step that is a multiple of ``period`` (never during the run if
   ``period`` is 0) and finally at the last step if that is not a multiple of ``period``.
4. ``close()``, once, also after a failure; a writer that makes its files from other
   writers' files (figures from ``history.csv``) makes them here.

Before ``resume(k)`` the runner asks every writer to ``check(k)`` the files it will
continue and gets back a list of :class:`Damage` (empty when they can be continued): a
file that cannot be parsed, a collection listing files that do not exist, lines or frames
missing up to step ``k``. Resume refuses a damaged folder, saying what is damaged and what
``hedgehog resume --repair`` would do; with ``--repair`` the runner calls ``repair(k)``,
which makes the files continuable after step ``k`` (keeping everything intact up to ``k``,
setting damaged files aside as ``<name>.damaged``, never deleting a finished record).
:meth:`~Writer.files` names what the writer makes in a run folder, so that a new run
replacing an earlier one (``hedgehog run --overwrite``) moves all of it aside first.

Every file is written atomically or append-only (:mod:`hedgehog.io.atomic`), so a kill
leaves only complete files. ``write`` reads the simulation and never changes it. A writer
is also a callback of :meth:`hedgehog.simulation.Simulation.run` (``period`` and
``__call__``). :meth:`~Writer.outputs` names the files worth showing in the end-of-run
summary; :attr:`~Writer.requires` names the writers whose files this one reads (the config
checks that they are attached too).

Writers are registered in the ``hedgehog.writers`` entry-point group: ``vtk``
(:class:`~hedgehog.writers.vtk.VTKFrames`), ``history``
(:class:`~hedgehog.writers.history.HistoryCSV`), ``checkpoint``
(:class:`~hedgehog.writers.checkpoint.Checkpoints`) and ``figures``
(:class:`~hedgehog.writers.figures.Figures`). ``docs/plugins.md`` shows how to write one;
:func:`hedgehog.testing.check_writer` checks the contract above.
"""

from __future__ import annotations

import abc
import numbers
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import attrs

from hedgehog.errors import ValidationError

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


@attrs.frozen
class Damage:
    """What is wrong with a file that a resumed run would continue, and what ``repair`` does about it.

    Attributes:
        path: the damaged file or folder.
        problem: what is wrong, e.g. "line 57 cannot be parsed (3 fields, 22 expected)".
        repair: what :meth:`Writer.repair` does about it, e.g. "drops line 57".
    """

    path: Path
    problem: str
    repair: str

    def __str__(self) -> str:
        return f"{self.path}: {self.problem}"


class Writer(abc.ABC):
    """Interface of a run's output writer (see the module docstring for the protocol)."""

    #: Steps between two writes (0: only the initial and the final state).
    period: int
    #: Names of the writers whose files this one reads (they must be attached to the run too).
    requires: ClassVar[tuple[str, ...]] = ()

    @abc.abstractmethod
    def open(self, sim: Simulation, out_dir: Path) -> None:
        """Bind to the run folder ``out_dir`` for ``sim``; write or delete nothing yet."""

    @abc.abstractmethod
    def write(self, sim: Simulation) -> None:
        """Record the current state of ``sim`` (without changing it)."""

    def resume(self, step: int) -> None:  # noqa: B027 - optional hook
        """Continue the files of a run resumed from its checkpoint at ``step``: drop what came after.

        Default: nothing to trim (a writer whose files are replaced whole at each write).
        """

    def close(self) -> None:  # noqa: B027 - optional hook
        """Finish the files (called once, also after a failure); default: nothing held open."""

    def check(self, step: int) -> list[Damage]:
        """What keeps this writer's files from being continued after a checkpoint at ``step``.

        Called after :meth:`open`, before :meth:`resume`; reads only. Default: nothing to check
        (a writer whose files are replaced whole at each write).
        """
        return []

    def repair(self, step: int) -> None:  # noqa: B027 - optional hook
        """Make the files :meth:`check` found damaged continuable after ``step`` (``--repair``).

        Keep what is intact up to ``step``; set a damaged file aside as ``<name>.damaged``
        rather than delete it. Default: nothing to repair.
        """

    def files(self) -> tuple[str, ...]:
        """Names, relative to the run folder, of the files and folders this writer makes there.

        A new run that replaces an earlier one (``hedgehog run --overwrite``) moves them aside
        before it writes. Default: none (the first write replaces what an earlier run left).
        """
        return ()

    def outputs(self) -> list[Path]:
        """The files to point the user to in the end-of-run summary (those that exist)."""
        return []

    def __call__(self, sim: Simulation) -> Any:
        self.write(sim)


def not_open(key: str) -> ValidationError:
    """The error of a writer used before :meth:`Writer.open` (``key``: its config table)."""
    return ValidationError(key, "the writer is not open: call open(sim, out_dir) first")


def check_period(value: Any, *, allow_zero: bool = False) -> int:
    """``value`` as a write period (steps): an integer >= 1 (>= 0 with ``allow_zero``)."""
    low = 0 if allow_zero else 1
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ValidationError("period", f"must be an integer >= {low} (steps), got {value!r}")
    return int(value)


__all__ = ["Damage", "Writer", "check_period", "not_open"]
