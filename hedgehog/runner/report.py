"""What a run reports: ``run.json`` (what the run was and how it ended) and :class:`RunResult`.

``run.json`` holds the resolved config, seed, versions (of Python, numpy and the installed
hedgehog distributions), the provenance of every operation and writer, the start and end
times, the stages with their wall-clock times, the diagnostics and the final state
(``docs/output.md``). :meth:`RunResult.summary` is what ``hedgehog run`` prints.
"""

from __future__ import annotations

import datetime as _dt
import functools
import platform
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from hedgehog import measures

if TYPE_CHECKING:
    from hedgehog.config import Config
    from hedgehog.diagnostics import Summary
    from hedgehog.simulation import Simulation
    from hedgehog.stages import StageController, StageRecord
    from hedgehog.writers import Writer


def now() -> str:
    """The current UTC time, ISO 8601, to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def provenance(sim: Simulation, writers: dict[str, Writer]) -> dict[str, Any]:
    """Which plugin, distribution and version made each operation, spike law and writer of the run.

    The parameters of the attrs operations are recorded too.
    """
    from hedgehog.plugin_info import provenance as of

    out: dict[str, Any] = {}
    for key, obj in (("integrator", sim.integrator), ("broad_phase", sim.broad_phase),
                     ("constraint", sim.constraint)):
        out[key] = of(obj)
        if attrs.has(type(obj)):
            out[key]["parameters"] = {f.name: getattr(obj, f.name) for f in attrs.fields(type(obj))  # type: ignore[arg-type]
                                      if f.init and not f.name.startswith("_")}
    out["spike_laws"] = [of(g.law) for g in sim.groups]
    out["writers"] = {name: of(w) for name, w in writers.items()}
    return out


@functools.cache
def _installed_packages() -> Any:
    """The installed hedgehog distributions (read once per process: a scan of every distribution's files)."""
    from hedgehog.plugin_info import installed_packages

    return installed_packages()


def start_info(cfg: Config, sim: Simulation, writers: dict[str, Writer], started: str) -> dict[str, Any]:
    """The ``run.json`` of a run that starts: what it is (status ``running``)."""
    import hedgehog

    return {
        "status": "running", "hedgehog_version": hedgehog.__version__, "python": platform.python_version(),
        "numpy": np.__version__, "packages": _installed_packages(), "config_file": cfg.source,
        "config": cfg.to_dict(), "seed": cfg.particles.seed, "n_particles": sim.n_particles,
        "n_spikes": sim.state.n_spikes,
        "die": {"width": cfg.die.width, "height": measures.punch_position(sim)},
        "started": started, "provenance": provenance(sim, writers),
    }


def finished_by_criterion(controller: StageController) -> bool:
    """Whether the last stage ended by its own criterion (not stopped, aborted or interrupted)."""
    return bool(controller.records) and controller.records[-1].reason not in ("stopped", "interrupted") \
        and len(controller.records) == len(controller.stages)


def end_info(sim: Simulation, controller: StageController, diagnostics: Summary, wall_clock: float,
             error: str | None) -> dict[str, Any]:
    """What ``run.json`` gains when the run ends: status, times, stages, diagnostics, final state."""
    status = "failed" if error else ("finished" if finished_by_criterion(controller) else "stopped")
    return dict(status=status, finished=now(), wall_clock=wall_clock, steps=sim.timestep, time=sim.time,
                error=error, stages=[r.to_dict() for r in controller.records],
                wall_clock_per_stage={r.name: r.wall_clock for r in controller.records},
                diagnostics=diagnostics.to_dict(),
                final={"relative_density": measures.relative_density(sim),
                       "area_ratio": measures.area_ratio(sim), "punch_force": measures.punch_force(sim)})


@attrs.define
class RunResult:
    """A finished (or failed) run: its folder, simulation, stages, diagnostics and files."""

    out_dir: Path
    config: Config
    sim: Simulation
    stages: list[StageRecord]
    diagnostics: Summary
    outputs: list[Path]                #: the files the writers point to (particles.pvd, figures, ...)
    wall_clock: float                  #: s
    error: str | None = None

    @property
    def figures(self) -> list[Path]:
        """The PNG figures among :attr:`outputs`."""
        return [p for p in self.outputs if p.suffix == ".png"]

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
        heckel = _heckel_line(self.out_dir)
        if heckel:
            lines.append(f"  {heckel}")
        lines.append(self.diagnostics.format())
        lines.append(f"output: {self.out_dir}")
        series = [f.name for f in self.outputs if f.suffix == ".pvd"]
        if series:
            lines.append(f"  ParaView: hedgehog paraview {self.out_dir}   ({', '.join(series)})")
        for f in self.outputs:
            if f.suffix != ".pvd":
                lines.append(f"  {'figure:' if f.suffix == '.png' else 'file:'} {f}")
        if self.error:
            lines.append(f"ERROR: {self.error}")
        return "\n".join(lines)


def _heckel_line(out_dir: Path) -> str:
    """The Heckel fit of the run's compaction (:mod:`hedgehog.analysis`), or "" without a die history."""
    from hedgehog.analysis import HECKEL_MIN_FRACTION, heckel_fit, read_curve
    from hedgehog.errors import ValidationError

    try:
        d, s, _ = read_curve(out_dir).loading_branch()
    except (OSError, ValidationError):
        return ""
    fit = heckel_fit(d, s)
    where = f"compaction above {HECKEL_MIN_FRACTION:.0%} of the peak stress"
    if not np.isfinite(fit.slope):
        return f"Heckel fit: not enough {where} ({fit.n_points} lines)"
    return (f"Heckel fit ln(1/(1-D)) = k sigma_a + A ({where}, {fit.n_points} lines): "
            f"k = {fit.slope:.4g} 1/Pa (yield pressure 1/k = {fit.yield_pressure:.4g} Pa), "
            f"A = {fit.intercept:.4g}, R^2 = {fit.r2:.4f}")


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"
