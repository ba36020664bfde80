"""The run loop: :func:`run` a config into a folder, :func:`resume` a run from its checkpoint.

Both drive the writers of ``cfg.output.writers`` through the protocol of
:mod:`hedgehog.writers` and step the simulation with, in this order after every step:
the guard, the writers, the diagnostics monitor, the stage controller, the checkpoint at a
stage end, the periodic checkpoint, the in-memory snapshot, the progress bar and the
stopper. The checkpoint comes after the controller and the monitor, so that it holds
their state after the step; the writers come before the controller, so that a line
written at the step a stage ends still names that stage.

Reliability (``docs/reliability.md``): checkpoints every ``output.checkpoint_period``
steps or ``output.checkpoint_interval`` seconds, at stage ends, at the end and on
SIGINT/SIGTERM; :func:`resume` continues a run exactly; the per-step
:class:`~hedgehog.guards.Guard` stops a run that blew up, and the last good state is
replayed from the latest snapshot and saved. The run folder is owned by one run at a time
(:class:`~hedgehog.runner.folder.RunFolder`); a new run does not write into an earlier
run's outputs unless told to replace them (``overwrite``, which moves them aside first); a
failed write (a full disk) ends the run with an :class:`~hedgehog.errors.OutputError`
after a last checkpoint attempt, with ``run.json`` marked failed; :func:`resume` refuses a
checkpoint of another run and a damaged folder unless told to ``repair`` it, and leaves a
finished run as it is.
"""

from __future__ import annotations

import errno
import os
import platform
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hedgehog import measures
from hedgehog.callbacks import Callback
from hedgehog.config import Config
from hedgehog.diagnostics import Monitor, summarize
from hedgehog.errors import (
    CheckpointError,
    HedgehogError,
    OutputError,
    ResourceError,
    RunFolderError,
    SimulationError,
    ValidationError,
)
from hedgehog.guards import Guard, GuardError
from hedgehog.io import checkpoint as ckpt
from hedgehog.io.atomic import target_of
from hedgehog.io.runinfo import read_run_json, write_run_json
from hedgehog.runner.build import build_simulation, default_out_dir, make_writers
from hedgehog.runner.callbacks import (
    Interrupted,
    PeriodicCheckpoint,
    Progress,
    Snapshots,
    StageEnds,
    StopFlag,
    Stopper,
)
from hedgehog.runner.folder import RUN_JSON, RunFolder, fingerprint
from hedgehog.runner.report import RunResult, end_info, now, start_info
from hedgehog.runner.resources import check_memory
from hedgehog.simulation import Simulation
from hedgehog.stages import StageController
from hedgehog.writers import Damage, Writer
from hedgehog.writers.checkpoint import Checkpoints

#: Where ``resume(previous=True)`` sets the checkpoint it skipped aside.
SKIPPED = "checkpoint.skipped.npz"
#: The writer every run attaches (docs/reliability.md).
CHECKPOINT_WRITER = "checkpoint"


def _check_steps(name: str, value: int | None) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ValidationError(name, f"must be an integer >= 0, got {value!r}")


def _check_flag(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ValidationError(name, f"must be True or False, got {value!r}")


def _owner() -> dict[str, Any]:
    return {"pid": os.getpid(), "host": platform.node(), "since": now()}


def _output_error(exc: OSError, out: Path, step: int | None) -> OutputError:
    """An OSError of a write as an OutputError naming the file (not its temporary), the step and "
      "the reason."""
    name = target_of(exc.filename) if exc.filename else out
    code = errno.errorcode.get(exc.errno or 0, "")
    at = f" at step {step}" if step is not None else ""
    full = exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1))
    suggestion = (f"free space on the disk of {out} (or move the folder), then continue with "
                  "`hedgehog resume "
                  f"{out}`" if full else f"fix the folder {out}, then continue with `hedgehog resume {out}`")
    reason = f"{exc.strerror or exc}" + (f" ({code})" if code else "")
    return OutputError(str(name), f"cannot be written{at}: {reason}", suggestion=suggestion)


