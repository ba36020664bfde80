"""Run a die compaction from a :class:`~hedgehog.config.Config`: build, write, report.

:func:`build_simulation` places the particles and builds the
:class:`~hedgehog.simulation.Simulation`; :func:`run` attaches the output writers
(VTK frames + ``frames.pvd``, ``history.csv``), the stage controller and the
diagnostics monitor, shows a tqdm progress bar (steps, stage, relative density,
punch force, ETA), writes ``run.json`` (the resolved config, seed, versions, start
and end times, stages with wall-clock times, diagnostics) and the figures, and
returns a :class:`RunResult` whose :meth:`~RunResult.summary` is what ``hedgehog run`` prints.

Reliability (``docs/reliability.md``): checkpoints (:mod:`hedgehog.io.checkpoint`) every
``output.checkpoint_period`` steps, at stage ends, at the end and on SIGINT/SIGTERM;
:func:`resume` continues a run exactly; the per-step :class:`~hedgehog.guards.Guard`
stops a run that blew up and saves its last good state.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from hedgehog import measures
from hedgehog.builder import SimulationBuilder
from hedgehog.config import Config
from hedgehog.diagnostics import Monitor, Summary, summarize
from hedgehog.errors import ConfigError, HedgehogError, SimulationError, ValidationError
from hedgehog.placement import particles_from_config
from hedgehog.simulation import Simulation
from hedgehog.stages import StageController, StageRecord
from hedgehog.walls import Die

#: Where ``resume(previous=True)`` sets the checkpoint it skipped aside.
SKIPPED = "checkpoint.skipped.npz"


def build_simulation(cfg: Config) -> Simulation:
    """Place the particles and build the simulation (punch at rest; the stages move it)."""
    particles, height = particles_from_config(cfg)
    try:
        b = (SimulationBuilder().add_particles(particles).add_die(Die(cfg.die.width, height))
             .integrator(cfg.integrator.name, **cfg.integrator_params())
             .broad_phase(cfg.broad_phase.name, **dict(cfg.broad_phase.params))
             .constraint(cfg.constraint.name, **dict(cfg.constraint.params))
             .metadata(stage="", config=cfg.source or ""))
        return b.build()
    except ValidationError as exc:
        if exc.field.startswith("particle[") and cfg.particles.explicit is not None:
            message = str(exc)[len(exc.field) + 2:]
            raise ConfigError("particles.list[" + exc.field[len("particle["):], message) from None
        raise


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def default_out_dir(cfg: Config) -> Path:
    """``output.dir`` if set, else ``<config stem>_out`` in the current directory."""
    if cfg.output.dir:
        return Path(cfg.output.dir)
    stem = Path(cfg.source).stem if cfg.source else "hedgehog"
    return Path(f"{stem}_out")


def _estimate_steps(sim: Simulation, cfg: Config, controller: StageController) -> int | None:
    """Rough number of steps left (for the progress bar's ETA); None when unknown."""
    k = max(controller.index, 0)
    total = 0
    dt = sim.dt
    height = measures.punch_position(sim)
    width = cfg.die.width
    area = measures.total_area(sim)
    for i, st in enumerate(controller.stages[k:], start=k):
        done = sim.timestep - controller.records[-1].start_step if i == k and controller.records else 0
        if st.kind == "compact":
            if st.until_density is None:
                return None
            target = area / (st.until_density * width)
            n = max(0.0, height - target) / (float(st.velocity) * dt)  # type: ignore[arg-type]
            height = min(height, target)
            total += int(min(n + done, st.max_steps) - done)
        elif st.kind == "hold":
            n = st.steps if st.steps is not None else float(st.duration) / dt  # type: ignore[arg-type]
            total += max(0, int(n) - done)
        else:
            eps_y = min(float(np.min(g.law.yield_stress / g.law.E)) for g in sim.groups)
            n = 2.0 * eps_y * height / (float(st.velocity) * dt) + st.settle_steps  # type: ignore[arg-type]
            total += max(0, int(n) - done)
    return sim.timestep + total


class _Progress:
    """Callback that updates a tqdm bar every ``period`` steps."""

    def __init__(self, sim: Simulation, cfg: Config, controller: StageController, enabled: bool) -> None:
        from tqdm.auto import tqdm

        self.period = cfg.output.progress_period
        self.cfg = cfg
        self.controller = controller
        self._stage = -1
        self.bar = tqdm(total=_estimate_steps(sim, cfg, controller), unit="step", disable=not enabled,
                        dynamic_ncols=True, leave=True, desc="hedgehog")

    def __call__(self, sim: Simulation) -> None:
        if self.bar.disable:
            return
        if self.controller.index != self._stage:
            self._stage = self.controller.index
            est = _estimate_steps(sim, self.cfg, self.controller)
            self.bar.total = est
        if self.bar.total is not None and sim.timestep > self.bar.total:
            self.bar.total = sim.timestep
        self.bar.update(sim.timestep - self.bar.n)
        self.bar.set_postfix(stage=sim.metadata.get("stage", ""),
                             rho=f"{measures.relative_density(sim):.3f}",
                             F_punch=f"{measures.punch_force(sim):.3g}", refresh=False)

    def close(self) -> None:
        self.bar.close()


@attrs.define
class RunResult:
    """A finished (or failed) run: its folder, simulation, stages, diagnostics and files."""

    out_dir: Path
    config: Config
    sim: Simulation
    stages: list[StageRecord]
    diagnostics: Summary
    figures: list[Path]
    wall_clock: float                  #: s
    error: str | None = None

    def summary(self) -> str:
        """The end-of-run report: stages, final state, the quasi-static diagnostics, the outputs."""
        sim = self.sim
        lines = [f"hedgehog run: {sim.n_particles} particles, {sim.state.n_spikes} spikes, "
                 f"{sim.timestep} steps (dt = {sim.dt:.3g} s, t = {sim.time:.4g} s) "
                 f"in {self.wall_clock:.1f} s"]
        for r in self.stages:
            lines.append(f"  stage {r.name:<10} steps {r.start_step}-{r.end_step}: {r.reason or 'running'}; "
                         f"relative density {_f(r.end_relative_density)}, "
                         f"punch force {_f(r.end_punch_force)} N/m ({r.wall_clock:.1f} s)")
        lines.append(f"  final: relative density {measures.relative_density(sim):.4g}, area ratio "
                     f"{measures.area_ratio(sim):.4g}, punch force {measures.punch_force(sim):.4g} N/m")
        lines.append(self.diagnostics.format())
        lines.append(f"output: {self.out_dir}")
        if (self.out_dir / "frames.pvd").exists():
            lines.append(f"  ParaView: open {self.out_dir / 'frames.pvd'}")
        for f in self.figures:
            lines.append(f"  figure: {f}")
        if self.error:
            lines.append(f"ERROR: {self.error}")
        return "\n".join(lines)


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def _provenance(sim: Simulation) -> dict[str, Any]:
    try:
        from hedgehog.plugin_info import provenance
    except ImportError:  # pragma: no cover - plugin_info is part of the package
        return {}
    out: dict[str, Any] = {"integrator": provenance(sim.integrator),
                           "broad_phase": provenance(sim.broad_phase),
                           "constraint": provenance(sim.constraint)}
    out["spike_laws"] = [provenance(g.law) for g in sim.groups]
    for key, obj in (("integrator", sim.integrator), ("broad_phase", sim.broad_phase),
                     ("constraint", sim.constraint)):
        if attrs.has(type(obj)):
            out[key]["parameters"] = {f.name: getattr(obj, f.name) for f in attrs.fields(type(obj))
                                      if f.init and not f.name.startswith("_")}
    return out


class Interrupted(KeyboardInterrupt):
    """The run stopped on SIGINT or SIGTERM after writing a checkpoint; ``signum`` is the signal."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"signal {signum}")


class _StopFlag:
    """Set by the signal handlers; checked after every step so that the stop happens between steps."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt  # a second signal: stop at once
        self.signum = signum


def _install_signals(flag: _StopFlag) -> dict[int, Any]:
    """SIGINT and SIGTERM set ``flag`` (main thread only); returns the previous handlers."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, flag.handler)
    return old


def _restore_signals(old: dict[int, Any]) -> None:
    import signal

    for sig, h in old.items():
        signal.signal(sig, h)


class _Stopper:
    """Last callback of a step: stops at a step limit or on a signal, and marks the step as complete."""

    period: int = 1

    def __init__(self, stop_at: int | None, flag: _StopFlag) -> None:
        self.stop_at = stop_at
        self.flag = flag
        self.last_complete = -1

    def __call__(self, sim: Simulation) -> bool:
        self.last_complete = sim.timestep
        return self.flag.signum is not None or (self.stop_at is not None and sim.timestep >= self.stop_at)


class _Checkpointer:
    """A checkpoint every ``every`` steps (0: never) and at every stage end; in-memory snapshots."""

    period: int = 1

    def __init__(self, every: int, snapshot_every: int, save: Callable[[], None],
                 snap: Callable[[], Any], controller: StageController) -> None:
        self.every = every
        self.snapshot_every = snapshot_every
        self.save = save
        self.snap = snap
        self.controller = controller
        self._stages = self._stage_mark()
        self.last_saved = -1
        self.snapshot = snap()

    def _stage_mark(self) -> int:
        return len(self.controller.records) + int(self.controller.finished)

    def __call__(self, sim: Simulation) -> None:
        step = sim.timestep
        mark = self._stage_mark()
        if (self.every and step % self.every == 0) or mark != self._stages:
            self._stages = mark
            self.save()
            self.last_saved = step
        if step % self.snapshot_every == 0:
            self.snapshot = self.snap()


def _writers(cfg: Config, out: Path, sim: Simulation, resume_step: int | None = None) -> list[Any]:
    """The VTK and history writers; with ``resume_step`` they continue the folder's files after that step.

    Lines and frames after the checkpoint's step, and the out-of-period final line and frame a
    stopped run wrote at that step, are dropped, so the continued files have no gap and no duplicate.
    """
    import re

    from hedgehog.io.history import HistoryWriter
    from hedgehog.io.vtk import VTKWriter, pvd_text

    writers: list[Any] = []
    if "vtk" in cfg.output.formats:
        period = cfg.output.frame_period
        compression = None if cfg.output.vtk_compression == "none" else cfg.output.vtk_compression
        vw = VTKWriter(out, period, compression=compression, append=resume_step is not None)
        if resume_step is not None:
            def keep(step: int) -> bool:
                return step < resume_step or (step == resume_step and step % period == 0)  # type: ignore[operator]

            kept = []
            for t, f in vw.entries:
                m = re.search(r"frame_(\d+)\.vtu$", f)
                if m is None or keep(int(m.group(1))):
                    kept.append((t, f))
            vw.entries = kept
            listed = {f for _, f in kept}
            for f in (out / "frames").glob("frame_*.vtu"):
                m = re.search(r"frame_(\d+)\.vtu$", f.name)
                if m and not keep(int(m.group(1))) and f.relative_to(out).as_posix() not in listed:
                    f.unlink(missing_ok=True)
            from hedgehog.io.atomic import atomic_write_text

            atomic_write_text(vw.pvd_path, pvd_text(kept))
        writers.append(vw)
    if "history" in cfg.output.formats:
        period = cfg.output.history_period
        if resume_step is None:
            writers.append(HistoryWriter(out / "history.csv", period))
        else:
            keep_to = resume_step if resume_step % period == 0 else resume_step - 1
            hw = HistoryWriter(out / "history.csv", period, append=True, resume_step=keep_to)
            hw._fh = hw._open(sim)  # trim now, even if no line follows
            writers.append(hw)
    return writers


def _checkpoint_meta(cfg: Config, initial_height: float) -> dict[str, Any]:
    return {"writers": {"frame_period": cfg.output.frame_period, "history_period": cfg.output.history_period},
            "initial_height": initial_height}


def run(cfg: Config, out_dir: str | Path | None = None, *, progress: bool = True,
        echo: Callable[[str], None] | None = None, max_steps: int | None = None) -> RunResult:
    """Run the configured compaction, writing everything into ``out_dir``.

    Raises :class:`~hedgehog.errors.SimulationError` after writing the outputs when a
    particle left the die (MODEL.md section 5: an error, not a result), a run-time guard
    failed (:mod:`hedgehog.guards`; a checkpoint of the last good state is saved) or the run
    failed. A checkpoint (``checkpoint.npz``, docs/reliability.md) is written every
    ``output.checkpoint_period`` steps, at every stage end and when the run stops; on
    SIGINT/SIGTERM the run stops after the current step, writes it, completes the outputs,
    figures and ``run.json`` (status ``failed``) and raises :class:`Interrupted`.
    ``max_steps`` stops the run after that many steps (continue it with :func:`resume`).
    """
    import hedgehog
    from hedgehog.io.checkpoint import CHECKPOINT, PREVIOUS
    from hedgehog.io.runinfo import write_run_json

    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int)
                                  or max_steps < 0):
        raise ValidationError("max_steps", f"must be an integer >= 0, got {max_steps!r}")
    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    started = _now()
    clock = time.perf_counter()
    sim = build_simulation(cfg)
    out.mkdir(parents=True, exist_ok=True)
    controller = StageController(cfg.die.stages)
    monitor = Monitor()
    for stale in (out / "frames").glob("frame_*.vtu"):
        stale.unlink()
    for name in (CHECKPOINT, PREVIOUS):
        (out / name).unlink(missing_ok=True)
    writers = _writers(cfg, out, sim)
    info: dict[str, Any] = {
        "status": "running", "hedgehog_version": hedgehog.__version__, "python": platform.python_version(),
        "numpy": np.__version__, "config_file": cfg.source, "config": cfg.to_dict(),
        "seed": cfg.particles.seed, "n_particles": sim.n_particles, "n_spikes": sim.state.n_spikes,
        "die": {"width": cfg.die.width, "height": measures.punch_position(sim)},
        "started": started, "provenance": _provenance(sim),
    }
    write_run_json(out / "run.json", info)
    initial_height = measures.punch_position(sim)
    controller.start(sim)
    for w in writers:
        w(sim)
    return _execute(cfg, sim, controller, monitor, out, writers, info, initial_height, clock,
                    stop_at=max_steps, progress=progress, echo=echo)


def resume(out_dir: str | Path, *, steps: int | None = None, previous: bool = False, progress: bool = True,
           echo: Callable[[str], None] | None = None) -> RunResult:
    """Continue the run in ``out_dir`` from its checkpoint (``checkpoint.prev.npz`` with ``previous``).

    The state, stages and diagnostics continue exactly where the checkpoint left them
    (docs/reliability.md); ``history.csv`` and the frames continue without a gap or a
    duplicate. ``steps`` limits the number of further steps. A truncated or corrupted
    checkpoint raises :class:`~hedgehog.errors.CheckpointError` naming the file (and offering
    the previous one).
    """
    from hedgehog.io import checkpoint as ckpt
    from hedgehog.io.runinfo import read_run_json, write_run_json

    out = Path(out_dir)
    if not out.is_dir():
        raise ValidationError("DIR", f"{out} is not a directory (give a run's output folder)")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 0):
        raise ValidationError("steps", f"must be an integer >= 0, got {steps!r}")
    clock = time.perf_counter()
    ck = ckpt.load(ckpt.find(out, previous=previous))
    cfg, sim, controller, monitor = ckpt.restore(ck)
    if previous and (out / ckpt.CHECKPOINT).exists():
        # Set the skipped (possibly damaged) checkpoint aside, so that it never becomes the previous one.
        os.replace(out / ckpt.CHECKPOINT, out / SKIPPED)
    writers = _writers(cfg, out, sim, resume_step=sim.timestep)
    run_json = out / "run.json"
    try:
        info = read_run_json(run_json) if run_json.exists() else {}
    except (OSError, ValueError):
        info = {}
    info.setdefault("config", cfg.to_dict())
    info["status"] = "running"
    info.setdefault("resumed", []).append({"at": _now(), "step": sim.timestep, "checkpoint": ck.path.name})
    write_run_json(run_json, info)
    initial_height = float(ck.meta.get("initial_height", measures.punch_position(sim)))
    stop_at = sim.timestep + steps if steps is not None else None
    return _execute(cfg, sim, controller, monitor, out, writers, info, initial_height, clock,
                    stop_at=stop_at, progress=progress, echo=echo)


def _execute(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, out: Path,
             writers: list[Any], info: dict[str, Any], initial_height: float, clock: float, *,
             stop_at: int | None, progress: bool, echo: Callable[[str], None] | None) -> RunResult:
    """The step loop with its callbacks, checkpoints, guards and signal handling; then the outputs.

    SIGINT and SIGTERM set a flag from here until the outputs are complete: in the loop the
    run stops after the current step (and writes a checkpoint); later the outputs are
    finished first. A second signal stops at once.
    """
    flag = _StopFlag()
    old_handlers = _install_signals(flag)
    try:
        result = _execute_steps(cfg, sim, controller, monitor, out, writers, info, initial_height, clock,
                                flag, stop_at=stop_at, progress=progress, echo=echo)
    finally:
        _restore_signals(old_handlers)
    if flag.signum is not None:
        raise Interrupted(flag.signum)
    return result


def _execute_steps(cfg: Config, sim: Simulation, controller: StageController, monitor: Monitor, out: Path,
                   writers: list[Any], info: dict[str, Any], initial_height: float, clock: float,
                   flag: _StopFlag, *, stop_at: int | None, progress: bool,
                   echo: Callable[[str], None] | None) -> RunResult:
    from hedgehog.guards import Guard, GuardError
    from hedgehog.io import checkpoint as ckpt
    from hedgehog.io.runinfo import write_run_json

    meta = _checkpoint_meta(cfg, initial_height)

    def save() -> None:
        arrays, m = ckpt.capture(sim, controller, monitor, config=cfg, extra=meta)
        ckpt.write(out / ckpt.CHECKPOINT, arrays, m)

    def snap() -> Any:
        return ckpt.capture(sim, controller, monitor)

    stopper = _Stopper(stop_at, flag)
    stopper.last_complete = sim.timestep
    checkpointer = _Checkpointer(cfg.output.checkpoint_period, cfg.guards.snapshot_period, save, snap,
                                 controller)
    guard = [Guard(cfg.guards.max_indentation)] if cfg.guards.enabled else []
    bar = _Progress(sim, cfg, controller, progress)
    error: str | None = None
    failure: HedgehogError | None = None
    interrupted: int | None = None
    try:
        remaining = controller.max_steps if not controller.finished else 0
        if stop_at is not None:
            remaining = max(0, min(remaining, stop_at - sim.timestep))
        if not controller.finished and remaining:
            sim.run(remaining, [*guard, *writers, monitor, controller, checkpointer, bar, stopper])
        if checkpointer.last_saved != sim.timestep:
            save()
        if flag.signum is not None:
            interrupted = flag.signum
            error = f"interrupted by signal {flag.signum} at step {sim.timestep}; checkpoint saved, " \
                    f"continue with `hedgehog resume {out}`"
            controller.abort(sim, "interrupted")
        elif not controller.finished:
            controller.abort(sim, "particle left the die" if len(monitor.escaped) else "stopped")
        for w in writers:
            if sim.timestep % w.period != 0:
                w(sim)
    except HedgehogError as exc:
        failure = exc
        error = str(exc)
        good = stopper.last_complete
        saved = _save_last_good(sim, controller, monitor, checkpointer.snapshot, good, save)
        if saved:
            error += f"; the last good state (step {good}) is saved in {out / ckpt.CHECKPOINT}"
        controller.abort(sim, f"error: {exc}")
    except KeyboardInterrupt:
        interrupted = 0
        error = f"interrupted at step {sim.timestep}"
        controller.abort(sim, "interrupted")
    finally:
        bar.close()
        for w in writers:
            w.close()
    if len(monitor.escaped) and error is None:
        error = (f"{len(monitor.escaped)} particle(s) left the die at step {monitor.escaped_step} "
                 f"(first: particle {int(monitor.escaped[0])}); the run is invalid")
    v = cfg.compact_velocity or 0.0
    diag = summarize(sim, monitor, controller.records, v, initial_height, background=controller.background)
    figures: list[Path] = []
    if "figures" in cfg.output.formats:
        from hedgehog.plotting import plot_run

        figures = plot_run(out)
    wall = time.perf_counter() - clock
    status = "failed" if error else ("finished" if controller_done(controller) else "stopped")
    info.update(status=status, finished=_now(), wall_clock=wall,
                steps=sim.timestep, time=sim.time, error=error,
                stages=[r.to_dict() for r in controller.records],
                wall_clock_per_stage={r.name: r.wall_clock for r in controller.records},
                diagnostics=diag.to_dict(),
                final={"relative_density": measures.relative_density(sim),
                       "area_ratio": measures.area_ratio(sim), "punch_force": measures.punch_force(sim)})
    write_run_json(out / "run.json", info)
    result = RunResult(out_dir=out, config=cfg, sim=sim, stages=controller.records, diagnostics=diag,
                       figures=figures, wall_clock=wall, error=error)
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


def controller_done(controller: StageController) -> bool:
    """Whether the last stage ended by its own criterion (not stopped, aborted or interrupted)."""
    return bool(controller.records) and controller.records[-1].reason not in ("stopped", "interrupted") \
        and len(controller.records) == len(controller.stages)


def _save_last_good(sim: Simulation, controller: StageController, monitor: Monitor, snapshot: Any,
                    good: int, save: Callable[[], None]) -> bool:
    """Replay from the in-memory ``snapshot`` to step ``good`` (deterministic) and checkpoint it.

    Returns False when there is no snapshot at or before ``good`` or the replay fails.
    """
    from hedgehog.io import checkpoint as ckpt

    if snapshot is None:
        return False
    arrays = snapshot[0]
    start = int(arrays["state.timestep"])
    if start > good:
        return False
    try:
        ckpt.restore_snapshot(snapshot, sim, controller, monitor)
        if good > start:
            sim.run(good - start, [monitor, controller])
        if sim.timestep != good:
            return False
        save()
    except (HedgehogError, FloatingPointError, ValueError):
        return False
    return True
