"""Conformance kit for any :class:`~hedgehog.writers.Writer`: the run protocol, on a small die.

The checks drive the writer as the runner does (open; the initial write or ``resume``;
a write every ``period`` steps; the final write; close) on a die of two Prandtl particles
under a moving punch, with the writers it :attr:`~hedgehog.writers.Writer.requires`
(built from the registry with their defaults) beside it:

* :func:`check_open_touches_nothing` -- ``open`` writes and deletes nothing;
* :func:`check_write_leaves_state` -- ``write`` does not change the simulation (every
  array a checkpoint holds is compared byte for byte);
* :func:`check_resume_continues` -- a run of ``2 N`` steps and a run of ``N`` steps
  resumed (by a new writer) for ``N`` more leave the same files, with ``N`` in and out of
  the writer's period;
* :func:`check_fresh_replaces` -- a fresh run into the folder of an earlier, longer run
  leaves the same files as into an empty folder;
* :func:`check_finds_no_damage` -- ``check(k)`` on the folder of a run stopped at step
  ``k`` finds nothing and touches nothing, and a writer that names its ``files()`` names
  everything it made (so that ``--overwrite`` moves all of it aside).

Files are compared byte for byte, or, for a format that stores a time stamp (a zip
archive), as what ``read(path)`` returns for them (compared with ``==``: e.g. the bytes of
each array). Use from a
plugin's test suite::

    from hedgehog.testing.writers import check_writer
    def test_my_writer():
        check_writer(lambda: MyWriter(period=5))

Failures raise :class:`AssertionError` naming the check and the file.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hedgehog import registry
from hedgehog.builder import SimulationBuilder
from hedgehog.laws import Prandtl
from hedgehog.particles import Particle
from hedgehog.simulation import Simulation
from hedgehog.testing._factory import fresh
from hedgehog.walls import Die
from hedgehog.writers import Writer

WriterFactory = Callable[[], Writer]
Reader = Callable[[Path], Any]


def kit_simulation() -> Simulation:
    """Two regular 12-spike particles (radius 1 m) stacked in a 2.4 m die, the punch 2 mm above.

    The punch moves down 0.25 mm per step (``kappa`` about 0.5), so the contacts load from
    the tenth step on and yield after about a hundred.
    """
    law = Prandtl(E=100.0, yield_stress=5.0)
    rot = math.pi / 12
    ps = [Particle.regular(12, 1.0, (1.2, 1.001), law, rotation=rot),
          Particle.regular(12, 1.0, (1.2, 3.003), law, rotation=rot)]
    return (SimulationBuilder().add_particles(ps).add_die(Die(2.4, 4.005, punch_velocity=0.005))
            .integrator("overdamped_euler", dt=0.05, translational_resistance=60.0,
                        rotational_resistance=60.0)
            .broad_phase("nsquared").build())


def _fresh(writer: Writer | WriterFactory) -> Writer:
    return fresh(writer, Writer)  # type: ignore[type-abstract]


def _team(writer: Writer | WriterFactory) -> list[Writer]:
    """A fresh writer and, before it, fresh instances of the writers it requires."""
    w = _fresh(writer)
    return [*(registry.create("writer", name) for name in w.requires), w]


def drive(writers: list[Writer], sim: Simulation, out: Path, n_steps: int, *,
          resume_step: int | None = None) -> None:
    """Run ``n_steps`` steps of ``sim`` with ``writers`` into ``out`` as the runner does.

    A fresh run writes the initial state; with ``resume_step`` the writers continue the
    folder's files after that step instead.
    """
    out.mkdir(parents=True, exist_ok=True)
    for w in writers:
        w.open(sim, out)
        if resume_step is not None:
            w.resume(resume_step)
    if resume_step is None:
        for w in writers:
            w.write(sim)
    sim.run(n_steps, [w for w in writers if w.period])
    for w in writers:
        if w.period == 0 or sim.timestep % w.period != 0:
            w.write(sim)
    for w in writers:
        w.close()


def _listing(out: Path) -> dict[str, int]:
    return {p.relative_to(out).as_posix(): p.stat().st_mtime_ns for p in sorted(out.rglob("*"))}


def _contents(out: Path, read: Reader | None) -> dict[str, Any]:
    files = sorted(p for p in out.rglob("*") if p.is_file())
    return {p.relative_to(out).as_posix(): (read(p) if read is not None else p.read_bytes()) for p in files}


def _assert_same(a: dict[str, Any], b: dict[str, Any], check: str, what: str) -> None:
    if sorted(a) != sorted(b):
        raise AssertionError(f"{check}: {what} leaves the files {sorted(b)}, the reference {sorted(a)}")
    for name in a:
        if a[name] != b[name]:
            raise AssertionError(f"{check}: {what}: {name} differs from the reference")


def check_open_touches_nothing(writer: Writer | WriterFactory) -> None:
    """``open`` on a folder holding an earlier run's files changes none of them."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        drive(_team(writer), kit_simulation(), out, 30)
        before = _listing(out)
        sim = kit_simulation()
        for w in _team(writer):
            w.open(sim, out)
        if _listing(out) != before:
            raise AssertionError("check_open_touches_nothing: open() wrote or deleted files")