def _checkpoint_of(writers: dict[str, Writer], cfg: Config, controller: StageController, monitor: Monitor,
                   initial_height: float, ident: dict[str, str]) -> Checkpoints:
    """The run's checkpoint writer, tracking the controller, the monitor, the config, the start height and
    the run's identity (fingerprint and run id)."""
    checkpoint: Checkpoints = writers[CHECKPOINT_WRITER]  # type: ignore[assignment]
    extra = {"writers": {name: dict(p) for name, p in cfg.output.writers.items()},
             "initial_height": initial_height, **ident}
    checkpoint.track(controller, monitor, config=cfg, extra=extra)
    return checkpoint


def _owned(writers: dict[str, Writer]) -> list[str]:
    """What a run makes in its folder, checkpoints first (so a kill while replacing never leaves a folder
    that resumes the replaced run), then ``run.json``, then every other writer's files."""
    first = writers[CHECKPOINT_WRITER].files() if CHECKPOINT_WRITER in writers else ()
    rest = [f for name, w in writers.items() if name != CHECKPOINT_WRITER for f in w.files()]
    return [*first, RUN_JSON, *rest]


def _describe(out: Path) -> str:
    try:
        info = read_run_json(out / RUN_JSON)
        return f" (status {info.get('status', '?')}, step {info.get('steps', '?')})"
    except (OSError, ValueError, AttributeError):
        return ""


def run(cfg: Config, out_dir: str | Path | None = None, *, progress: bool = True,
        echo: Callable[[str], None] | None = None, max_steps: int | None = None, overwrite: bool = False,
        force: bool = False, out_key: str | None = None) -> RunResult:
    """Run the configured compaction, writing everything into ``out_dir``.

    Raises :class:`~hedgehog.errors.SimulationError` after writing the outputs when a
    particle left the die (docs/model.md §5: an error, not a result), a run-time guard
    failed (:mod:`hedgehog.guards`; a checkpoint of the last good state is saved) or the run
    failed. A checkpoint (``checkpoint.npz``, docs/reliability.md) is written at the start,
    every ``output.checkpoint_period`` steps or ``output.checkpoint_interval`` seconds, at
    every stage end and when the run stops; on SIGINT/SIGTERM the run stops after the current
    step, writes it, completes the outputs, figures and ``run.json`` (status ``failed``) and
    raises :class:`Interrupted`.
    ``max_steps`` stops the run after that many steps (continue it with :func:`resume`).

    The folder is locked for the run (:class:`~hedgehog.errors.RunFolderError` if another run
    holds it). A folder that holds an earlier run's outputs is refused unless ``overwrite``,
    which moves them aside (and deletes them) before the first write. ``force`` runs a
    config whose memory estimate exceeds the memory available
    (:func:`~hedgehog.runner.resources.check_memory`). A write that fails (a full disk)
    raises :class:`~hedgehog.errors.OutputError` after the outputs are completed as far as
    they can be. ``out_key`` names the folder in messages (``--out``, ``output.dir``).
    """
    if not isinstance(cfg, Config):
        raise ValidationError("cfg", f"must be a hedgehog.config.Config (from load_config), got "
                                     f"{type(cfg).__name__}")
    _check_steps("max_steps", max_steps)
    _check_flag("overwrite", overwrite)
    _check_flag("force", force)
    if out_dir is not None and (isinstance(out_dir, bytes) or not isinstance(out_dir, str | os.PathLike)):
        raise OutputError(out_key or "out_dir", f"must be a folder path (a str or pathlib.Path), got "
                                                f"{type(out_dir).__name__}")
    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    label = out_key or ("out_dir" if out_dir is not None else ("output.dir" if cfg.output.dir else "output"))
    started = now()
    clock = time.perf_counter()
    writers = make_writers(cfg)
    check_memory(cfg, force=force)
    with RunFolder.claim(out, label) as folder:
        earlier = folder.earlier_outputs(_owned(writers))
        if earlier and not overwrite:
            status = _describe(out)
            again = "" if "finished" in status else f"continue it with `hedgehog resume {out}`, "
            names = ", ".join(p.name for p in earlier[:4]) + (", ..." if len(earlier) > 4 else "")
            raise RunFolderError(f"{label} {out}", f"holds the outputs of an earlier run{status}: {names}",
                                 suggestion=f"{again}replace it with --overwrite (overwrite=True), or give "
                                            "another folder")
        sim = _build(cfg, force)
        controller = StageController(cfg.die.stages)
        monitor = Monitor()
        ident = {"fingerprint": fingerprint(cfg.document, sim.n_particles), "run_id": uuid.uuid4().hex}
        try:
            folder.replace(earlier)
            for w in writers.values():
                w.open(sim, out)
            info = start_info(cfg, sim, writers, started)
            info.update(owner=_owner(), **ident)
            write_run_json(out / RUN_JSON, info)
        except OSError as exc:
            raise _output_error(exc, out, None) from None
        initial_height = measures.punch_position(sim)
        controller.start(sim)
        return _execute(cfg, sim, controller, monitor, folder, writers, info, initial_height, clock, ident,
                        stop_at=max_steps, progress=progress, echo=echo, fresh=True)


