"""Quasi-static diagnostics (docs/model.md §5): closed forms, escape detection, warnings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hedgehog import Die, Particle, Prandtl, SimulationBuilder
from hedgehog.config import StageConfig
from hedgehog.diagnostics import Monitor, bottom_force, outside_die, summarize
from hedgehog.regime import numbers
from hedgehog.stages import StageController

LAW = Prandtl(E=100.0, yield_stress=5.0)


def column(dt: float, r_t: float, n: int = 12, background: str = "none") -> object:
    """Two regular particles stacked in a die just wider than one, 1 mm apart."""
    rot = math.pi / n
    ps = [Particle.regular(n, 1.0, (1.2, 1.001), LAW, rotation=rot),
          Particle.regular(n, 1.0, (1.2, 3.003), LAW, rotation=rot)]
    return (SimulationBuilder().add_particles(ps).add_die(Die(2.4, 4.005))
            .integrator("overdamped_euler", dt=dt, translational_resistance=r_t, rotational_resistance=r_t,
                        background=background)
            .broad_phase("nsquared").build())


def test_kappa_and_lambda_closed_forms() -> None:
    n, dt, r_t, v = 12, 0.05, 30.0, 0.02
    sim = column(dt, r_t, n)
    d = numbers(sim, v)
    a = 2 * math.pi / n
    assert d["kappa"] == pytest.approx(n * (100.0 * a / 1.0) * dt / r_t)
    assert d["Lambda"] == pytest.approx(r_t * v / (5.0 * a))
    assert d["yield_strain"] == pytest.approx(0.05)


def test_outside_die_finds_escaped_centres() -> None:
    sim = column(0.05, 30.0)
    assert len(outside_die(sim)) == 0
    sim.state.center[1, 1] = 5.0
    assert outside_die(sim).tolist() == [1]
    sim.state.center[0, 0] = -0.1
    assert outside_die(sim).tolist() == [0, 1]


def run_column(dt: float, r_t: float, force: float = 4.0) -> tuple[object, Monitor, StageController]:
    sim = column(dt, r_t)
    ctl = StageController([StageConfig("compact", "c", velocity=0.02, until_force=force, max_steps=20000)])
    mon = Monitor()
    ctl.start(sim)
    sim.run(ctl.max_steps, [mon, ctl])
    return sim, mon, ctl


def test_quasi_static_column_balances_and_does_not_warn() -> None:
    """Slow compaction of a two-particle column: F_bottom ~ F_top (frictionless walls), no warning."""
    a = 2 * math.pi / 12
    r_t = 0.05 * 5.0 * a / 0.02         # Lambda = 0.05
    dt = 0.25 * r_t / (12 * 100.0 * a)  # kappa = 0.25
    sim, mon, ctl = run_column(dt, r_t)
    s = summarize(sim, mon, ctl.records, 0.02, 4.0)
    assert s.kappa == pytest.approx(0.25) and s.Lambda == pytest.approx(0.05)
    assert s.force_ratio == pytest.approx(1.0, abs=0.1)
    assert bottom_force(sim) > 0
    assert s.particles_outside == 0
    assert s.warnings == ()
    assert 0 < s.max_strain_increment < s.yield_strain
    assert "kappa = n (E A / r) dt / r_t" in s.format()


def test_unstable_time_step_and_fast_punch_warn() -> None:
    a = 2 * math.pi / 12
    r_t = 30.0 * 5.0 * a / 0.02          # Lambda = 30: drag dominates
    dt = 1.2 * r_t / (12 * 100.0 * a)    # kappa = 1.2
    sim, mon, ctl = run_column(dt, r_t, force=2.0)
    s = summarize(sim, mon, ctl.records, 0.02, 4.0)
    text = " ".join(s.warnings)
    assert "kappa = 1.2 >= 1" in text
    assert "compaction is a front under the punch" in text
    assert s.Lambda * s.layers / 2 > s.punch_spikes


def test_monitor_stops_the_run_when_a_particle_leaves() -> None:
    sim = column(0.05, 30.0)
    mon = Monitor()
    sim.state.center[0] = [-1.0, 1.0]
    sim.run(5, [mon])
    assert sim.timestep == 1 and mon.escaped.tolist() == [0]
    s = summarize(sim, mon, [], 0.02, 4.0)
    assert s.particles_outside == 1
    assert any("left the die" in w for w in s.warnings)
    assert np.isnan(s.force_ratio)


def test_monitor_counts_strain_increments_that_reverse_the_step_before() -> None:
    """The explicit frozen step's period-2 oscillation (docs/quasistatic.md 4.5.14): a contact-step counts
    where its strain increment and the step before's are both above 0.1 eps_y and of opposite signs."""
    from types import SimpleNamespace

    sim = column(0.05, 30.0)
    mon = Monitor()
    big, small = 0.2 * 0.05, 0.05 * 0.05  # eps_y = sigma_y / E = 0.05
    active = np.zeros(sim.topology.n_spikes, dtype=bool)
    active[:5] = True
    steps = [[big, big, small, big, -big], [-big, big, -small, -big, -big], [big, big, small, 0.0, big]]
    for inc in steps:
        increment = np.zeros(sim.topology.n_spikes)
        increment[:5] = inc
        sim.last = SimpleNamespace(strain_increment=increment, active=active)
        mon(sim)
    # step 2: spikes 0 and 3 reverse (1 keeps its sign, 2 is small, 4 keeps its sign); step 3: 0 and 4
    assert mon.alternating_steps == 4
    assert mon.contact_steps == 15
    s = summarize(sim, mon, [], 0.02, 4.0)
    assert s.alternating_fraction == pytest.approx(4 / 15)
    assert any("period two" in w for w in s.warnings)
    assert "reversed the step before's" in s.format()
