"""hedgehog.analysis against closed forms: a history.csv made from known curves gives back their values."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hedgehog import analysis
from hedgehog.io.history import columns_for

WIDTH = 4.0  # m
K, A = 0.2, 0.7  # Heckel slope (1/Pa) and intercept of the made-up loading curve


def _f(x: float) -> str:
    return repr(float(x))


def _write_run(folder: Path, *, ratio: float = 0.9, recovery: float = 0.1) -> dict[str, np.ndarray]:
    """A die history: Heckel-exact loading from D = 0.55 to 0.8, then an unloading by ``recovery``."""
    cols = columns_for(["bottom", "right", "top", "left"])
    d_load = np.linspace(0.55, 0.8, 26)
    sigma = (-np.log1p(-d_load) - A) / K                 # ln(1/(1-D)) = K sigma + A
    area = 0.8 * WIDTH * 10.0                            # particle area (m^2), constant
    h_load = area / (d_load * WIDTH)
    h_min = h_load[-1]
    h_unload = h_min * (1.0 + recovery * np.linspace(0.1, 1.0, 10))
    h = np.concatenate([h_load, h_unload])
    sig = np.concatenate([sigma, np.linspace(sigma[-1] * 0.5, 0.0, 10)])
    lateral = 0.5 * sig
    stage = ["compact"] * len(h_load) + ["unload"] * len(h_unload)
    lines = [",".join(cols)]
    for k in range(len(h)):
        top = sig[k] * WIDTH
        row = {"step": str(10 * k), "time": _f(1.0 * k), "stage": stage[k], "punch_position": _f(h[k]),
               "F_bottom_x": "0.0", "F_bottom_y": _f(-ratio * top), "F_right_x": _f(lateral[k] * h[k]),
               "F_right_y": "0.0", "F_top_x": "0.0", "F_top_y": _f(top),
               "F_left_x": _f(-lateral[k] * h[k]), "F_left_y": "0.0",
               "relative_density": _f(area / (WIDTH * h[k])), "area_ratio": _f(1.0 - 0.001 * k),
               "axial_stress": _f(sig[k]), "elastic_energy": "0.0", "plastic_work": "0.0", "n_contacts": "3"}
        lines.append(",".join(row[c] for c in cols))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "history.csv").write_text("\n".join(lines) + "\n")
    (folder / "run.json").write_text(json.dumps({
        "status": "finished", "steps": 10 * (len(h) - 1), "die": {"width": WIDTH, "height": h[0]},
        "config": {"die": {"width": WIDTH, "stages": [{"kind": "compact", "name": "compact"},
                                                       {"kind": "unload", "name": "unload"}]}}}))
    return {"d": d_load, "sigma": sigma, "h": h}


def test_heckel_fit_recovers_slope_and_intercept(tmp_path: Path) -> None:
    made = _write_run(tmp_path)
    curve = analysis.read_curve(tmp_path)
    d, s, _ = curve.loading_branch()
    np.testing.assert_allclose(d, made["d"], rtol=1e-12)
    fit = analysis.heckel_fit(d, s, min_fraction=0.0)
    assert fit.slope == pytest.approx(K, rel=1e-9)
    assert fit.intercept == pytest.approx(A, rel=1e-9)
    assert fit.yield_pressure == pytest.approx(1.0 / K, rel=1e-9)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert fit.n_points == len(made["d"])


def test_summary_quantities_are_the_made_ones(tmp_path: Path) -> None:
    made = _write_run(tmp_path, ratio=0.85, recovery=0.12)
    out = analysis.summarize_run(tmp_path)
    assert set(out) == set(analysis.SUMMARY_UNITS)
    assert out["spring_back"] == pytest.approx(0.12, rel=1e-9)
    assert out["force_ratio"] == pytest.approx(0.85, rel=1e-12)
    assert out["max_density"] == pytest.approx(0.8, rel=1e-12)
    assert out["final_density"] == pytest.approx(0.8 / 1.12, rel=1e-9)
    assert out["peak_axial_stress"] == pytest.approx(made["sigma"].max(), rel=1e-12)
    assert out["peak_punch_force"] == pytest.approx(made["sigma"].max() * WIDTH, rel=1e-12)
    assert out["peak_lateral_stress"] == pytest.approx(0.5 * made["sigma"].max(), rel=1e-12)
    assert out["heckel_slope"] == pytest.approx(K, rel=1e-9)      # above 20 % of the peak: still exact
    assert out["area_ratio"] == pytest.approx(1.0 - 0.001 * (len(made["h"]) - 1))
    assert out["n_steps"] == 10 * (len(made["h"]) - 1)


def test_stress_at_density_interpolates_the_loading_branch(tmp_path: Path) -> None:
    made = _write_run(tmp_path)
    curve = analysis.read_curve(tmp_path)
    q = np.array([0.5, 0.6, 0.655, 0.8, 0.81])
    got = analysis.stress_at_density(curve, q)
    want = np.interp(q[1:4], made["d"], made["sigma"])
    assert math.isnan(got[0]) and math.isnan(got[-1])
    np.testing.assert_allclose(got[1:4], want, rtol=1e-12)
    np.testing.assert_allclose(analysis.stress_at_density(curve, q[1:4], lateral=True), 0.5 * want, rtol=1e-9)


def test_loading_branch_keeps_only_new_densities() -> None:
    d = np.array([0.5, 0.52, 0.51, 0.52, 0.55, 0.54, 0.6])
    n = len(d)
    c = analysis.CompactionCurve(density=d, axial_stress=np.arange(n, dtype=float),
                                 lateral_stress=np.zeros(n), punch_position=np.ones(n), area_ratio=np.ones(n),
                                 force_bottom=np.zeros(n),
                                 force_top=np.zeros(n), stage=np.array(["compact"] * n),
                                 loading=np.ones(n, dtype=bool), width=1.0)
    dd, s, _ = c.loading_branch()
    assert np.all(np.diff(dd) > 0)
    np.testing.assert_array_equal(s, [0.0, 1.0, 4.0, 6.0])


def test_a_folder_without_history_gives_nans(tmp_path: Path) -> None:
    out = analysis.summarize_run(tmp_path)
    assert all(math.isnan(v) for v in out.values())
    with pytest.raises(analysis.ValidationError, match=r"history\.csv"):
        analysis.read_curve(tmp_path)
