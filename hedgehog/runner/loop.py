"""The run loop: :func:`run` a config into a folder, :func:`resume` a run from its checkpoint.

Both drive the writers of ``cfg.output.writers`` through the protocol of
:mod:`hedgehog.writers` and step the simulation with, in this order after every step:
the guard, the writers, the diagnostics monitor, the stage controller, the checkpoint at a
stage end, the periodic checkpoint, the in-memory snapshot, the progress bar and the
stopper. The checkpoint comes after the controller and the monitor, so that it holds
their state after the step; the writers come before the controller, so that a line
written at the step a stage ends still names that stage.

Reliability (``docs/reliability.md``): checkpoints every ``output.checkpoint_period``
steps, at stage ends, at the end and on SIGINT/SIGTERM; :func:`resume` continues a run
exactly; the per-step :class:`~hedgehog.guards.Guard` stops a run that blew up, and the
last good state is replayed from the latest snapshot and saved.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hedgehog import measures
from hedgehog.config import Config
from hedgehog.diagnostics import Monitor, summarize
from hedgehog.errors import HedgehogError, SimulationError, ValidationError
from hedgehog.guards import Guard, GuardError
from hedgehog.io import checkpoint as ckpt
from hedgehog.io.runinfo import read_run_json, write_run_json
from hedgehog.runner.build import build_simulation, default_out_dir, make_writers
from hedgehog.runner.callbacks import Interrupted, Progress, Snapshots, StageEnds, StopFlag, Stopper
from hedgehog.runner.report import RunResult, end_info, now, start_info
from hedgehog.simulation import Simulation
from hedgehog.stages import StageController
from hedgehog.writers import Writer
from hedgehog.writers.checkpoint import Checkpoints

#: Where ``resume(previous=True)`` sets the checkpoint it skipped aside.
SKIPPED = "checkpoint.skipped.npz"
#: The writer every run attaches (docs/reliability.md).
CHECKPOINT_WRITER = "checkpoint"


def _check_steps(name: str, value: int | None) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ValidationError(name, f"must be an integer >= 0, got {value!r}")


def _checkpoint_of(writers: dict[str, Writer], cfg: Config, controller: StageController, monitor: Monitor,
                   initial_height: float) -> Checkpoints:
    """The run's checkpoint writer, tracking the controller, the monitor, the config and the start height."""
    checkpoint: Checkpoints = writers[CHECKPOINT_WRITER]  # type: ignore[assignment]
    extra = {"writers": {name: dict(p) for name, p in cfg.output.writers.items()},
             "initial_height": initial_height}
    checkpoint.track(controller, monitor, config=cfg, extra=extra)
    return checkpoint


def run(cfg: Config, out_dir: str | Path | None = None, *, progress: bool = True,
        echo: Callable[[str], None] | None = None, max_steps: int | None = None) -> RunResult:
    """Run the configured compaction, writing everything into ``out_dir``.

    Raises :class:`~hedgehog.errors.SimulationError` after writing the outputs when a
    particle left the die (docs/model.md §5: an error, not a result), a run-time guard
    failed (:mod:`hedgehog.guards`; a checkpoint of the last good state is saved) or the run
    failed. A checkpoint (``checkpoint.npz``, docs/reliability.md) is written at the start,
    every ``output.checkpoint_period`` steps, at every stage end and when the run stops; on
    SIGINT/SIGTERM the run stops after the current step, writes it, completes the outputs,
    figures and ``run.json`` (status ``failed``) and raises :class:`Interrupted`.
    ``max_steps`` stops the run after that many steps (continue it with :func:`resume`).
    """
    _check_steps("max_steps", max_steps)
    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    started = now()
    clock = time.perf_counter()
    sim = build_simulation(cfg)
    out.mkdir(parents=True, exist_ok=True)
    controller = StageController(cfg.die.stages)
    monitor = Monitor()
    writers = make_writers(cfg)
    for w in writers.values():
        w.open(sim, out)
    info = start_info(cfg, sim, writers, started)
    write_run_json(out / "run.json", info)
    initial_height = measures.punch_position(sim)
    controller.start(sim)
    return _execute(cfg, sim, controller, monitor, out, writers, info, initial_height, clock,
                    stop_at=max_steps, progress=progress, echo=echo, fresh=True)


