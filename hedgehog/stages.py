"""Punch motion in stages: compact, hold, unload (a callback run after every step).

The controller sets the velocity of the punch (the die's ``top`` wall) through
:meth:`Boundary.set_velocity <hedgehog.boundary.Boundary.set_velocity>` for the next step and
keeps the current stage's name in
``sim.metadata["stage"]`` (its index in ``sim.metadata["stage_index"]``), which the
history writer records. Stage kinds (keys in ``docs/config.md``):

- ``compact``: the punch moves towards the bottom wall at ``velocity`` (m/s) until the
  relative density (particle area over die area, docs/model.md §4) reaches
  ``until_density`` or the punch force (N/m) reaches ``until_force``;
- ``hold``: the punch rests for ``steps`` steps or ``duration`` seconds;
- ``unload``: the punch retracts at ``velocity`` until the punch force has stayed at or
  below ``force_fraction`` times its value at the start of the stage (the larger of the
  force then and the peak force of the stage before, so a jittery zero does not count) for
  ``settle_steps`` consecutive steps: the compact has sprung back. With the
  integrator's affine die flow (``background = "die"``, docs/model.md §2.5) the
  flow expands with the retracting punch, so the compact springs back homogeneously
  (top and bottom forces decay together); a stage ``background = "none"`` switches
  the flow off for the unload (the punch then leaves the compact at its own pace and
  the spring-back happens, drag-limited, after the stage).

Every stage also ends after ``max_steps`` steps (recorded as its end reason). The
stage boundaries, end reasons and wall-clock times are kept in :attr:`StageController.records`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from hedgehog import measures
from hedgehog.config import StageConfig
from hedgehog.errors import SimulationError, ValidationError

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


@attrs.define
class StageRecord:
    """What one stage did: steps ``start_step``-``end_step``, simulated and wall-clock time, why it ended."""

    name: str
    kind: str
    start_step: int
    start_time: float                #: simulated time at the start (s)
    start_punch_position: float      #: punch height above the bottom wall (m)
    end_step: int | None = None
    end_time: float | None = None
    end_punch_position: float | None = None
    end_relative_density: float | None = None
    end_punch_force: float | None = None  #: N/m
    reason: str = ""                 #: "target density", "target force", "duration", "unloaded", "max_steps"
    wall_clock: float = 0.0          #: s

    def to_dict(self) -> dict[str, object]:
        return attrs.asdict(self)


def punch_normal(sim: Simulation) -> np.ndarray:
    """Unit vector from the bottom wall towards the punch (the punch moves along minus this to compact)."""
    return measures.punch_normal(sim)


class StageController:
    """Runs the punch stages; a callback with ``period = 1`` that returns True after the last stage."""

    period: int = 1

    def __init__(self, stages: Sequence[StageConfig]) -> None:
        if not stages:
            raise ValidationError("die.stages", "at least one stage is needed")
        self.stages = tuple(stages)
        self.records: list[StageRecord] = []
        self.index = -1
        self.finished = False
        self._steps_in_stage = 0
        self._unload_reference = 0.0
        self._stage_peak = 0.0
        self._settled = 0
        self._clock = 0.0
        self._normal = np.array([0.0, 1.0])
        self._background: str | None = None

    @property
    def max_steps(self) -> int:
        """Upper bound on the steps of all stages."""
        return sum(st.max_steps for st in self.stages)

    @property
    def background(self) -> str | None:
        """The integrator's own background flow (before any unload stage changed it)."""
        return self._background

    @property
    def current(self) -> StageConfig | None:
        return self.stages[self.index] if 0 <= self.index < len(self.stages) else None

    def start(self, sim: Simulation) -> None:
        """Enter the first stage (call once before the first step)."""
        self._normal = punch_normal(sim)
        self._enter(sim, 0)

    def gap(self, sim: Simulation) -> float:
        """Signed distance (m) of the punch above the bottom wall along the initial normal."""
        die = sim.boundary.require_die("a punch stage")
        p0 = sim.boundary.p0
        return float(np.dot(p0[die.top] - p0[die.bottom], self._normal))

    def _punch_reached_bottom(self, sim: Simulation) -> bool:
        """``gap(sim) <= 0``, decided in Python floats (the sign of the dot product is exact)."""
        die = sim.boundary.require_die("a punch stage")
        b, t = die.bottom, die.top
        p0 = sim.boundary.p0
        nx, ny = self._normal.tolist()
        return measures._sign_of_dot(float(p0[t, 0] - p0[b, 0]), float(p0[t, 1] - p0[b, 1]), nx, ny) <= 0.0

    def _velocity(self, sim: Simulation, st: StageConfig) -> np.ndarray:
        n = self._normal
        if st.kind == "compact":
            return -float(st.velocity) * n  # type: ignore[arg-type]
        if st.kind == "unload":
            return float(st.velocity) * n  # type: ignore[arg-type]
        return np.zeros(2)

    def _set_background(self, sim: Simulation, st: StageConfig) -> None:
        if self._background is None:
            self._background = getattr(sim.integrator, "background", None)
        if self._background is None:
            return
        sim.boundary.override_background(st.background if st.kind == "unload" and st.background else None)

    def _enter(self, sim: Simulation, k: int) -> None:
        self.index = k
        st = self.stages[k]
        self._set_background(sim, st)
        sim.boundary.set_velocity(sim.boundary.require_die("a punch stage").top, self._velocity(sim, st))
        sim.metadata["stage"] = st.name
        sim.metadata["stage_index"] = k
        sim.metadata["stage_kind"] = st.kind
        self._steps_in_stage = 0
        self._settled = 0
        self._unload_reference = max(measures.punch_force(sim), self._stage_peak, 0.0)
        self._stage_peak = 0.0
        self._clock = time.perf_counter()
        self.records.append(StageRecord(name=st.name, kind=st.kind, start_step=sim.timestep,
                                        start_time=sim.time,
                                        start_punch_position=measures.punch_position(sim)))

    def _end_reason(self, sim: Simulation, st: StageConfig, force: float) -> str:
        """Why the stage ends after this step (``""``: it goes on); ``force`` is the punch force (N/m)."""
        if st.kind == "compact":
            if (st.until_density is not None and not measures.relative_density_below(sim, st.until_density)
                    and measures.relative_density(sim) >= st.until_density):
                return "target density"
            if st.until_force is not None and force >= st.until_force:
                return "target force"
        elif st.kind == "hold":
            if st.steps is not None and self._steps_in_stage >= st.steps:
                return "steps"
            start = self.records[-1].start_time
            if st.duration is not None and sim.time - start >= st.duration * (1.0 - 1e-12):
                return "duration"
        else:
            if force <= st.force_fraction * self._unload_reference:
                self._settled += 1
            else:
                self._settled = 0
            if self._settled >= st.settle_steps:
                return "unloaded"
        if self._steps_in_stage >= st.max_steps:
            return "max_steps"
        return ""

    def _close(self, sim: Simulation, reason: str) -> None:
        rec = self.records[-1]
        rec.end_step = sim.timestep
        rec.end_time = sim.time
        rec.end_punch_position = measures.punch_position(sim)
        rec.end_relative_density = measures.relative_density(sim)
        rec.end_punch_force = measures.punch_force(sim)
        rec.reason = reason
        rec.wall_clock = time.perf_counter() - self._clock

    def __call__(self, sim: Simulation) -> bool:
        """Advance the stage logic after a step; True when the last stage has ended."""
        if self.finished:
            return True
        st = self.current
        if st is None:
            raise SimulationError("StageController called before start()")
        self._steps_in_stage += 1
        force = measures.punch_force(sim)
        self._stage_peak = max(self._stage_peak, force)
        if self._punch_reached_bottom(sim):
            raise SimulationError(f"stage {st.name!r}: the punch reached the bottom wall at step "
                                  f"{sim.timestep}; lower until_density/until_force")
        reason = self._end_reason(sim, st, force)
        if not reason:
            return False
        self._close(sim, reason)
        if self.index + 1 < len(self.stages):
            self._enter(sim, self.index + 1)
            return False
        sim.boundary.set_velocity(sim.boundary.require_die("a punch stage").top, (0.0, 0.0))
        self.finished = True
        return True

    def get_state(self) -> dict[str, Any]:
        """The controller's run-time state for a checkpoint: scalars, the punch normal, the records (JSON)."""
        import json

        return {"index": self.index, "finished": self.finished, "steps_in_stage": self._steps_in_stage,
                "unload_reference": self._unload_reference, "stage_peak": self._stage_peak,
                "settled": self._settled, "normal": self._normal.copy(),
                "background": "" if self._background is None else self._background,
                "records": json.dumps([r.to_dict() for r in self.records])}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state` (wall velocities and the integrator come with the simulation)."""
        import json

        self.index = int(state["index"])
        self.finished = bool(state["finished"])
        self._steps_in_stage = int(state["steps_in_stage"])
        self._unload_reference = float(state["unload_reference"])
        self._stage_peak = float(state["stage_peak"])
        self._settled = int(state["settled"])
        self._normal = np.array(state["normal"], dtype=float)
        self._background = str(state["background"]) or None
        self.records = [StageRecord(**r) for r in json.loads(str(state["records"]))]
        self._clock = time.perf_counter()
        if self.records:
            self._clock -= self.records[-1].wall_clock

    def abort(self, sim: Simulation, reason: str) -> None:
        """Close the running stage early (the run stopped for ``reason``)."""
        if not self.finished and self.records and self.records[-1].end_step is None:
            self._close(sim, reason)
        self.finished = True
