"""Exact restart with every first-party law, the area constraints and the cell-list broad phase.

A run of 2N steps and a run of N steps resumed for N more must give bit-identical state
(every array of the checkpoint, law state and constraint state included) and identical
history lines, with the stop in the middle of the compaction stage.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hedgehog.config import parse_config
from hedgehog.io import checkpoint as ckpt
from hedgehog.runner import resume, run
from tests.configs import die_config

BASE = die_config(count=6, seed=4, packing_fraction=0.42, until_density=0.75, hold_steps=None,
                  integrator='kappa = 0.5\nlambda = 4.0\nbackground = "die"', broad_phase="cell_list",
                  output='history_period = 3\ncheckpoint_period = 40\nformats = ["history"]')

CASES = {
    "prandtl+area_plastic": ({"law": "prandtl"}, {"name": "area_plastic"}),
    "linear_hardening+area_pressure": (
        {"law": "linear_hardening", "isotropic_modulus": 20.0, "kinematic_modulus": 10.0},
        {"name": "area_pressure", "bulk_modulus": 50.0}),
    "viscoplastic+area_plastic_current": ({"law": "viscoplastic", "viscosity": 2.0},
                                          {"name": "area_plastic", "measure": "current"}),
    "prandtl+area_pressure": ({"law": "prandtl"}, {"name": "area_pressure", "bulk_modulus": 80.0,
                                                   "relaxation": 0.5}),
    "mixture+none": ({"mixture": [
        {"fraction": 0.5, "law": "linear_hardening", "E": 100.0, "yield_stress": 5.0,
         "isotropic_modulus": 30.0},
        {"fraction": 0.5, "law": "viscoplastic", "E": 80.0, "yield_stress": 4.0, "viscosity": 1.0}]},
        {"name": "none"}),
}

N = 200


def config(material: dict, constraint: dict):
    data = tomllib.loads(BASE)
    data["material"] = material if "mixture" in material else {**data["material"], **material}
    data["constraint"] = constraint
    return parse_config(data)


@pytest.mark.parametrize("case", sorted(CASES))
def test_two_n_steps_equal_n_plus_n(case: str, tmp_path: Path) -> None:
    cfg = config(*CASES[case])
    a, b = tmp_path / "a", tmp_path / "b"
    full = run(cfg, a, progress=False, max_steps=2 * N)
    assert full.sim.metadata["stage"] == "compact"
    assert np.max(full.sim.state.plastic_strain) > 0.0, "the test must reach plastic contacts"
    first = run(cfg, b, progress=False, max_steps=N)
    assert np.count_nonzero(first.sim.state.force) > 0, "contacts must be open at the restart"
    resume(b, steps=N, progress=False)
    ca, cb = ckpt.load(a / ckpt.CHECKPOINT), ckpt.load(b / ckpt.CHECKPOINT)
    assert ca.step == cb.step == 2 * N
    assert any(k.startswith("constraint.") for k in ca.arrays) or case.endswith("+none")
    assert len(full.sim.groups) == (2 if case.startswith("mixture") else 1)
    for k in ca.arrays:
        if k != "controller.records":
            assert ca.arrays[k].tobytes() == cb.arrays[k].tobytes(), f"{case}: {k} differs"
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()


@pytest.mark.parametrize("case", ["linear_hardening+area_pressure", "viscoplastic+area_plastic_current"])
def test_resume_through_the_unload_to_the_end(case: str, tmp_path: Path) -> None:
    cfg = config(*CASES[case])
    a, b = tmp_path / "a", tmp_path / "b"
    full = run(cfg, a, progress=False)
    assert [r.reason for r in full.stages] == ["target density", "unloaded"]
    run(cfg, b, progress=False, max_steps=N + 17)
    again = resume(b, progress=False)
    assert [r.end_step for r in again.stages] == [r.end_step for r in full.stages]
    ca, cb = ckpt.load(a / ckpt.CHECKPOINT), ckpt.load(b / ckpt.CHECKPOINT)
    for k in ca.arrays:
        if k != "controller.records":
            assert ca.arrays[k].tobytes() == cb.arrays[k].tobytes(), f"{case}: {k} differs"
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()


def test_law_and_constraint_state_round_trip(tmp_path: Path) -> None:
    """The hardening variables and the pressure constraint's arrays are in the checkpoint and come back."""
    cfg = config(*CASES["linear_hardening+area_pressure"])
    res = run(cfg, tmp_path, progress=False, max_steps=2 * N)
    extra = res.sim.state.law_state[0]
    assert set(extra) == {"alpha", "back_stress"} and np.max(extra["alpha"]) > 0.0
    _, sim, _, _ = ckpt.restore(ckpt.load(tmp_path / ckpt.CHECKPOINT))
    for k, v in extra.items():
        assert np.array_equal(sim.state.law_state[0][k], v)
    for k in ("target", "pressure", "deficit"):
        assert np.array_equal(getattr(sim.constraint, k), getattr(res.sim.constraint, k))
    assert sim.constraint.energy == res.sim.constraint.energy
    assert type(sim.broad_phase).__name__ == "CellList" and sim.broad_phase.n_listed == 0  # reset


#: friction (docs/model.md §7) and the quasi-static integrator (§6): their state must come back too
EXTRA = {
    "friction": ({"law": "linear_hardening", "isotropic_modulus": 20.0}, {"name": "none"},
                 {"friction": {"particle": 0.3, "wall": 0.2, "walls": {"left": 0.1}}}, N),
    "quasi_static+friction": ({"law": "prandtl"}, {"name": "none"},
                              {"friction": {"particle": 0.2, "wall": 0.1},
                               "integrator": {"name": "quasi_static", "dt": 12.0}}, 17),
}


@pytest.mark.parametrize("case", sorted(EXTRA))
def test_friction_and_equilibrium_state_restart_exactly(case: str, tmp_path: Path) -> None:
    material, constraint, top, n = EXTRA[case]
    data = tomllib.loads(BASE)
    data["material"] = {**data["material"], **material}
    data["constraint"] = constraint
    data.update(top)
    cfg = parse_config(data)
    a, b = tmp_path / "a", tmp_path / "b"
    full = run(cfg, a, progress=False, max_steps=2 * n)
    assert np.count_nonzero(full.sim.state.xi) > 0, "the test must reach sticking contacts"
    run(cfg, b, progress=False, max_steps=n)
    resume(b, steps=n, progress=False)
    ca, cb = ckpt.load(a / ckpt.CHECKPOINT), ckpt.load(b / ckpt.CHECKPOINT)
    assert ca.step == cb.step == 2 * n and "state.xi" in ca.arrays
    for k in ca.arrays:
        if k != "controller.records":
            assert ca.arrays[k].tobytes() == cb.arrays[k].tobytes(), f"{case}: {k} differs"
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
