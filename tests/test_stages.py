"""The punch stage controller: compaction to a density or a force, hold, unload, records."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from hedgehog import Die, Particle, Prandtl, SimulationBuilder, measures
from hedgehog.config import StageConfig
from hedgehog.errors import SimulationError
from hedgehog.stages import StageController

V = 0.1      # m/s
DT = 0.1     # s -> the punch moves 0.01 m per step
LAW = Prandtl(E=100.0, yield_stress=5.0)


def one_particle_die(height: float = 2.5, center_y: float = 1.05) -> Any:
    p = Particle.regular(12, 1.0, (2.0, center_y), LAW, rotation=0.0)
    return (SimulationBuilder().add_particle(p).add_die(Die(4.0, height))
            .integrator("overdamped_euler", dt=DT, translational_resistance=20.0, rotational_resistance=20.0)
            .broad_phase("nsquared").build())


class Recorder:
    """Records (step, stage, punch position, punch force) after every step, before the controller."""

    period = 1

    def __init__(self) -> None:
        self.rows: list[tuple[int, str, float, float]] = []

    def __call__(self, sim: Any) -> None:
        self.rows.append((sim.timestep, sim.metadata["stage"], measures.punch_position(sim),
                          measures.punch_force(sim)))


def run(sim: Any, stages: list[StageConfig]) -> tuple[StageController, Recorder]:
    ctl = StageController(stages)
    rec = Recorder()
    ctl.start(sim)
    sim.run(ctl.max_steps, [rec, ctl])
    return ctl, rec


def test_compact_to_density_stops_at_the_first_step_past_the_target() -> None:
    sim = one_particle_die(height=6.0)
    area = float(np.sum(sim.area))
    target = 0.31
    ctl, rec = run(sim, [StageConfig("compact", "press", velocity=V, until_density=target)])
    assert ctl.finished and ctl.records[0].reason == "target density"
    h_target = area / (target * 4.0)
    heights = np.array([r[2] for r in rec.rows])
    assert heights[-1] <= h_target + 1e-12 < heights[-2]
    assert measures.relative_density(sim) >= target
    assert np.allclose(np.diff(heights), -V * DT)
    assert {r[1] for r in rec.rows} == {"press"}
    assert sim.walls.velocity[sim.walls.index("top")].tolist() == [0.0, 0.0]


def test_compact_to_force_then_hold_then_unload() -> None:
    sim = one_particle_die()
    stages = [StageConfig("compact", "compact", velocity=V, until_force=1.0),
              StageConfig("hold", "hold", steps=25),
              StageConfig("unload", "unload", velocity=V, force_fraction=1e-3, settle_steps=5)]
    ctl, rec = run(sim, stages)
    names = [r[1] for r in rec.rows]
    comp = [r for r in rec.rows if r[1] == "compact"]
    hold = [r for r in rec.rows if r[1] == "hold"]
    unload = [r for r in rec.rows if r[1] == "unload"]
    # the stage name a step is recorded with is the stage that step belonged to
    assert names == ["compact"] * len(comp) + ["hold"] * len(hold) + ["unload"] * len(unload)
    assert comp[-1][3] >= 1.0 > comp[-2][3]
    assert len(hold) == 25
    assert all(math.isclose(h[2], hold[0][2]) for h in hold), "the punch rests while holding"
    assert math.isclose(hold[0][2], comp[-1][2])
    assert unload[-1][2] > hold[-1][2], "the punch retracted"
    forces = [u[3] for u in unload]
    f_ref = max(h[3] for h in hold)  # the peak of the stage before the unload
    assert f_ref > 0
    assert all(f <= 1e-3 * f_ref for f in forces[-5:])
    assert len(forces) == 5 or forces[-6] > 1e-3 * f_ref
    recs = ctl.records
    assert [r.reason for r in recs] == ["target force", "steps", "unloaded"]
    assert recs[0].start_step == 0 and recs[-1].end_step == sim.timestep
    for a, b in itertools.pairwise(recs):
        assert a.end_step == b.start_step and a.end_time == pytest.approx(b.start_time)
    assert all(r.wall_clock >= 0 for r in recs)
    assert sim.metadata["stage"] == "unload" and ctl.finished


def test_hold_duration_counts_simulated_time() -> None:
    sim = one_particle_die()
    ctl, rec = run(sim, [StageConfig("hold", "rest", duration=1.0)])
    assert len(rec.rows) == round(1.0 / DT)
    assert ctl.records[0].reason == "duration"
    assert sim.time == pytest.approx(1.0)


def test_max_steps_ends_a_stage_and_is_recorded() -> None:
    sim = one_particle_die(height=6.0)
    ctl, rec = run(sim, [StageConfig("compact", "c", velocity=V, until_density=0.9, max_steps=7),
                         StageConfig("hold", "h", steps=3)])
    assert [r.reason for r in ctl.records] == ["max_steps", "steps"]
    assert len(rec.rows) == 10


def test_punch_reaching_the_bottom_is_an_error() -> None:
    sim = one_particle_die()
    ctl = StageController([StageConfig("compact", "c", velocity=V, until_force=1e9)])
    ctl.start(sim)
    top = sim.walls.index("top")
    sim.walls.p0[top, 1] = sim.walls.p1[top, 1] = -0.01
    with pytest.raises(SimulationError, match="punch reached the bottom wall"):
        ctl(sim)


def test_controller_sets_punch_velocity_per_stage() -> None:
    sim = one_particle_die()
    ctl = StageController([StageConfig("compact", "c", velocity=0.3, until_density=0.99),
                           StageConfig("unload", "u", velocity=0.2)])
    ctl.start(sim)
    top = sim.walls.index("top")
    assert sim.walls.velocity[top].tolist() == [0.0, -0.3]
    assert sim.metadata["stage"] == "c" and sim.metadata["stage_kind"] == "compact"
    ctl._enter(sim, 1)
    assert sim.walls.velocity[top].tolist() == [0.0, 0.2]


def test_unload_background_is_the_integrators_unless_the_stage_sets_it() -> None:
    p = Particle.regular(12, 1.0, (2.0, 1.05), LAW, rotation=0.0)

    def sim_with_die_flow() -> Any:
        return (SimulationBuilder().add_particle(p).add_die(Die(4.0, 2.5))
                .integrator("overdamped_euler", dt=DT, translational_resistance=20.0,
                            rotational_resistance=20.0, background="die")
                .broad_phase("nsquared").build())

    seen: list[tuple[str, str]] = []

    def record(sim: Any) -> None:
        seen.append((sim.metadata["stage"], sim.integrator.flow(sim.boundary)))

    for unload_bg, expected in ((None, "die"), ("none", "none"), ("die", "die")):
        seen.clear()
        sim = sim_with_die_flow()
        ctl = StageController([StageConfig("compact", "c", velocity=V, until_force=1.0),
                               StageConfig("unload", "u", velocity=V, background=unload_bg),
                               StageConfig("compact", "c2", velocity=V, until_force=0.5, max_steps=5)])
        ctl.start(sim)
        sim.run(ctl.max_steps, [record, ctl])
        by_stage = {name: {bg for n, bg in seen if n == name} for name in ("c", "u", "c2")}
        assert by_stage == {"c": {"die"}, "u": {expected}, "c2": {"die"}}
