"""The ``checkpoint`` writer: ``checkpoint.npz``, the complete state for an exact restart.

The file format and what it holds are :mod:`hedgehog.io.checkpoint` (docs/reliability.md);
each write keeps the one before as ``checkpoint.prev.npz``. This class is its life in a
run: the first write of a fresh run replaces an earlier run's checkpoints (the previous one
too, so that ``hedgehog resume`` never continues another run); a resumed run continues
after the checkpoint it started from. :meth:`Checkpoints.track` names what a checkpoint
holds beside the simulation: the stage controller, the diagnostics monitor, the config.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs

from hedgehog.errors import ValidationError
from hedgehog.io import checkpoint as ckpt
from hedgehog.writers import Writer, check_period, not_open

if TYPE_CHECKING:
    from hedgehog.config import Config
    from hedgehog.diagnostics import Monitor
    from hedgehog.simulation import Simulation
    from hedgehog.stages import StageController


def _zero_or_more(value: Any) -> int:
    return check_period(value, allow_zero=True)


def _seconds(value: Any) -> float:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and value >= 0):
        raise ValidationError("output.checkpoint.interval",
                              f"must be a number of seconds >= 0 (0: no timed checkpoints), got {value!r}")
    return float(value)


@attrs.define
class Checkpoints(Writer):
    """A checkpoint every ``period`` steps and every ``interval`` seconds of wall time, whichever
    comes first (and the first, at the stage ends and the last).

    Writing twice at one step writes once: the runner also checkpoints at every stage end. The
    interval bounds the work a killed run loses where steps are long (a quasi-static increment
    near jamming takes seconds to minutes, docs/quasistatic.md); the step it falls on does not
    change the results, since a checkpoint restarts exactly.

    Attributes:
        period: steps between two checkpoints; 0 for none by step count (shorthand key
            ``output.checkpoint_period``).
        interval: wall-clock seconds after which the next step is checkpointed; 0 for none by
            time (shorthand key ``output.checkpoint_interval``).
    """

    period: int = attrs.field(default=1000, converter=_zero_or_more, metadata={"unit": "steps"})
    interval: float = attrs.field(default=600.0, converter=_seconds, metadata={"unit": "s"})
    #: The step of the last checkpoint written or resumed from (-1: none).
    last_saved: int = attrs.field(default=-1, init=False)
    #: ``time.monotonic()`` of the last checkpoint written, opened or resumed from (s).
    saved_at: float = attrs.field(factory=time.monotonic, init=False)
    _path: Path | None = attrs.field(default=None, init=False)
    _fresh: bool = attrs.field(default=True, init=False)
    _controller: StageController | None = attrs.field(default=None, init=False)
    _monitor: Monitor | None = attrs.field(default=None, init=False)
    _config: Config | None = attrs.field(default=None, init=False)
    _extra: Mapping[str, Any] | None = attrs.field(default=None, init=False)

    def track(self, controller: StageController | None = None, monitor: Monitor | None = None, *,
              config: Config | None = None, extra: Mapping[str, Any] | None = None) -> None:
        """Store the run state of ``controller`` and ``monitor``, ``config`` and the JSON-able ``extra``
        in every checkpoint too (a checkpoint without ``config`` cannot be resumed by ``hedgehog resume``).
        """
        self._controller, self._monitor, self._config, self._extra = controller, monitor, config, extra

    def open(self, sim: Simulation, out_dir: Path) -> None:
        self._path = Path(out_dir) / ckpt.CHECKPOINT
        self._fresh = True
        self.last_saved = -1
        self.saved_at = time.monotonic()

    def files(self) -> tuple[str, ...]:
        return (ckpt.CHECKPOINT, ckpt.PREVIOUS, "checkpoint.skipped.npz")

    def resume(self, step: int) -> None:
        """Continue after the checkpoint of ``step``: it stays, and becomes the previous one next."""
        self._fresh = False
        self.last_saved = step if self._path is not None and self._path.exists() else -1
        self.saved_at = time.monotonic()

    def due(self, step: int) -> bool:
        """Whether ``step`` gets a periodic checkpoint: a multiple of ``period``, or ``interval`` passed."""
        return bool((self.period and step % self.period == 0)
                    or (self.interval and time.monotonic() - self.saved_at >= self.interval))

    def write(self, sim: Simulation) -> None:
        if self._path is None:
            raise not_open("output.checkpoint")
        if sim.timestep == self.last_saved:
            return
        arrays, meta = ckpt.capture(sim, self._controller, self._monitor, config=self._config,
                                    extra=self._extra)
        if self._fresh:
            ckpt.previous_path(self._path).unlink(missing_ok=True)
        ckpt.write(self._path, arrays, meta, keep_previous=not self._fresh)
        self._fresh = False
        self.last_saved = sim.timestep
        self.saved_at = time.monotonic()

    def outputs(self) -> list[Path]:
        return [self._path] if self._path is not None and self._path.exists() else []