def _build(cfg: Config, force: bool) -> Simulation:
    try:
        return build_simulation(cfg, force=force)
    except MemoryError:
        raise ResourceError("particles.count", "the simulation does not fit in memory (placing the particles "
                                               "ran out of memory)",
                            suggestion="run fewer particles or spikes, or on a larger machine") from None


def _read_info(out: Path) -> tuple[dict[str, Any] | None, str]:
    """``run.json`` of ``out`` and, when it cannot be used, what is wrong with it."""
    path = out / RUN_JSON
    if not path.exists():
        return None, "is missing"
    try:
        info = read_run_json(path)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        return None, f"cannot be read ({exc.__class__.__name__}: {str(exc)[:80]})"
    if not isinstance(info, dict):
        return None, "is not a JSON object"
    return info, ""


def _belongs(ck: ckpt.Checkpoint, info: dict[str, Any] | None) -> str:
    """Why the checkpoint is not of the run ``run.json`` describes ("" when it is, or there is no "
                                                                     "run.json)."""
    fp = ck.meta.get("fingerprint")
    if not fp:
        return ("holds no run fingerprint (it was written by an earlier hedgehog or not by a run), "
                "so it cannot "
                "be told to belong to this folder's run")
    if info is None:
        return ""
    if info.get("fingerprint") != fp:
        return (f"belongs to another run: its config and particle count have the fingerprint {fp} "
                f"({int(ck.arrays['state.center'].shape[0])} particles), this folder's run.json "
                f"{info.get('fingerprint')!r} ({info.get('n_particles', '?')} particles)")
    if info.get("run_id") != ck.meta.get("run_id"):
        return (f"belongs to another run of the same config (run id {ck.meta.get('run_id')}, this folder's "
                f"run.json {info.get('run_id')})")
    return ""


def _refuse_foreign(path: Path, why: str, out: Path, info: dict[str, Any] | None, previous: bool) -> None:
    hint = "run the config afresh into the folder (hedgehog run CONFIG --out DIR --overwrite)"
    prev = ckpt.previous_path(path)
    if not previous and prev.exists():
        try:
            if not _belongs(ckpt.load(prev, _check_previous=False), info):
                hint = (f"resume from the previous checkpoint, which belongs to the run: `hedgehog resume "
                        f"{out} --previous`")
        except CheckpointError:
            pass
    raise CheckpointError(str(path), f"{why}; refusing to resume from it", suggestion=hint)


