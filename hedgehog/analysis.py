"""Compaction-curve analysis of a run folder: the quantities a powder technologist reads off a die test.

Everything is computed from a run's ``history.csv`` and ``run.json`` (docs/output.md), so it
works on any finished or failed run folder, on this machine or copied from a cluster:

- the compaction curve: relative density ``D`` (particle area over die area, docs/model.md §4),
  axial stress ``sigma_a`` (punch force over die width, Pa) and lateral stress
  ``sigma_l = (F_right_x - F_left_x) / (2 h)`` (mean side-wall force over the wall height ``h``
  in contact, the punch position; Pa), on the loading branch (the compact stages) and over the run;
- the Heckel fit ``ln(1 / (1 - D)) = k sigma_a + A`` on the loading branch above a fraction of the
  peak stress; ``1 / k`` is the Heckel yield pressure (Pa);
- the axial spring-back ``(h_end - h_min) / h_min`` (dimensionless) of the unloading;
- the force transmission ``-F_bottom_y / F_top_y`` at the end of compaction (1 when quasi-static,
  docs/model.md §5), and the area ratio (total particle area over its initial value).

:func:`summarize_run` returns all of them as one flat dict (the columns of a sweep's table).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from hedgehog.errors import ValidationError
from hedgehog.io.history import read_history

#: Default lower end of the Heckel fit, as a fraction of the peak axial stress (the linear region
#: of a Heckel plot starts once particles deform plastically, well above the first contacts).
HECKEL_MIN_FRACTION = 0.2


@attrs.frozen
class CompactionCurve:
    """One run's measured curve, one entry per ``history.csv`` line.

    ``density`` (-), ``axial_stress`` and ``lateral_stress`` (Pa), ``punch_position`` (m),
    ``area_ratio`` (-), the forces ``F_bottom_y``, ``F_top_y`` (N/m), ``stage`` names and
    ``loading`` (True on the lines of a compact stage).
    """

    density: np.ndarray
    axial_stress: np.ndarray
    lateral_stress: np.ndarray
    punch_position: np.ndarray
    area_ratio: np.ndarray
    force_bottom: np.ndarray
    force_top: np.ndarray
    stage: np.ndarray
    loading: np.ndarray
    width: float

    def __len__(self) -> int:
        return len(self.density)

    def loading_branch(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(D, sigma_a, sigma_l)`` on the compact stages, with ``D`` strictly increasing.

        Lines where the density does not exceed every earlier one (a step of the punch that
        did not densify, or the start of a later compact stage below the earlier peak) are
        dropped, so that the curve is a function of ``D`` for interpolation.
        """
        d = self.density[self.loading]
        keep = np.zeros(len(d), dtype=bool)
        if len(d):
            prior = np.maximum.accumulate(np.concatenate([[-np.inf], d[:-1]]))
            keep = d > prior
        return d[keep], self.axial_stress[self.loading][keep], self.lateral_stress[self.loading][keep]


@attrs.frozen
class HeckelFit:
    """``ln(1/(1-D)) = slope * sigma_a + intercept``: ``slope`` (1/Pa), ``yield_pressure = 1/slope`` (Pa)."""

    slope: float
    intercept: float
    r2: float
    n_points: int

    @property
    def yield_pressure(self) -> float:
        return 1.0 / self.slope if self.slope > 0.0 else math.nan


def read_run_json(run_dir: str | Path) -> dict[str, Any]:
    """``run.json`` of a run folder ({} when missing or unreadable: a run killed before it wrote one)."""
    path = Path(run_dir) / "run.json"
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _compact_stage_names(info: dict[str, Any]) -> set[str]:
    stages = info.get("config", {}).get("die", {}).get("stages") or []
    names = {s.get("name") for s in stages if isinstance(s, dict) and s.get("kind") == "compact"}
    return {n for n in names if n} or {"compact"}


