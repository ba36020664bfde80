"""Run a die compaction from a :class:`~hedgehog.config.Config`: build, write, report.

:func:`build_simulation` places the particles and builds the
:class:`~hedgehog.simulation.Simulation`; :func:`run` attaches the output writers
(VTK frames + ``frames.pvd``, ``history.csv``), the stage controller and the
diagnostics monitor, shows a tqdm progress bar (steps, stage, relative density,
punch force, ETA), writes ``run.json`` (the resolved config, seed, versions, start
and end times, stages with wall-clock times, diagnostics) and the figures, and
returns a :class:`RunResult` whose :meth:`~RunResult.summary` is what ``hedgehog run`` prints.
"""

from __future__ import annotations

import datetime as _dt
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


def run(cfg: Config, out_dir: str | Path | None = None, *, progress: bool = True,
        echo: Callable[[str], None] | None = None) -> RunResult:
    """Run the configured compaction, writing everything into ``out_dir``.

    Raises :class:`~hedgehog.errors.SimulationError` after writing the outputs when a
    particle left the die (MODEL.md section 5: an error, not a result) or the run failed;
    on Ctrl-C the outputs, figures and ``run.json`` (status ``failed``) are completed first.
    """
    import hedgehog
    from hedgehog.io.history import HistoryWriter
    from hedgehog.io.runinfo import write_run_json
    from hedgehog.io.vtk import VTKWriter

    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    started = _now()
    clock = time.perf_counter()
    sim = build_simulation(cfg)
    out.mkdir(parents=True, exist_ok=True)
    controller = StageController(cfg.die.stages)
    monitor = Monitor()
    for stale in (out / "frames").glob("frame_*.vtu"):
        stale.unlink()
    writers: list[Any] = []
    if "vtk" in cfg.output.formats:
        writers.append(VTKWriter(out, cfg.output.frame_period))
    if "history" in cfg.output.formats:
        writers.append(HistoryWriter(out / "history.csv", cfg.output.history_period))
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
    bar = _Progress(sim, cfg, controller, progress)
    error: str | None = None
    interrupted = False
    try:
        sim.run(controller.max_steps, [*writers, monitor, controller, bar])
        if not controller.finished:
            controller.abort(sim, "particle left the die" if len(monitor.escaped) else "stopped")
        for w in writers:
            if sim.timestep % w.period != 0:
                w(sim)
    except HedgehogError as exc:
        error = str(exc)
        controller.abort(sim, f"error: {exc}")
    except KeyboardInterrupt:
        interrupted = True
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
    info.update(status="failed" if error else "finished", finished=_now(), wall_clock=wall,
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
    if interrupted:
        raise KeyboardInterrupt
    if error:
        raise SimulationError(error)
    return result