def resume(out_dir: str | Path, *, steps: int | None = None, previous: bool = False, repair: bool = False,
           progress: bool = True, echo: Callable[[str], None] | None = None,
           force: bool = False) -> RunResult:
    """Continue the run in ``out_dir`` from its checkpoint (``checkpoint.prev.npz`` with ``previous``).

    The state, stages and diagnostics continue exactly where the checkpoint left them
    (docs/reliability.md); every writer continues its files after the checkpoint's step
    (:meth:`~hedgehog.writers.Writer.resume`), so ``history.csv`` and the frames have no gap
    and no duplicate. ``steps`` limits the number of further steps. Refused, with
    :class:`~hedgehog.errors.CheckpointError` naming the file: a truncated or corrupted
    checkpoint (offering the previous one) and a checkpoint of another run than the
    folder's ``run.json``. Refused with :class:`~hedgehog.errors.RunFolderError`: a folder
    whose files a writer cannot continue (:meth:`~hedgehog.writers.Writer.check`: a damaged
    ``history.csv`` or a ``.pvd``, missing lines or frames, a missing ``run.json``),
    unless ``repair``, which repairs them first (:meth:`~hedgehog.writers.Writer.repair`).
    A finished run is left exactly as it is.
    """
    if isinstance(out_dir, bytes) or not isinstance(out_dir, str | os.PathLike):
        raise ValidationError("DIR", f"must be a run folder path, got {type(out_dir).__name__}")
    out = Path(out_dir)
    if not out.is_dir():
        raise ValidationError("DIR", f"{out} is not a directory (give a run's output folder)")
    _check_steps("steps", steps)
    for name, flag in (("previous", previous), ("repair", repair), ("force", force)):
        _check_flag(name, flag)
    clock = time.perf_counter()
    with RunFolder.claim(out, "DIR", create=False) as folder:
        path = ckpt.find(out, previous=previous)
        ck = ckpt.load(path)
        info, info_problem = _read_info(out)
        why = _belongs(ck, info)
        if why:
            _refuse_foreign(path, why, out, info, previous)
        check_memory(ck.config(), force=force, what="the resume")
        cfg, sim, controller, monitor = ckpt.restore(ck, force=force)
        step = sim.timestep
        initial_height = float(ck.meta.get("initial_height", measures.punch_position(sim)))
        ident = {"fingerprint": str(ck.meta["fingerprint"]), "run_id": str(ck.meta.get("run_id", ""))}
        writers = make_writers(cfg)
        try:
            for w in writers.values():
                w.open(sim, out)
            found = {name: w.check(step) for name, w in writers.items()}
        except OSError as exc:
            raise _output_error(exc, out, None) from None
        damage = [d for ds in found.values() for d in ds]
        if info_problem:
            damage.insert(0, Damage(out / RUN_JSON, info_problem, "rewrites it from the checkpoint"))
        if damage and not repair:
            _refuse_damaged(out, step, damage, previous)
        try:
            if damage:
                for name, w in writers.items():
                    if found[name]:
                        w.repair(step)
                if echo is not None:
                    for d in damage:
                        echo(f"repaired {d}: {d.repair}")
            if controller.finished and not previous:
                return _finished(cfg, sim, controller, monitor, folder, writers, info, ident, damage,
                                 initial_height, time.perf_counter() - clock, echo)
            if previous and (out / ckpt.CHECKPOINT).exists():
                # The skipped (possibly damaged) checkpoint is set aside: it never becomes the previous one.
                os.replace(out / ckpt.CHECKPOINT, out / SKIPPED)
            for w in writers.values():
                w.resume(step)
            if info is None:
                info = start_info(cfg, sim, writers, now())
                info.update(ident)
                info["repaired"] = [str(d) for d in damage]
            info.setdefault("config", cfg.to_dict())
            info["status"] = "running"
            info["owner"] = _owner()
            info.setdefault("resumed", []).append({"at": now(), "step": step, "checkpoint": ck.path.name})
            write_run_json(out / RUN_JSON, info)
        except OSError as exc:
            raise _output_error(exc, out, None) from None
        stop_at = step + steps if steps is not None else None
        return _execute(cfg, sim, controller, monitor, folder, writers, info, initial_height, clock, ident,
                        stop_at=stop_at, progress=progress, echo=echo, fresh=False)


def _finished(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, folder: RunFolder,
              writers: dict[str, Writer], info: dict[str, Any] | None, ident: dict[str, str],
              damage: list[Damage], initial_height: float, wall: float,
              echo: Callable[[str], None] | None) -> RunResult:
    """The resume of a finished run: nothing runs; nothing changes unless ``damage`` was just repaired
    (then a missing ``run.json`` is rewritten from the checkpoint)."""
    out = folder.path
    kept = [p for p in folder.earlier_outputs(_owned(writers)) if p.is_file()]
    result = _report(cfg, sim, controller, monitor, out, [], initial_height, wall, None, outputs=kept)
    if info is None and damage:
        info = start_info(cfg, sim, writers, now())
        info.update(ident, repaired=[str(d) for d in damage])
        info.update(end_info(sim, controller, result.diagnostics, wall, None))
        write_run_json(out / RUN_JSON, info)
    if echo is not None:
        echo(f"{out}: the run is finished (step {sim.timestep}); nothing to resume, "
             + ("its files are repaired" if damage else "nothing changed"))
    return result


