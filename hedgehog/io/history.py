"""``history.csv``: one line of measured quantities per recorded step, appended and flushed.

Columns (units; forces are per unit depth, energies per unit depth):

=====================  ========  ===========================================================
column                 unit      meaning
=====================  ========  ===========================================================
``step``               --        number of steps done
``time``               s         simulated time
``stage``              --        ``sim.metadata["stage"]`` (empty when unset; control characters -> spaces)
``punch_position``     m         punch (wall ``top``) height above the bottom wall
``F_<wall>_x``         N/m       x force the particles exert on the wall, one pair per wall
``F_<wall>_y``         N/m       y force on the wall
``relative_density``   --        particle area / die area
``area_ratio``         --        total particle area / initial total area (paper's Fig. 6)
``axial_stress``       Pa        punch force / die width (compaction curve)
``elastic_energy``     J/m       stored elastic energy of the contacts of the last step
``plastic_work``       J/m       dissipated plastic work since the start
``n_contacts``         --        spikes carrying force in the last step
=====================  ========  ===========================================================

With friction (docs/model.md §7) one column per wall and one more follow:

=======================  ====  =========================================================
``T_<wall>``             N/m   tangential part of the wall's force, along the wall (``p0 -> p1``)
``friction_work``        J/m   dissipated friction work since the start (``sum mu N |slip|``)
=======================  ====  =========================================================

With an equilibrium integrator (docs/model.md §6, :class:`~hedgehog.integrators.quasistatic.QuasiStatic`)
four more columns follow, per recorded increment:

=======================  ====  =========================================================
``iterations``           --    evaluations the increment took (all its attempts)
``residual``             --    its final relative residual (§6.4, in units of ``f_ref``)
``cuts``                 --    how often it was halved before it converged
``F_bottom_over_F_top``  --    bottom over punch force along the punch normal (NaN below ``N tol f_ref``)
=======================  ====  =========================================================

Wall columns use the wall names (``bottom``, ``right``, ``top``, ``left`` for a
die); unnamed walls are ``wall<k>``. Die quantities are ``nan`` without a die.
Floats are written with Python's shortest round-trip ``repr`` (so the file
reproduces the simulation's doubles exactly); ``stage`` is CSV-quoted when needed.

Each line is built in full and written with one ``write`` call and flushed, so
a kill leaves at most an incomplete last line, which reopening with
``append=True`` removes (and which :func:`read_history` ignores). A write that fails
(a full disk) cuts the file back to where the line began before the error is raised, so
the file never ends in a partial line.

Before a resume, :func:`scan_history` reads the file back line by line and
:func:`history_damage` says what keeps it from being continued after the checkpoint's
step (a line that cannot be parsed, lines missing up to that step, another header);
:func:`repair_history` keeps the intact lines up to the step and sets the original aside.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import attrs
import numpy as np

from hedgehog import measures
from hedgehog.errors import ValidationError
from hedgehog.io.atomic import atomic_write_bytes

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

LEAD_COLUMNS: tuple[str, ...] = ("step", "time", "stage", "punch_position")
TAIL_COLUMNS: tuple[str, ...] = ("relative_density", "area_ratio", "axial_stress", "elastic_energy",
                                 "plastic_work", "n_contacts")
#: the columns of an equilibrium integrator's increments (docs/model.md §6)
EQUILIBRIUM_COLUMNS: tuple[str, ...] = ("iterations", "residual", "cuts", "F_bottom_over_F_top")
INT_COLUMNS: frozenset[str] = frozenset({"step", "n_contacts", "iterations", "cuts"})
STR_COLUMNS: frozenset[str] = frozenset({"stage"})

def columns_for(wall_names: list[str], equilibrium: bool = False, friction: bool = False) -> list[str]:
    """The header of a history for walls called ``wall_names``, with friction's and an equilibrium
    integrator's columns when asked."""
    walls = [measures.wall_label(wall_names, k) for k in range(len(wall_names))]
    return [*LEAD_COLUMNS, *(f"F_{w}_{c}" for w in walls for c in "xy"), *TAIL_COLUMNS,
            *((*(f"T_{w}" for w in walls), "friction_work") if friction else ()),
            *(EQUILIBRIUM_COLUMNS if equilibrium else ())]