def check_write_leaves_state(writer: Writer | WriterFactory) -> None:
    """``write`` changes nothing a checkpoint holds (the state, walls, law groups, metadata)."""
    from hedgehog.io.checkpoint import capture

    sim = kit_simulation()
    sim.run(40)
    with tempfile.TemporaryDirectory() as tmp:
        team = _team(writer)
        for w in team:
            w.open(sim, Path(tmp))
        before, meta = capture(sim)
        team[-1].write(sim)
        after, meta_after = capture(sim)
        for w in team:
            w.close()
    for name, value in before.items():
        if value.tobytes() != after[name].tobytes():
            raise AssertionError(f"check_write_leaves_state: write() changed {name}")
    if meta != meta_after:
        raise AssertionError("check_write_leaves_state: write() changed the simulation's metadata")


def _steps(writer: Writer | WriterFactory) -> list[int]:
    """``N`` in the writer's period and, where the period allows, out of it."""
    p = max(_fresh(writer).period, 1)
    return sorted({2 * p, 2 * p + 1} if p > 1 else {5, 6})


def check_resume_continues(writer: Writer | WriterFactory, read: Reader | None = None) -> None:
    """``2 N`` steps in one run and ``N + N`` with a resume by a new writer leave the same files."""
    for n in _steps(writer):
        with tempfile.TemporaryDirectory() as tmp:
            whole, split = Path(tmp) / "whole", Path(tmp) / "split"
            drive(_team(writer), kit_simulation(), whole, 2 * n)
            sim = kit_simulation()
            drive(_team(writer), sim, split, n)
            drive(_team(writer), sim, split, n, resume_step=n)
            _assert_same(_contents(whole, read), _contents(split, read), "check_resume_continues",
                         f"{n} steps resumed at step {n} for {n} more")


def check_fresh_replaces(writer: Writer | WriterFactory, read: Reader | None = None) -> None:
    """A fresh run into an earlier, longer run's folder leaves what it leaves in an empty folder."""
    n = _steps(writer)[-1]
    with tempfile.TemporaryDirectory() as tmp:
        empty, used = Path(tmp) / "empty", Path(tmp) / "used"
        drive(_team(writer), kit_simulation(), empty, n)
        drive(_team(writer), kit_simulation(), used, 3 * n)
        drive(_team(writer), kit_simulation(), used, n)
        _assert_same(_contents(empty, read), _contents(used, read), "check_fresh_replaces",
                     f"a run of {n} steps into the folder of a run of {3 * n}")


def check_finds_no_damage(writer: Writer | WriterFactory) -> None:
    """``check(k)`` of a healthy folder (a run stopped at ``k``, in and out of the period) is empty and
    read-only; a writer with ``files()`` names every file and folder it made there."""
    for n in _steps(writer):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            team = _team(writer)
            drive(team, kit_simulation(), out, n)
            before = _listing(out)
            sim = kit_simulation()
            sim.run(n)
            fresh_team = _team(writer)
            for w in fresh_team:
                w.open(sim, out)
            found = fresh_team[-1].check(n)
            if found:
                raise AssertionError(f"check_finds_no_damage: check({n}) of a healthy folder found "
                                     f"{found[0]}")
            if _listing(out) != before:
                raise AssertionError("check_finds_no_damage: check() wrote or deleted files")
            named = {name for w in team for name in w.files()}
            if fresh_team[-1].files():
                unnamed = sorted(p.name for p in out.iterdir() if p.name not in named)
                if unnamed:
                    raise AssertionError(f"check_finds_no_damage: the run made {unnamed}, which files() "
                                         "does not name (hedgehog run --overwrite would leave them)")


def check_writer(writer: Writer | WriterFactory, read: Reader | None = None) -> None:
    """Every check of this module (``read``: how to compare files that hold a time stamp)."""
    check_open_touches_nothing(writer)
    check_write_leaves_state(writer)
    check_resume_continues(writer, read)
    check_fresh_replaces(writer, read)
    check_finds_no_damage(writer)


__all__ = ["check_finds_no_damage", "check_fresh_replaces", "check_open_touches_nothing",
           "check_resume_continues", "check_write_leaves_state", "check_writer", "drive", "kit_simulation"]
