"""Threads: where the count comes from, and that the results do not depend on it (docs/performance.md)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import hedgehog as hh
from hedgehog import compiled, parallel
from hedgehog.config import parse_config
from hedgehog.errors import ConfigError, ValidationError
from tests.configs import die_config

LAW = hh.Prandtl(E=1.0, yield_stress=0.02)
two_cores = pytest.mark.skipif(parallel.available() < 2, reason="needs numba to run 2 threads")


def _die(threads: int | None, rows: int = 14, cols: int = 16, spikes: int = 16) -> hh.Simulation:
    """A dense die of jittered stars, compacted by the punch with the die's background flow."""
    rng = np.random.default_rng(4)
    a = 1.75
    b = (hh.SimulationBuilder().allow_overlaps().broad_phase("cell_list")
         .add_die(hh.Die(cols * a + 0.5 * a, rows * a * np.sqrt(3) / 2 + 0.4, punch_velocity=2.0,
                         overhang=0.5))
         .integrator("overdamped_euler", dt=0.05, translational_resistance=1.0, rotational_resistance=1.0,
                     background="die"))
    if threads is not None:
        b.threads(threads)
    for r in range(rows):
        for c in range(cols):
            x = (c + 0.5 + 0.5 * (r % 2)) * a + rng.uniform(-0.05, 0.05)
            y = (r + 0.6) * a * np.sqrt(3) / 2 + rng.uniform(-0.05, 0.05)
            b.add_particle(hh.Particle.random_star(spikes, 1.0, (x, y), LAW, seed=rng, angle_jitter=0.4,
                                                   length_jitter=0.15))
    return b.build()


def _same(a: hh.Simulation, b: hh.Simulation) -> None:
    sa, sb = a.state, b.state
    for name in ("center", "rotation", "length", "plastic_strain", "force", "strain", "partner", "wall"):
        assert np.array_equal(getattr(sa, name), getattr(sb, name)), name
    assert np.array_equal(sa.contact_point, sb.contact_point, equal_nan=True)
    assert np.array_equal(a.wall_force, b.wall_force)
    assert np.array_equal(a.last_moment, b.last_moment)
    assert sa.plastic_work == sb.plastic_work and sa.elastic_energy == sb.elastic_energy


@two_cores
def test_two_threads_give_the_bits_of_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every kernel in its parallel twin (no size threshold): 60 steps equal bit for bit to one thread."""
    monkeypatch.setattr(compiled, "PARALLEL_MIN", 0)
    one, two = _die(1), _die(2)
    assert one.threads == 1 and two.threads == 2
    one.run(60)
    two.run(60)
    assert one.state.plastic_work > 0 and (one.state.force > 0).mean() > 0.3
    _same(one, two)


@two_cores
def test_blocked_sums_span_several_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Over 4096 spikes (several sum blocks), with threads: still the bits of one thread."""
    monkeypatch.setattr(compiled, "PARALLEL_MIN", 0)
    one, two = _die(1, rows=24, cols=24), _die(2, rows=24, cols=24)
    assert one.topology.n_spikes > 2 * compiled.BLOCK
    one.run(25)
    two.run(25)
    _same(one, two)


def test_count_from_builder_environment_or_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(parallel.ENV, "1")
    assert _die(None, 2, 2).threads == 1
    monkeypatch.delenv(parallel.ENV)
    assert _die(None, 2, 2).threads == parallel.available()
    monkeypatch.setenv(parallel.ENV, str(parallel.available()))
    assert _die(1, 2, 2).threads == 1, "the builder wins over the environment"


@pytest.mark.parametrize("value", ["0", "two", str(10**6)])
def test_bad_environment_value_names_the_variable(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv(parallel.ENV, value)
    with pytest.raises(ValidationError) as info:
        _die(None, 2, 2)
    assert info.value.field == parallel.ENV
    assert f"[1, {parallel.available()}]" in str(info.value)


@pytest.mark.parametrize("value", [0, -1, 2.0, True, 10**6])
def test_bad_builder_value_is_rejected_before_any_work(value: object) -> None:
    with pytest.raises(ValidationError) as info:
        hh.SimulationBuilder().threads(value)  # type: ignore[arg-type]
    assert info.value.field == "threads"


def test_config_key_run_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    from hedgehog.runner import build_simulation

    data = tomllib.loads(die_config())
    data["run"] = {"threads": 1}
    cfg = parse_config(data)
    assert cfg.threads == 1 and cfg.to_dict()["threads"] == 1
    monkeypatch.setenv(parallel.ENV, str(parallel.available()))
    assert build_simulation(cfg).threads == 1, "the config wins over the environment"
    most = parallel.available()
    for bad, allowed in ((0, ">= 1"), (most + 1, f"<= {most}"), (1.5, "integer")):
        data["run"] = {"threads": bad}
        with pytest.raises(ConfigError) as info:
            parse_config(data)
        assert info.value.field == "run.threads" and allowed in str(info.value)
    data["run"] = {"workers": 2}
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    assert info.value.field == "run.workers"


_MERIT = """
import numpy as np
import hedgehog as hh
from hedgehog.integrators.quasistatic import QuasiStatic, _Increment
law = hh.Prandtl(E=1.0, yield_stress=0.02)
rng = np.random.default_rng(5)
b = hh.SimulationBuilder().integrator(QuasiStatic(dt=1.0))
for i in range(30):
    for j in range(24):
        b.add_particle(hh.Particle.random_star(16, 1.0, (2.5 * i, 2.5 * j), law, seed=rng))
sim = b.build()
cfg = sim.problem.configuration
attempt = _Increment(sim.integrator, sim.problem, 1.0, 0.5)
tr = attempt.trial(cfg.center, cfg.rotation, cfg.length * (1 + 1e-3 * rng.standard_normal(len(cfg.length))))
print(len(cfg.length), tr.merit.hex(), tr.worst.hex())
"""


def test_quasi_static_merit_does_not_depend_on_blas_threads() -> None:
    """The solver's merit over 11,520 length mismatches has the same bits with 1 and 4 BLAS threads.

    A BLAS dot product above 10,000 entries splits its sum over threads (OpenBLAS): the merit, and
    with it Newton's accept/reject decisions, then depended on the machine's core count, and the
    spinning BLAS threads doubled the CPU time of a die_1000 increment (docs/performance.md).
    """
    import os
    import subprocess
    import sys

    out = []
    for blas in ("1", "4"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=blas, MKL_NUM_THREADS=blas, HEDGEHOG_THREADS="1")
        run = subprocess.run([sys.executable, "-c", _MERIT], env=env, capture_output=True, text=True,
                             timeout=600, check=True)
        out.append(run.stdout.split())
    assert out[0][0] == "11520"
    assert out[0] == out[1]
