"""The run loop's own callbacks: progress bar, stop on a step limit or a signal, checkpoints at
stage ends, in-memory snapshots of the last good state.

Each is a :class:`~hedgehog.callbacks.Callback` (``period`` and ``__call__``) that
:meth:`~hedgehog.simulation.Simulation.run` calls after the steps of its period.
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from hedgehog import measures, regime

if TYPE_CHECKING:
    from hedgehog.config import Config
    from hedgehog.integrators import IncrementProgress
    from hedgehog.simulation import Simulation
    from hedgehog.stages import StageController
    from hedgehog.writers.checkpoint import Checkpoints


def _stage_steps(n: float, done: int, max_steps: int) -> int:
    """Steps left in a stage of about ``n`` steps with ``done`` done, at most ``max_steps``; NaN and inf
    (a punch speed of 1e308 m/s, a hold of 1e308 s) count as ``max_steps``."""
    if not math.isfinite(n):
        n = float(max_steps)
    return max(0, int(min(n, float(max_steps))) - done)


def _div(a: float, b: float) -> float:
    """``a / b``, inf when ``b`` underflowed to 0 or overflowed."""
    return a / b if math.isfinite(b) and b > 0.0 else math.inf


def estimate_steps(sim: Simulation, cfg: Config, controller: StageController) -> int | None:
    """Rough number of the step the run will end at (for the progress bar's ETA); None when unknown."""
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
            n = _div(max(0.0, height - target), float(st.velocity) * dt)  # type: ignore[arg-type]
            height = min(height, target)
        elif st.kind == "hold":
            n = st.steps if st.steps is not None else _div(float(st.duration), dt)  # type: ignore[arg-type]
        else:
            eps_y = regime.law_bounds(g.law for g in sim.groups)[2]
            n = _div(2.0 * eps_y * height, float(st.velocity) * dt) + st.settle_steps  # type: ignore[arg-type]
        total += _stage_steps(float(n) + done if st.kind == "compact" else float(n), done, st.max_steps)
    return sim.timestep + total


class Progress:
    """Updates a tqdm bar (steps, stage, relative density, punch force, ETA; a quasi-static
    increment's evaluations and cuts) every ``period`` steps, and while a quasi-static increment
    iterates, its evaluations so far and its worst residual (an increment near jamming can take
    many minutes: the bar shows that it is working, and how far from equilibrium it is)."""

    def __init__(self, sim: Simulation, cfg: Config, controller: StageController, enabled: bool) -> None:
        from tqdm.auto import tqdm

        self.period = cfg.output.progress_period
        self.cfg = cfg
        self.controller = controller
        self.enabled = enabled
        self._stage = -1
        self._shown: dict[str, str] = {}
        self.bar = tqdm(total=estimate_steps(sim, cfg, controller) if enabled else None, unit="step",
                        disable=not enabled, dynamic_ncols=True, leave=True, desc="hedgehog")
        self._observers = sim.problem.observers
        if enabled:
            self._observers.append(self.during)

    def during(self, progress: IncrementProgress) -> None:
        """Show an increment that is still iterating: its evaluations and worst residual so far."""
        shown = {k: v for k, v in self._shown.items() if k not in ("evals", "cuts")}
        shown["now"] = (f"step {progress.step}: {progress.evaluations} evals at dt {progress.dt:.3g} s, "
                        f"worst {progress.worst:.2g} f_ref (tol {progress.tolerance:g})")
        self.bar.set_postfix(shown, refresh=True)

    def __call__(self, sim: Simulation) -> None:
        if self.controller.index != self._stage:
            self._stage = self.controller.index
            self.bar.total = estimate_steps(sim, self.cfg, self.controller)
        if self.bar.total is not None and sim.timestep > self.bar.total:
            self.bar.total = sim.timestep
        self.bar.update(sim.timestep - self.bar.n)
        self._shown = self.postfix(sim)
        self.bar.set_postfix(self._shown, refresh=False)

    @staticmethod
    def postfix(sim: Simulation) -> dict[str, str]:
        """What the bar shows beside the count: stage, density, punch force (N/m) and, for an
        equilibrium increment, its evaluations and cuts (the cost of an increment near jamming
        varies by 10^4, so the step rate alone says little)."""
        shown = {"stage": str(sim.metadata.get("stage", "")), "rho": f"{measures.relative_density(sim):.3f}",
                 "F_punch": f"{measures.punch_force(sim):.3g}"}
        inc = sim.last_increment
        if inc is not None and inc.iterations:
            shown["evals"] = str(inc.iterations)
            shown["cuts"] = str(inc.cuts)
        return shown

    def close(self) -> None:
        if self.during in self._observers:
            self._observers.remove(self.during)
        self.bar.close()


class Interrupted(KeyboardInterrupt):
    """The run stopped on SIGINT or SIGTERM after writing a checkpoint; ``signum`` is the signal."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"signal {signum}")


class StopFlag:
    """Set by the signal handlers; checked after every step so that the stop happens between steps."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt  # a second signal: stop at once
        self.signum = signum

    def install(self) -> dict[int, Any]:
        """SIGINT and SIGTERM set the flag (main thread only); returns the previous handlers."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {sig: signal.signal(sig, self.handler) for sig in (signal.SIGINT, signal.SIGTERM)}

    @staticmethod
    def restore(old: dict[int, Any]) -> None:
        """Put back the handlers :meth:`install` returned."""
        for sig, h in old.items():
            signal.signal(sig, h)


class Stopper:
    """Last callback of a step: stops at a step limit or on a signal, and marks the step as complete."""

    period: int = 1

    def __init__(self, stop_at: int | None, flag: StopFlag, last_complete: int) -> None:
        self.stop_at = stop_at
        self.flag = flag
        self.last_complete = last_complete

    def __call__(self, sim: Simulation) -> bool:
        self.last_complete = sim.timestep
        return self.flag.signum is not None or (self.stop_at is not None and sim.timestep >= self.stop_at)


class StageEnds:
    """Writes a checkpoint at the step a stage ends (after the stage controller has seen it).

    Not at the end of the last stage: the run's final checkpoint follows the final writes of
    the other writers, so that a checkpoint of a finished run means its files are complete.
    """

    period: int = 1

    def __init__(self, controller: StageController, checkpoint: Checkpoints) -> None:
        self.controller = controller
        self.checkpoint = checkpoint
        self._mark = self._stage_mark()

    def _stage_mark(self) -> int:
        return len(self.controller.records) + int(self.controller.finished)

    def __call__(self, sim: Simulation) -> None:
        mark = self._stage_mark()
        if mark != self._mark:
            self._mark = mark
            if not self.controller.finished:
                self.checkpoint.write(sim)


class PeriodicCheckpoint:
    """The checkpoint every ``checkpoint.period`` steps or ``checkpoint.interval`` seconds, except at
    the step the last stage ends (see :class:`StageEnds`)."""

    period: int = 1

    def __init__(self, controller: StageController, checkpoint: Checkpoints) -> None:
        self.controller = controller
        self.checkpoint = checkpoint

    def __call__(self, sim: Simulation) -> None:
        if not self.controller.finished and self.checkpoint.due(sim.timestep):
            self.checkpoint.write(sim)


class Snapshots:
    """An in-memory snapshot (``capture()``) now and every ``period`` steps: the last good state."""

    def __init__(self, period: int, capture: Callable[[], Any]) -> None:
        self.period = period
        self.capture = capture
        self.snapshot = capture()

    def __call__(self, sim: Simulation) -> None:
        self.snapshot = self.capture()
