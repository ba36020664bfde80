"""Run-time guards: each check names the step, particle (and spike) and quantity, the run stops with
a checkpoint of the last good state (exactly the state of a run stopped one step earlier), and the
command line prints the error and a suggestion (the largest stable dt) without a traceback."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hedgehog.cli import main
from hedgehog.config import parse_config
from hedgehog.guards import Guard, GuardError, dt_suggestion
from hedgehog.io import checkpoint as ckpt
from hedgehog.regime import stable_dt
from hedgehog.runner import build_simulation, run
from tests.test_checkpoint import TINY


def cfg_with(**sections: dict):
    data = tomllib.loads(TINY)
    for name, table in sections.items():
        data.setdefault(name, {}).update(table)
    data["output"]["formats"] = ["history"]
    return parse_config(data)


@pytest.fixture
def sim():
    s = build_simulation(cfg_with())
    s.step()
    return s


def test_a_healthy_step_passes(sim) -> None:
    assert Guard(0.1)(sim) is False


@pytest.mark.parametrize(("attr", "row", "label", "where"), [
    ("center", 2, "centre", "particle 2"),
    ("rotation", 1, "rotation", "particle 1"),
    ("length", 30, "spike length", "particle 2 spike 6 (global spike 30)"),
    ("force", 13, "spike force", "particle 1 spike 1 (global spike 13)"),
])
def test_non_finite_state_is_named(sim, attr: str, row: int, label: str, where: str) -> None:
    arr = getattr(sim.state, attr)
    arr[row] = np.nan if row % 2 == 0 else np.inf
    with pytest.raises(GuardError) as exc:
        Guard()(sim)
    msg = str(exc.value)
    assert msg.startswith("step 1: ") and where in msg and f"{label} is not finite" in msg
    assert exc.value.step == 1 and "dt <" in exc.value.suggestion


def test_non_finite_particle_force_is_named(sim) -> None:
    sim.last_force[3, 1] = -np.inf
    with pytest.raises(GuardError, match=r"step 1: particle 3: force is not finite"):
        Guard()(sim)


def test_huge_finite_values_are_not_an_error(sim) -> None:
    """The fast path sums; an overflowing sum of finite values falls back to the exact test."""
    sim.state.force[:2] = 1.5e308
    assert Guard()(sim) is False


def test_particle_outside_the_die_is_named(sim) -> None:
    sim.state.center[3] = (-0.5, 1.0)
    with pytest.raises(GuardError, match=r"step 1: particle 3: centre \(-0\.5, 1\) m left the die"):
        Guard()(sim)


def test_indentation_per_step_is_bounded(sim) -> None:
    sim.last.strain_increment[:] = 0.0
    sim.last.strain_increment[17] = 0.25
    with pytest.raises(GuardError) as exc:
        Guard(0.2)(sim)
    assert "particle 1 spike 5 (global spike 17): strain increment 0.25" in str(exc.value)
    assert "guards.max_indentation = 0.2" in str(exc.value)
    assert Guard(0.3)(sim) is False


def test_suggested_dt_is_the_stability_limit(sim) -> None:
    """dt_max = r_t r / (n E A) of docs/model.md §5, i.e. kappa = 1."""
    s = sim.state
    n = s.n_spikes / s.n_particles
    r, area = float(np.mean(s.ref_length)), float(np.mean(s.cross_section))
    expected = sim.integrator.translational_resistance * r / (n * 100.0 * area)
    dt_max, kappa = stable_dt(sim)
    assert dt_max == pytest.approx(expected, rel=1e-12)
    assert kappa == pytest.approx(sim.dt / expected, rel=1e-12)
    assert kappa == pytest.approx(0.5, rel=0.05)  # the config's target (from the mean radius)
    assert f"{expected:.4g} s" in dt_suggestion(sim)


def test_failure_saves_the_last_good_state_exactly(tmp_path: Path) -> None:
    cfg = cfg_with(guards={"max_indentation": 0.002, "snapshot_period": 37})
    with pytest.raises(GuardError) as exc:
        run(cfg, tmp_path / "fail", progress=False)
    f = exc.value.step
    assert f > 1 and "strain increment" in str(exc.value)
    assert f"the last good state (step {f - 1}) is saved" in str(exc.value)
    saved = ckpt.load(tmp_path / "fail" / ckpt.CHECKPOINT)
    assert saved.step == f - 1
    stopped = run(cfg_with(guards={"enabled": False}), tmp_path / "ok", progress=False, max_steps=f - 1)
    assert stopped.sim.timestep == f - 1
    ref = ckpt.load(tmp_path / "ok" / ckpt.CHECKPOINT)
    for k in ref.arrays:
        if not k.startswith("controller.records"):
            assert ref.arrays[k].tobytes() == saved.arrays[k].tobytes(), k


def test_too_large_dt_blows_up_with_a_named_error(tmp_path: Path) -> None:
    """dt at 30 times the stability limit: stopped by a guard, not a NaN run."""
    base = build_simulation(cfg_with())
    dt_max, _ = stable_dt(base)
    cfg = cfg_with(integrator={"dt": 30.0 * dt_max})
    with pytest.raises(GuardError) as exc:
        run(cfg, tmp_path, progress=False)
    assert str(exc.value).startswith(f"step {exc.value.step}: particle ")
    assert f"{dt_max:.4g} s" in exc.value.suggestion


def test_cli_prints_error_and_suggestion_without_traceback(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    text = TINY + "\n[guards]\nmax_indentation = 0.002\n"
    cfg = tmp_path / "g.toml"
    cfg.write_text(text.replace('formats = ["vtk", "history"]', 'formats = ["history"]'))
    assert main(["run", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "Traceback" not in "".join(err)
    assert err[0].startswith("hedgehog: error: step ") and "strain increment" in err[0]
    assert err[1].startswith("hedgehog: suggestion: reduce the time step")