def read_curve(run_dir: str | Path) -> CompactionCurve:
    """The compaction curve of a run folder (:class:`ValidationError` when it has no die history)."""
    run_dir = Path(run_dir)
    hist = read_history(run_dir / "history.csv")
    needed = ("relative_density", "axial_stress", "punch_position", "F_left_x", "F_right_x",
              "F_bottom_y", "F_top_y")
    missing = [c for c in needed if c not in hist]
    if missing:
        raise ValidationError(str(run_dir / "history.csv"),
                              f"has no die columns {missing} (is it the folder of a die run with "
                              "'history' in output.formats?)")
    info = read_run_json(run_dir)
    h = hist["punch_position"]
    width = float(info.get("die", {}).get("width") or info.get("config", {}).get("die", {}).get("width")
                  or math.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        lateral = np.where(h > 0.0, 0.5 * (hist["F_right_x"] - hist["F_left_x"]) / h, np.nan)
    stage = hist["stage"]
    loading = np.isin(stage, sorted(_compact_stage_names(info)))
    return CompactionCurve(density=hist["relative_density"], axial_stress=hist["axial_stress"],
                           lateral_stress=lateral, punch_position=h, area_ratio=hist["area_ratio"],
                           force_bottom=hist["F_bottom_y"], force_top=hist["F_top_y"], stage=stage,
                           loading=loading, width=width)


def heckel_fit(density: np.ndarray, axial_stress: np.ndarray,
               min_fraction: float = HECKEL_MIN_FRACTION) -> HeckelFit:
    """Least-squares line of ``ln(1/(1-D))`` against ``sigma_a`` where ``sigma_a >= min_fraction * max``.

    NaN fields when fewer than 3 points qualify or the stress does not vary.
    """
    d = np.asarray(density, dtype=float)
    s = np.asarray(axial_stress, dtype=float)
    ok = np.isfinite(d) & np.isfinite(s) & (d < 1.0)
    if not ok.any():
        return HeckelFit(math.nan, math.nan, math.nan, 0)
    peak = float(np.max(s[ok]))
    sel = ok & (s >= min_fraction * peak) & (s > 0.0)
    n = int(sel.sum())
    if n < 3 or np.ptp(s[sel]) == 0.0:
        return HeckelFit(math.nan, math.nan, math.nan, n)
    x, y = s[sel], -np.log1p(-d[sel])
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / tot if tot > 0.0 else math.nan
    return HeckelFit(float(slope), float(intercept), r2, n)


def spring_back(curve: CompactionCurve) -> float:
    """Axial spring-back ``(h_end - h_min) / h_min`` after the densest point (NaN without unloading)."""
    h = curve.punch_position
    if not len(h):
        return math.nan
    k = int(np.argmin(h))
    if k == len(h) - 1 or not np.any(~curve.loading[k + 1:]):
        return math.nan
    return float((h[-1] - h[k]) / h[k])


def _end_of_compaction(curve: CompactionCurve) -> int | None:
    idx = np.flatnonzero(curve.loading)
    return int(idx[-1]) if len(idx) else None


def force_ratio(curve: CompactionCurve) -> float:
    """``-F_bottom_y / F_top_y`` at the end of compaction (1 when quasi-static; docs/model.md §5)."""
    k = _end_of_compaction(curve)
    if k is None or curve.force_top[k] == 0.0:
        return math.nan
    return float(-curve.force_bottom[k] / curve.force_top[k])


def stress_at_density(curve: CompactionCurve, densities: Sequence[float] | np.ndarray,
                      lateral: bool = False) -> np.ndarray:
    """Axial (or lateral) stress (Pa) on the loading branch at ``densities``; NaN outside its range."""
    d, sa, sl = curve.loading_branch()
    q = np.asarray(densities, dtype=float)
    if len(d) < 2:
        return np.full(q.shape, np.nan)
    return np.interp(q, d, sl if lateral else sa, left=np.nan, right=np.nan)


#: The summary columns of :func:`summarize_run`, with their units.
SUMMARY_UNITS: dict[str, str] = {
    "max_density": "-", "final_density": "-", "peak_axial_stress": "Pa", "peak_punch_force": "N/m",
    "peak_lateral_stress": "Pa", "spring_back": "-", "force_ratio": "-", "heckel_slope": "1/Pa",
    "heckel_intercept": "-", "heckel_yield_pressure": "Pa", "heckel_r2": "-", "area_ratio": "-",
    "n_steps": "-",
}


def summarize_curve(curve: CompactionCurve, heckel_min_fraction: float = HECKEL_MIN_FRACTION
                    ) -> dict[str, float]:
    """The summary quantities of :data:`SUMMARY_UNITS` (NaN where a curve does not define one)."""
    nan = math.nan
    if not len(curve):
        return {k: nan for k in SUMMARY_UNITS}
    d, sa, _ = curve.loading_branch()
    fit = heckel_fit(d, sa, heckel_min_fraction)
    k = _end_of_compaction(curve)
    peak = float(np.nanmax(curve.axial_stress)) if np.isfinite(curve.axial_stress).any() else nan
    return {
        "max_density": float(curve.density[k]) if k is not None else nan,
        "final_density": float(curve.density[-1]),
        "peak_axial_stress": peak,
        "peak_punch_force": peak * curve.width,
        "peak_lateral_stress": float(np.nanmax(curve.lateral_stress)) if np.isfinite(
            curve.lateral_stress).any() else nan,
        "spring_back": spring_back(curve),
        "force_ratio": force_ratio(curve),
        "heckel_slope": fit.slope,
        "heckel_intercept": fit.intercept,
        "heckel_yield_pressure": fit.yield_pressure,
        "heckel_r2": fit.r2,
        "area_ratio": float(curve.area_ratio[-1]),
        "n_steps": nan,
    }


def summarize_run(run_dir: str | Path, heckel_min_fraction: float = HECKEL_MIN_FRACTION) -> dict[str, float]:
    """:func:`summarize_curve` of a run folder, with ``n_steps`` from its ``run.json``.

    A folder without a usable history (a run that failed before its first line) gives NaNs.
    """
    try:
        curve = read_curve(run_dir)
    except ValidationError:
        out = {k: math.nan for k in SUMMARY_UNITS}
    else:
        out = summarize_curve(curve, heckel_min_fraction)
    steps = read_run_json(run_dir).get("steps")
    out["n_steps"] = float(steps) if isinstance(steps, int | float) else math.nan
    return out