def resume(out_dir: str | Path, *, steps: int | None = None, previous: bool = False, progress: bool = True,
           echo: Callable[[str], None] | None = None) -> RunResult:
    """Continue the run in ``out_dir`` from its checkpoint (``checkpoint.prev.npz`` with ``previous``).

    The state, stages and diagnostics continue exactly where the checkpoint left them
    (docs/reliability.md); every writer continues its files after the checkpoint's step
    (:meth:`~hedgehog.writers.Writer.resume`), so ``history.csv`` and the frames have no gap
    and no duplicate. ``steps`` limits the number of further steps. A truncated or
    corrupted checkpoint raises :class:`~hedgehog.errors.CheckpointError` naming the file
    (and offering the previous one).
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise ValidationError("DIR", f"{out} is not a directory (give a run's output folder)")
    _check_steps("steps", steps)
    clock = time.perf_counter()
    ck = ckpt.load(ckpt.find(out, previous=previous))
    cfg, sim, controller, monitor = ckpt.restore(ck)
    if previous and (out / ckpt.CHECKPOINT).exists():
        # Set the skipped (possibly damaged) checkpoint aside, so that it never becomes the previous one.
        os.replace(out / ckpt.CHECKPOINT, out / SKIPPED)
    writers = make_writers(cfg)
    for w in writers.values():
        w.open(sim, out)
        w.resume(sim.timestep)
    run_json = out / "run.json"
    try:
        info = read_run_json(run_json) if run_json.exists() else {}
    except (OSError, ValueError):
        info = {}
    info.setdefault("config", cfg.to_dict())
    info["status"] = "running"
    info.setdefault("resumed", []).append({"at": now(), "step": sim.timestep, "checkpoint": ck.path.name})
    write_run_json(run_json, info)
    initial_height = float(ck.meta.get("initial_height", measures.punch_position(sim)))
    stop_at = sim.timestep + steps if steps is not None else None
    return _execute(cfg, sim, controller, monitor, out, writers, info, initial_height, clock,
                    stop_at=stop_at, progress=progress, echo=echo, fresh=False)


def _execute(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, out: Path,
             writers: dict[str, Writer], info: dict[str, Any], initial_height: float, clock: float, *,
             stop_at: int | None, progress: bool, echo: Callable[[str], None] | None,
             fresh: bool) -> RunResult:
    """The step loop with signal handling: SIGINT and SIGTERM set a flag until the outputs are complete.

    A ``fresh`` run first writes its initial state with every writer (the checkpoint first,
    which replaces an earlier run's). In the loop the run stops after the current step (and
    writes a checkpoint); later the outputs are finished first. A second signal stops at once.
    """
    checkpoint = _checkpoint_of(writers, cfg, controller, monitor, initial_height)
    if fresh:
        for w in (checkpoint, *(w for w in writers.values() if w is not checkpoint)):
            w.write(sim)
    flag = StopFlag()
    old_handlers = flag.install()
    try:
        result = _execute_steps(cfg, sim, controller, monitor, out, writers, checkpoint, info,
                                initial_height, clock, flag, stop_at=stop_at, progress=progress, echo=echo)
    finally:
        StopFlag.restore(old_handlers)
    if flag.signum is not None:
        raise Interrupted(flag.signum)
    return result


def _execute_steps(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, out: Path,
                   writers: dict[str, Writer], checkpoint: Checkpoints, info: dict[str, Any],
                   initial_height: float, clock: float, flag: StopFlag, *, stop_at: int | None,
                   progress: bool, echo: Callable[[str], None] | None) -> RunResult:
    """The steps and their callbacks, the final writes, the failure handling; then the report."""
    others = [w for w in writers.values() if w is not checkpoint]
    stopper = Stopper(stop_at, flag, sim.timestep)
    snapshots = Snapshots(cfg.guards.snapshot_period, lambda: ckpt.capture(sim, controller, monitor))
    guard = [Guard(cfg.guards.max_indentation)] if cfg.guards.enabled else []
    bar = Progress(sim, cfg, controller, progress)
    callbacks = [*guard, *(w for w in others if w.period), monitor, controller,
                 StageEnds(controller, checkpoint), *([checkpoint] if checkpoint.period else []), snapshots,
                 *([bar] if progress else []), stopper]
    error: str | None = None
    failure: HedgehogError | None = None
    interrupted: int | None = None
    try:
        remaining = controller.max_steps if not controller.finished else 0
        if stop_at is not None:
            remaining = max(0, min(remaining, stop_at - sim.timestep))
        if not controller.finished and remaining:
            sim.run(remaining, callbacks)
        checkpoint.write(sim)
        if flag.signum is not None:
            interrupted = flag.signum
            error = f"interrupted by signal {flag.signum} at step {sim.timestep}; checkpoint saved, " \
                    f"continue with `hedgehog resume {out}`"
            controller.abort(sim, "interrupted")
        elif not controller.finished:
            controller.abort(sim, "particle left the die" if len(monitor.escaped) else "stopped")
        for w in others:
            if w.period == 0 or sim.timestep % w.period != 0:
                w.write(sim)
    except HedgehogError as exc:
        failure = exc
        error = str(exc)
        good = stopper.last_complete
        if _save_last_good(sim, controller, monitor, snapshots.snapshot, good, checkpoint):
            error += f"; the last good state (step {good}) is saved in {out / ckpt.CHECKPOINT}"
        controller.abort(sim, f"error: {exc}")
    except KeyboardInterrupt:
        interrupted = 0
        error = f"interrupted at step {sim.timestep}"
        controller.abort(sim, "interrupted")
    finally:
        bar.close()
        for w in writers.values():
            w.close()
    if len(monitor.escaped) and error is None:
        error = (f"{len(monitor.escaped)} particle(s) left the die at step {monitor.escaped_step} "
                 f"(first: particle {int(monitor.escaped[0])}); the run is invalid")
    v = cfg.compact_velocity or 0.0
    diag = summarize(sim, monitor, controller.records, v, initial_height, background=controller.background)
    wall = time.perf_counter() - clock
    info.update(end_info(sim, controller, diag, wall, error))
    write_run_json(out / "run.json", info)
    outputs = [p for w in writers.values() for p in w.outputs()]
    result = RunResult(out_dir=out, config=cfg, sim=sim, stages=controller.records, diagnostics=diag,
                       outputs=outputs, wall_clock=wall, error=error)
    if echo is not None:
        echo(result.summary())
    if interrupted == 0:
        raise KeyboardInterrupt
    if interrupted is not None:
        raise Interrupted(interrupted)
    if error:
        if isinstance(failure, GuardError):
            raise GuardError(error, failure.suggestion, failure.step)
        raise SimulationError(error)
    return result


def _save_last_good(sim: Simulation, controller: StageController, monitor: Monitor, snapshot: Any,
                    good: int, checkpoint: Checkpoints) -> bool:
    """Replay from the in-memory ``snapshot`` to step ``good`` (deterministic) and checkpoint it.

    Returns False when there is no snapshot at or before ``good`` or the replay fails.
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
    except (HedgehogError, FloatingPointError, ValueError):
        return False
    return True