def friction_row(sim: Simulation) -> list[str]:
    """Each wall's force along its own direction (N/m) and the friction work so far (J/m)."""
    b = sim.boundary
    d = b.p1 - b.p0
    along = np.einsum("ij,ij->i", b.force, d) / np.hypot(d[:, 0], d[:, 1])
    return [*(_fmt(v) for v in along), _fmt(sim.state.friction_work)]


def _csv_line(values: list[Any]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue().encode("utf-8")


def _fmt(x: float) -> str:
    return repr(float(x))


def clean_stage(name: str) -> str:
    """A stage name as recorded: line breaks and other control characters become spaces."""
    return "".join(c if c.isprintable() else " " for c in " ".join(name.splitlines()))


def resolved_force(sim: Simulation) -> float:
    """The smallest punch force (N/m) an equilibrium resolves: ``N tol mean(f_ref)``.

    Every particle may keep a residual force up to ``tol f_ref`` (docs/model.md §6.4), so the
    walls balance only to the sum of those; below it (a loose packing before it jams) the
    ratio of two wall forces is noise, recorded as NaN.
    """
    tol = float(getattr(sim.integrator, "tolerance", 0.0))
    ref = sim.problem.reference_force
    return tol * float(np.sum(ref)) if len(ref) else 0.0


def equilibrium_row(sim: Simulation) -> list[str]:
    """The :data:`EQUILIBRIUM_COLUMNS` of the last increment (zeros and NaN before the first)."""
    inc = sim.last_increment
    bottom, top = measures.punch_force(sim), float("nan")
    die = sim.boundary.die
    if die is not None:
        normal = measures._punch_normal(sim, die.top, die.bottom)
        top = float(sim.boundary.force[die.top] @ normal)
        bottom = -float(sim.boundary.force[die.bottom] @ normal)
    ratio = bottom / top if top > resolved_force(sim) else float("nan")
    if inc is None:
        return ["0", _fmt(float("nan")), "0", _fmt(ratio)]
    return [str(int(inc.iterations)), _fmt(inc.residual), str(int(inc.cuts)), _fmt(ratio)]


def history_row(sim: Simulation, equilibrium: bool = False, friction: bool = False) -> list[str]:
    """The values of one history line for the current state, as strings, in column order."""
    wf = sim.walls.force
    forces = [_fmt(v) for k in range(len(sim.walls)) for v in wf[k]]
    stage = clean_stage(measures.stage(sim))
    area = measures.total_area(sim)
    width, height = measures.die_size(sim)
    return [str(int(sim.timestep)), _fmt(sim.time), stage, _fmt(height), *forces,
            _fmt(area / (width * height)), _fmt(area / float(np.sum(sim.initial_area))),
            _fmt(measures.punch_force(sim) / width), _fmt(sim.elastic_energy),
            _fmt(sim.state.plastic_work), str(measures.n_active_contacts(sim)),
            *(friction_row(sim) if friction else ()), *(equilibrium_row(sim) if equilibrium else ())]


def repair_trailing_line(path: str | os.PathLike[str], chunk: int = 1 << 16) -> int:
    """Cut an incomplete last line (no final newline) off the file; returns the bytes removed."""
    with open(path, "rb+") as fh:
        size = fh.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        fh.seek(size - 1)
        if fh.read(1) == b"\n":
            return 0
        end = size
        keep = 0
        while end > 0:
            start = max(0, end - chunk)
            fh.seek(start)
            block = fh.read(end - start)
            nl = block.rfind(b"\n")
            if nl >= 0:
                keep = start + nl + 1
                break
            end = start
        fh.truncate(keep)
        fh.flush()
        os.fsync(fh.fileno())
        return size - keep


def _complete_lines(path: Path) -> list[str]:
    data = path.read_bytes()
    cut = data.rfind(b"\n") + 1
    return data[:cut].decode("utf-8").splitlines()


class HistoryWriter:
    """Callback appending one line to ``history.csv`` (``path``) every ``period`` steps.

    The file is opened at the first write (its wall columns come from the
    simulation). With ``append=False`` (default) it is created afresh with a
    header; with ``append=True`` an existing file is kept, an incomplete last
    line is removed, its header must match, and with ``resume_step`` given every
    line after that step is dropped (a restart from a checkpoint at that step).
    ``fsync=True`` also forces each line to disk (survives power loss, costs a
    disk flush per line); flushing to the operating system happens always.
    """

    def __init__(self, path: str | os.PathLike[str], period: int, *, append: bool = False,
                 resume_step: int | None = None, fsync: bool = False) -> None:
        if not isinstance(period, int | np.integer) or isinstance(period, bool) or period < 1:
            raise ValidationError("output.history.period", f"must be an integer >= 1, got {period!r}")
        self.period = int(period)
        self.path = Path(path)
        self.append = append
        self.resume_step = resume_step
        self.fsync = fsync
        self.columns: list[str] | None = None
        self.equilibrium = False
        self.friction = False
        self._fh: BinaryIO | None = None

    def open(self, wall_names: Sequence[str], equilibrium: bool = False, friction: bool = False) -> None:
        """Open the file now, for walls called ``wall_names``: create it, or append (and trim).

        ``write`` opens it at the first line otherwise; a restart opens it at once, so that the
        lines after ``resume_step`` are dropped even if no line follows.
        """
        if self._fh is None:
            self.equilibrium = equilibrium
            self.friction = friction
            self._fh = self._open(list(wall_names))

    def _open(self, wall_names: list[str]) -> BinaryIO:
        cols = columns_for(wall_names, self.equilibrium, self.friction)
        self.columns = cols
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = _csv_line(cols)
        if self.append and self.path.exists() and self.path.stat().st_size > 0:
            repair_trailing_line(self.path)
            lines = _complete_lines(self.path)
            if not lines:
                atomic_write_bytes(self.path, header)
            else:
                found = next(csv.reader([lines[0]]))
                if found != cols:
                    raise ValidationError("output.history",
                                          f"{self.path} has columns {found}, this run writes {cols}: "
                                          "append only to a history of the same walls")
                if self.resume_step is not None:
                    kept = [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) <= self.resume_step]
                    if len(kept) < len(lines) - 1:
                        atomic_write_bytes(self.path, "\n".join([lines[0], *kept, ""]).encode("utf-8"))
            fh = open(self.path, "ab", buffering=0)
        else:
            fh = open(self.path, "wb", buffering=0)
            self._write(fh, header)
        return fh

    def _write(self, fh: BinaryIO, line: bytes) -> None:
        """Append ``line`` whole; on a failed write (a full disk) cut the file back and re-raise."""
        start = fh.tell()
        try:
            view = memoryview(line)
            while view:
                n = fh.write(view)
                view = view[n or 0:]
            fh.flush()
            if self.fsync:
                os.fsync(fh.fileno())
        except OSError as exc:
            with contextlib.suppress(OSError):
                fh.truncate(start)
            if exc.filename is None and exc.errno is not None:
                raise OSError(exc.errno, exc.strerror, str(self.path)) from exc
            raise

    def __call__(self, sim: Simulation) -> None:
        self.write(sim)

    def write(self, sim: Simulation) -> None:
        """Append the line of the current state."""
        if self._fh is None:
            from hedgehog.regime import explicit

            self.equilibrium = not explicit(sim)
            self.friction = sim.friction is not None
            self._fh = self._open(sim.walls.names)
        self._write(self._fh, _csv_line(history_row(sim, self.equilibrium, self.friction)))

    def close(self) -> None:
        """Close the file (every line written is already complete and flushed)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> HistoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse(row: list[str], columns: Sequence[str]) -> bool:
    """Whether a CSV row is a complete history line for ``columns`` (every number parses)."""
    if len(row) != len(columns):
        return False
    try:
        for value, name in zip(row, columns, strict=True):
            if name in INT_COLUMNS:
                int(value)
            elif name not in STR_COLUMNS:
                float(value)
    except ValueError:
        return False
    return True


def _rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and body rows of the complete lines of a history (undecodable lines skipped)."""
    data = path.read_bytes()
    lines = data[:data.rfind(b"\n") + 1].split(b"\n")[:-1]
    text = []
    for ln in lines:
        try:
            text.append(ln.decode("utf-8"))
        except UnicodeDecodeError:
            text.append("")
    rows = list(csv.reader(text)) if text else []
    rows = [r if r else [] for r in rows]
    return (rows[0] if rows else []), rows[1:]


