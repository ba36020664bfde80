"""Calibration files are validated before any run; the uncertainty is the seed spread carried through J."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog.calibration import target as tg
from hedgehog.calibration.fit import uncertainty
from hedgehog.calibration.spec import Parameter, parse_calibration
from hedgehog.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DOC = tomllib.loads((ROOT / "examples" / "calibrate_synthetic.toml").read_text())


def _doc(**changes: object) -> dict:
    doc = copy.deepcopy(DOC)
    doc.update(changes)
    return doc


def test_the_example_is_valid() -> None:
    s = parse_calibration(DOC, ROOT / "examples" / "calibrate_synthetic.toml")
    assert [p.key for p in s.parameters] == ["material.yield_stress", "material.isotropic_modulus"]
    assert s.target.true == {"material.yield_stress": 5.0, "material.isotropic_modulus": 150.0}
    assert s.seeds == (1, 2, 3) and s.optimiser.difference == "central"
    assert s.parameters[0].scale == 3.5


@pytest.mark.parametrize(("change", "match"), [
    ({"parameters": {"material.yeld_stress": {"initial": 1.0, "min": 0.5, "max": 2.0}}},
     r"^target.synthetic: must give a value for every fitted parameter"),
    ({"parameters": {"material.yield_stress": {"initial": 30.0, "min": 0.5, "max": 20.0}}},
     r"^parameters\['material.yield_stress'\].initial: must lie in \[min, max\]"),
    ({"parameters": {"material.yield_stress": {"initial": 1.0, "min": -1.0, "max": 2.0}},
      "target": {"synthetic": {"material.yield_stress": 1.0}}},
     r"^material.yield_stress: must be finite and > 0, got -1.0 \(calibration, lower bound: "),
    ({"optimiser": {"method": "lm"}}, r"^optimiser.method: must be one of \['trf', 'dogbox'\]"),
    ({"optimiser": {"steps": 3}}, r"^optimiser.steps: unknown key"),
    ({"target": {"file": "t.csv", "synthetic": {}}}, r"^target: give exactly one of"),
    ({"seeds": [1, 1]}, r"^seeds: lists a seed twice"),
    ({"parameters": {"particles.seed": {"initial": 1.0, "min": 0.0, "max": 2.0}}},
     r"^parameters: 'particles.seed' is the seed key"),
])
def test_bad_calibration_files_name_the_key(change: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_calibration(_doc(**change), ROOT / "examples" / "calibrate_synthetic.toml")


def test_target_csv_is_checked(tmp_path: Path) -> None:
    f = tmp_path / "t.csv"
    f.write_text("relative_density,axial_stress\n0.6,1.0\n0.7,2.0\n0.65,3.0\n")
    with pytest.raises(ConfigError, match="must increase strictly"):
        tg.read_csv(f)
    f.write_text("density,axial_stress\n0.6,1.0\n0.7,2.0\n")
    with pytest.raises(ConfigError, match="no column 'relative_density'"):
        tg.read_csv(f)
    t = tg.Target(np.array([0.6, 0.7]), np.array([1.0, 2.0]), np.array([0.5, 4.0]))
    tg.write_csv(t, f)
    back = tg.read_csv(f)
    np.testing.assert_array_equal(back.vector(True), [1.0, 2.0, 0.5, 4.0])
    np.testing.assert_array_equal(back.scales(True), [2.0, 2.0, 4.0, 4.0])


@settings(derandomize=True, max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n_seeds=st.integers(2, 6))
def test_uncertainty_of_a_linear_model_is_the_seed_spread_of_the_optimum(seed: int, n_seeds: int) -> None:
    """Per-seed residuals r_s = J d_s: the fit of the mean moves with the mean d_s, of std std(d)/sqrt(S)."""
    rng = np.random.default_rng(seed)
    jac = rng.normal(size=(12, 2))
    offsets = rng.normal(size=(n_seeds, 2)) * [0.1, 0.3]
    per_seed = offsets @ jac.T
    params = [Parameter("a.x", 2.0, 0.0, 10.0), Parameter("a.y", 50.0, 0.0, 500.0)]
    obj = SimpleNamespace(spec=SimpleNamespace(parameters=params))
    got = uncertainty(obj, SimpleNamespace(per_seed=per_seed), jac)  # type: ignore[arg-type]
    want = np.sqrt(np.var(offsets, axis=0, ddof=1) / n_seeds) * [2.0, 50.0]
    np.testing.assert_allclose([got["a.x"], got["a.y"]], want, rtol=1e-9)


class _Analytic:
    """An Objective stand-in with a closed-form residual that is rough away from its zero at ``truth``."""

    def __init__(self, truth: np.ndarray, steps: tuple[float, ...], budget: int = 200) -> None:
        from hedgehog.calibration.spec import OptimiserSpec

        self.truth = truth
        self.jac = np.array([[1.0, 0.3], [0.2, 1.0], [0.5, -0.4], [1.0, 1.0]])
        params = [Parameter("a.x", 3.5, 0.5, 20.0), Parameter("a.y", 90.0, 0.0, 600.0)]
        self.spec = SimpleNamespace(parameters=params,
                                    optimiser=OptimiserSpec(diff_steps=steps, max_evaluations=budget))
        self.cache: dict = {}
        self.budget = budget

    def _eval(self, x: np.ndarray) -> object:
        from hedgehog.calibration.objective import Evaluation

        d = x - self.truth
        dist = float(np.linalg.norm(d))
        base = self.jac @ d + 0.3 * dist * np.sin(dist / 0.01) * np.array([1.0, -1.0, 0.5, 0.2])
        per_seed = np.stack([base + 0.01 * np.arange(4), base - 0.01 * np.arange(4)])
        return Evaluation(index=len(self.cache), x=np.array(x), params={}, model=per_seed, residual=base,
                          per_seed=per_seed, rows=[])

    def evaluate(self, xs: list[np.ndarray], purpose: str, *, force: bool = False) -> list[object]:
        from hedgehog.calibration.objective import BudgetExhausted

        new = [x for x in xs if tuple(x) not in self.cache]
        if new and not force and len(self.cache) + len(new) > self.budget:
            raise BudgetExhausted("budget")
        for x in new:
            self.cache[tuple(x)] = self._eval(x)
        return [self.cache[tuple(x)] for x in xs]

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self.evaluate([x], "point")[0].residual


def test_staged_fit_reaches_the_zero_of_a_rough_misfit() -> None:
    from hedgehog.calibration.fit import fit

    truth = np.array([5.0 / 3.5, 150.0 / 90.0])
    obj = _Analytic(truth, (0.2, 0.05))
    result = fit(obj)  # type: ignore[arg-type]
    np.testing.assert_allclose(result.best.x, truth, rtol=1e-4)
    assert len(obj.cache) <= obj.budget + 5 * 3  # the final stencils may exceed the budget
    assert result.uncertainty["a.x"] > 0


def test_fit_stops_at_the_budget_with_the_best_candidate() -> None:
    from hedgehog.calibration.fit import fit

    obj = _Analytic(np.array([5.0 / 3.5, 150.0 / 90.0]), (0.2, 0.05), budget=8)
    result = fit(obj)  # type: ignore[arg-type]
    assert "max_evaluations" not in result.message or not result.success
    assert result.best.cost == min(e.cost for e in obj.cache.values())
    assert len(obj.cache) <= 8 + 5 * 3