def _refuse_damaged(out: Path, step: int, damage: list[Damage], previous: bool) -> None:
    more = f"; and {len(damage) - 4} more" if len(damage) > 4 else ""
    listed = "; ".join(str(d) for d in damage[:4]) + more
    does = "; ".join(f"{d.path.name}: {d.repair}" for d in damage[:3])
    hint = f"`hedgehog resume {out} --repair` {does}"
    if not previous and (out / ckpt.PREVIOUS).exists():
        hint += f"; or `--previous` resumes from the checkpoint before step {step}"
    raise RunFolderError(str(out), f"cannot be resumed at step {step} as it is: {listed}", suggestion=hint)


def _execute(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, folder: RunFolder,
             writers: dict[str, Writer], info: dict[str, Any], initial_height: float, clock: float,
             ident: dict[str, str], *, stop_at: int | None, progress: bool,
             echo: Callable[[str], None] | None, fresh: bool) -> RunResult:
    """The step loop with signal handling: SIGINT and SIGTERM set a flag until the outputs are complete.

    A ``fresh`` run first writes its initial state with every writer (the checkpoint last, as
    after every step, so that a checkpoint at step ``k`` means every writer has recorded
    step ``k``; the final out-of-period lines and frames, too, come before the final
    checkpoint). In the loop the run stops after the current step (and writes a checkpoint);
    later the outputs are finished first. A second signal stops at once.
    """
    checkpoint = _checkpoint_of(writers, cfg, controller, monitor, initial_height, ident)
    flag = StopFlag()
    old_handlers = flag.install()
    try:
        result = _execute_steps(cfg, sim, controller, monitor, folder, writers, checkpoint, info,
                                initial_height, clock, flag, stop_at=stop_at, progress=progress, echo=echo,
                                fresh=fresh)
    finally:
        StopFlag.restore(old_handlers)
    if flag.signum is not None:
        raise Interrupted(flag.signum)
    return result


def _execute_steps(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor,
                   folder: RunFolder, writers: dict[str, Writer], checkpoint: Checkpoints,
                   info: dict[str, Any], initial_height: float, clock: float, flag: StopFlag, *,
                   stop_at: int | None, progress: bool, echo: Callable[[str], None] | None,
                   fresh: bool) -> RunResult:
    """The steps and their callbacks, the final writes, the failure handling; then the report."""
    out = folder.path
    others = [w for w in writers.values() if w is not checkpoint]
    stopper = Stopper(stop_at, flag, sim.timestep)
    snapshots = Snapshots(cfg.guards.snapshot_period, lambda: ckpt.capture(sim, controller, monitor))
    guard = [Guard(cfg.guards.max_indentation)] if cfg.guards.enabled else []
    bar = Progress(sim, cfg, controller, progress)
    callbacks: list[Callback | Callable[[Simulation], Any]] = [
        *guard, *(w for w in others if w.period), monitor, controller,
        StageEnds(controller, checkpoint),
        *([PeriodicCheckpoint(controller, checkpoint)] if checkpoint.period or checkpoint.interval else []),
        snapshots,
        *([bar] if progress else []), stopper]
    error: str | None = None
    failure: HedgehogError | None = None
    interrupted: int | None = None
    try:
        if fresh:
            for w in (*others, checkpoint):
                w.write(sim)
        remaining = controller.max_steps if not controller.finished else 0
        if stop_at is not None:
            remaining = max(0, min(remaining, stop_at - sim.timestep))
        if not controller.finished and remaining:
            sim.run(remaining, callbacks)
        for w in others:
            if w.period == 0 or sim.timestep % w.period != 0:
                w.write(sim)
        checkpoint.write(sim)
        if flag.signum is not None:
            interrupted = flag.signum
            error = f"interrupted by signal {flag.signum} at step {sim.timestep}; checkpoint saved, " \
                    f"continue with `hedgehog resume {out}`"
            controller.abort(sim, "interrupted")
        elif not controller.finished:
            controller.abort(sim, "particle left the die" if len(monitor.escaped) else "stopped")
    except (HedgehogError, OSError, MemoryError) as exc:
        failure = _as_failure(exc, out, sim.timestep)
        error = str(failure)
        good = stopper.last_complete
        saved = _save_last_good(sim, controller, monitor, snapshots.snapshot, good, checkpoint)
        if saved:
            error += f"; the last good state (step {good}) is saved in {out / ckpt.CHECKPOINT}"
        elif checkpoint.last_saved >= 0:
            error += f"; the last checkpoint (step {checkpoint.last_saved}) is in {out / ckpt.CHECKPOINT}"
        controller.abort(sim, f"error: {failure}")
    except KeyboardInterrupt:
        interrupted = 0
        error = f"interrupted at step {sim.timestep}"
        controller.abort(sim, "interrupted")
    finally:
        bar.close()
        for name, w in writers.items():
            try:
                w.close()
            except (HedgehogError, OSError, MemoryError, ValueError, SyntaxError) as exc:
                why = f"could not finish its files: {type(exc).__name__}: {exc}"
                late = (OutputError(f"output.{name}", why) if isinstance(exc, ValueError | SyntaxError)
                        else _as_failure(exc, out, None))
                if error is None:
                    failure, error = late, str(late)
                else:
                    error += f"; and {late}"
    if len(monitor.escaped) and error is None:
        error = (f"{len(monitor.escaped)} particle(s) left the die at step {monitor.escaped_step} "
                 f"(first: particle {int(monitor.escaped[0])}); the run is invalid")
    wall = time.perf_counter() - clock
    result = _report(cfg, sim, controller, monitor, out, list(writers.values()), initial_height, wall, error)
    info.update(end_info(sim, controller, result.diagnostics, wall, error))
    info.pop("owner", None)
    if not _write_info(folder, info):
        result.error = error = (error or "the run ended") + f"; {out / RUN_JSON} could not be updated"
        if failure is None:
            failure = OutputError(str(out / RUN_JSON), "could not be updated at the end of the run")
    if echo is not None:
        echo(result.summary())
    if interrupted == 0:
        raise KeyboardInterrupt
    if interrupted is not None:
        raise Interrupted(interrupted)
    if error:
        if isinstance(failure, GuardError):
            raise GuardError(error, failure.suggestion, failure.step)
        if isinstance(failure, OutputError | ResourceError):
            failure.args = (error,)
            raise failure
        raise SimulationError(error)
    return result


