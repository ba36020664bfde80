"""The Heckel analysis of a die compaction: ``ln(1/(1 - D))`` against the axial stress on the loading branch.

Heckel (Trans. Metall. Soc. AIME 221, 1961) found that for many powders
``ln(1 / (1 - D)) = k sigma_a + A`` over the plastic part of the compaction: ``D`` the
relative density (docs/model.md §4), ``sigma_a`` the axial stress (punch force over die
width, Pa), ``k`` (1/Pa) the Heckel slope and ``1/k`` the Heckel yield pressure (Pa),
roughly three times the yield stress of the particles' material for ductile powders.

The fit is a least-squares line over the lines of ``history.csv`` in the compact stages
where the density exceeds every earlier one and the stress is at least
:data:`HECKEL_MIN_FRACTION` of its peak (below, particles rearrange rather than deform).
The same definition as ``hedgehog.analysis.heckel_fit`` of the sweep tools, with which it is
to be merged.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import attrs
import numpy as np

from hedgehog.io.history import read_history

#: Lower end of the fit as a fraction of the peak axial stress.
HECKEL_MIN_FRACTION = 0.2


@attrs.frozen
class HeckelFit:
    """``ln(1/(1-D)) = slope * sigma_a + intercept`` over ``n_points`` points; NaN fields when undefined.

    ``slope`` in 1/Pa, ``intercept`` and ``r2`` dimensionless.
    """

    slope: float
    intercept: float
    r2: float
    n_points: int

    @property
    def yield_pressure(self) -> float:
        """``1 / slope`` (Pa), NaN unless the slope is positive."""
        return 1.0 / self.slope if self.slope > 0.0 else math.nan


def heckel_y(density: np.ndarray) -> np.ndarray:
    """``ln(1 / (1 - D))`` of relative densities ``D < 1``."""
    return -np.log1p(-np.asarray(density, dtype=float))


def heckel_fit(density: np.ndarray, axial_stress: np.ndarray,
               min_fraction: float = HECKEL_MIN_FRACTION) -> HeckelFit:
    """Least-squares line of ``ln(1/(1-D))`` against ``sigma_a`` (Pa) where ``sigma_a >= min_fraction * max``.

    NaN fields when fewer than 3 points qualify or the stress does not vary.
    """
    d = np.asarray(density, dtype=float)
    s = np.asarray(axial_stress, dtype=float)
    ok = np.isfinite(d) & np.isfinite(s) & (d < 1.0)
    if not ok.any():
        return HeckelFit(math.nan, math.nan, math.nan, 0)
    sel = ok & (s >= min_fraction * float(np.max(s[ok]))) & (s > 0.0)
    n = int(sel.sum())
    if n < 3 or np.ptp(s[sel]) == 0.0:
        return HeckelFit(math.nan, math.nan, math.nan, n)
    x, y = s[sel], heckel_y(d[sel])
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / tot if tot > 0.0 else math.nan
    return HeckelFit(float(slope), float(intercept), r2, n)


def loading_branch(hist: dict[str, np.ndarray], compact_stages: set[str] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(D, sigma_a)`` of the ``history.csv`` lines of the compact stages where ``D`` exceeds all before.

    ``compact_stages``: the names of the compact stages (default ``{"compact"}``; every line
    when the history has no stage names).
    """
    d, s = hist.get("relative_density"), hist.get("axial_stress")
    if d is None or s is None or not len(d):
        return np.zeros(0), np.zeros(0)
    stage = hist.get("stage")
    loading = np.ones(len(d), dtype=bool) if stage is None or not any(stage) else \
        np.isin(stage, sorted(compact_stages or {"compact"}))
    d, s = d[loading], s[loading]
    prior = np.maximum.accumulate(np.concatenate([[-np.inf], d[:-1]])) if len(d) else d
    keep = np.isfinite(d) & (d > prior)
    return d[keep], s[keep]


def compact_stage_names(out_dir: str | os.PathLike[str]) -> set[str]:
    """Names of the compact stages of a run folder, from its ``run.json`` (``{"compact"}`` without one)."""
    from hedgehog.io.runinfo import read_run_json

    try:
        info = read_run_json(Path(out_dir) / "run.json")
    except (OSError, ValueError):
        info = {}
    stages = (info.get("config") or {}).get("die", {}).get("stages") or []
    names = {s.get("name") or s.get("kind") for s in stages
             if isinstance(s, dict) and s.get("kind") == "compact"}
    return {n for n in names if n} or {"compact"}


def heckel_of_run(out_dir: str | os.PathLike[str], min_fraction: float = HECKEL_MIN_FRACTION) -> HeckelFit:
    """The Heckel fit of a run folder's ``history.csv`` (NaN fields without a usable compaction)."""
    hist = read_history(Path(out_dir) / "history.csv")
    d, s = loading_branch(hist, compact_stage_names(out_dir))
    return heckel_fit(d, s, min_fraction)


def describe(fit: HeckelFit, min_fraction: float = HECKEL_MIN_FRACTION) -> str:
    """One line for a run's summary."""
    where = f"compaction above {min_fraction:.0%} of the peak stress"
    if not math.isfinite(fit.slope):
        return f"Heckel fit: not enough {where} ({fit.n_points} lines)"
    return (f"Heckel fit ln(1/(1-D)) = k sigma_a + A ({where}, {fit.n_points} lines): "
            f"k = {fit.slope:.4g} 1/Pa (yield pressure 1/k = {fit.yield_pressure:.4g} Pa), "
            f"A = {fit.intercept:.4g}, R^2 = {fit.r2:.4f}")