def read_history(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The columns of a ``history.csv`` as arrays (``stage`` as str, ``step``/``n_contacts`` as int).

    Safe on a file still being written and on a damaged one: an incomplete last line and lines
    that do not parse are ignored; an empty or missing file gives an empty dict.
    """
    p = Path(path)
    if not p.is_file():
        return {}
    header, body = _rows(p)
    if not header:
        return {}
    body = [r for r in body if _parse(r, header)]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] for r in body]
        if name in STR_COLUMNS:
            out[name] = np.array(col, dtype=str)
        elif name in INT_COLUMNS:
            out[name] = np.array([int(v) for v in col], dtype=np.int64)
        else:
            out[name] = np.array([float(v) for v in col], dtype=float)
    return out


@attrs.frozen
class HistoryScan:
    """A ``history.csv`` read back before a resume at ``step`` (:func:`scan_history`).

    ``kept`` are the intact lines (bytes, with their newline) of steps up to ``step`` in
    increasing order; ``bad`` the 1-based numbers of the lines up to ``step`` that do not parse
    or break the order; ``steps`` the steps of ``kept``.
    """

    exists: bool
    header_ok: bool
    found_header: list[str]
    kept: list[bytes]
    steps: list[int]
    bad: list[int]


def scan_history(path: str | os.PathLike[str], columns: Sequence[str], step: int) -> HistoryScan:
    """Read ``path`` back: which lines up to ``step`` are intact (lines after it are not looked at)."""
    p = Path(path)
    if not p.is_file():
        return HistoryScan(False, False, [], [], [], [])
    data = p.read_bytes()
    lines = data[:data.rfind(b"\n") + 1].split(b"\n")[:-1]
    kept: list[bytes] = []
    steps: list[int] = []
    bad: list[int] = []
    found: list[str] = []
    header_ok = False
    for k, raw in enumerate(lines):
        try:
            row = next(csv.reader([raw.decode("utf-8")]), [])
        except (UnicodeDecodeError, csv.Error):
            row = None
        if k == 0:
            found = row or []
            header_ok = found == list(columns)
            if header_ok or row is None or not _parse(row, columns):
                continue
        if row is None or not _parse(row, columns):
            bad.append(k + 1)
            continue
        s = int(row[0])
        if s > step:
            break
        if steps and s <= steps[-1]:
            bad.append(k + 1)
            continue
        kept.append(raw + b"\n")
        steps.append(s)
    return HistoryScan(True, header_ok, found, kept, steps, bad)


def _spans(missing: list[int]) -> str:
    """``[10, 20, 30, 70]`` -> ``"10-30, 70"`` (steps of a period, runs joined)."""
    if len(missing) > 4:
        return f"{missing[0]}, {missing[1]}, ... {missing[-1]} ({len(missing)} lines)"
    return ", ".join(str(m) for m in missing)


def history_damage(scan: HistoryScan, period: int, step: int) -> list[tuple[str, str]]:
    """``(problem, what repair does)`` for each thing that keeps the history from continuing after ``step``.

    A history continues when it has the header of this run and an intact line at every
    multiple of ``period`` up to ``step`` (0 included: a fresh run writes its initial state).
    """
    if not scan.exists:
        return [("is missing (a resumable run has written its line of step 0)",
                 f"starts it afresh with a header: the lines of steps 0-{step} are lost")]
    out: list[tuple[str, str]] = []
    if not scan.header_ok:
        if not scan.found_header:
            what = "is empty" if not scan.kept and not scan.bad else "has no header line"
        else:
            what = f"has the header {','.join(scan.found_header[:4])},..., not this run's columns"
        out.append((what, "writes this run's header"))
    if scan.bad:
        out.append((f"line(s) {_spans(scan.bad)} cannot be parsed or break the step order",
                    "drops them (the original is kept as history.csv.damaged)"))
    have = set(scan.steps)
    missing = [s for s in range(0, step + 1, period) if s not in have]
    if missing:
        out.append((f"has no line for step(s) {_spans(missing)} (the checkpoint is at step {step})",
                    f"continues after step {step} without them"))
    return out


def repair_history(path: str | os.PathLike[str], columns: Sequence[str], step: int) -> None:
    """Rewrite ``path`` as this run's header and its intact lines up to ``step``; the original is kept
    as ``<name>.damaged``."""
    p = Path(path)
    scan = scan_history(p, columns, step)
    if scan.exists:
        aside = p.with_name(p.name + ".damaged")
        aside.unlink(missing_ok=True)
        try:
            os.link(p, aside)
        except OSError:
            shutil.copyfile(p, aside)
    atomic_write_bytes(p, _csv_line(list(columns)) + b"".join(scan.kept))