def _as_failure(exc: BaseException, out: Path, step: int | None) -> HedgehogError:
    if isinstance(exc, HedgehogError):
        return exc
    if isinstance(exc, OSError):
        return _output_error(exc, out, step)
    return ResourceError("memory", f"the run ran out of memory at step {step}",
                         suggestion="run fewer particles or spikes, or on a larger machine")


def _write_info(folder: RunFolder, info: dict[str, Any]) -> bool:
    """Write the final ``run.json``; on a full disk free the reserve and try again. Whether it was written."""
    for attempt in range(2):
        try:
            write_run_json(folder.path / RUN_JSON, info)
            return True
        except OSError:
            if attempt == 0 and not folder.free_reserve():
                return False
    return False


def _report(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, out: Path,
            writers: list[Writer], initial_height: float, wall: float, error: str | None, *,
            outputs: list[Path] | None = None) -> RunResult:
    v = cfg.compact_velocity or 0.0
    diag = summarize(sim, monitor, controller.records, v, initial_height, background=controller.background)
    files = outputs if outputs is not None else [p for w in writers for p in w.outputs()]
    return RunResult(out_dir=out, config=cfg, sim=sim, stages=controller.records, diagnostics=diag,
                     outputs=files, wall_clock=wall, error=error)


def _save_last_good(sim: Simulation, controller: StageController, monitor: Monitor, snapshot: Any,
                    good: int, checkpoint: Checkpoints) -> bool:
    """Replay from the in-memory ``snapshot`` to step ``good`` (deterministic) and checkpoint it.

    Returns False when there is no snapshot at or before ``good``, or the replay or the
    write fails (a full disk).
    """
    if snapshot is None:
        return False
    start = int(snapshot[0]["state.timestep"])
    if start > good:
        return False
    try:
        ckpt.restore_snapshot(snapshot, sim, controller, monitor)
        if good > start:
            sim.run(good - start, [monitor, controller])
        if sim.timestep != good:
            return False
        checkpoint.write(sim)
    except (HedgehogError, FloatingPointError, ValueError, OSError, MemoryError):
        return False
    return True
