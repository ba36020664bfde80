"""The misfit of a candidate: every seed's run against the target, candidates run in parallel on Dask.

A candidate ``x`` (the fitted parameters over their scales) runs on every seed; each seed's
run gives its stresses at the target densities (:func:`~hedgehog.calibration.target.model_vector`),
and the residual is the mean over the seeds minus the target, divided by the target's largest
stress of that kind (axial, lateral): dimensionless, comparable between kinds. Where a run
does not reach a target density (it failed, or stopped early) the entry is :data:`PENALTY`.
A batch of candidates (a finite-difference stencil) is submitted at once, so all its runs
execute concurrently. Evaluations are cached by ``x``; each is a line of the fit history.
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from hedgehog.analysis import HECKEL_MIN_FRACTION, read_curve
from hedgehog.calibration.spec import CalibrationSpec
from hedgehog.calibration.target import Target, model_vector
from hedgehog.errors import HedgehogError
from hedgehog.io.atomic import atomic_write_text
from hedgehog.sweeps.execute import run_specs
from hedgehog.sweeps.record import is_done
from hedgehog.sweeps.spec import make_run
from hedgehog.sweeps.task import reused_row

#: Residual of a target point a run does not reach (in units of the target's largest stress).
PENALTY = 1.0


@attrs.define
class Evaluation:
    """One candidate: its parameters, the per-seed model vectors (Pa) and the residuals (dimensionless)."""

    index: int
    x: np.ndarray
    params: dict[str, float]
    model: np.ndarray            #: (seeds, points) stresses (Pa), NaN where not reached
    residual: np.ndarray         #: mean over seeds, as least_squares sees it
    per_seed: np.ndarray         #: (seeds, points) residual of each seed
    rows: list[dict[str, Any]]

    @property
    def cost(self) -> float:
        """``0.5 * sum(residual**2)``, scipy's cost."""
        return 0.5 * float(self.residual @ self.residual)

    @property
    def failed(self) -> int:
        return sum(r.get("status") != "finished" for r in self.rows)


class BudgetExhausted(HedgehogError):
    """The fit asked for more candidates than ``optimiser.max_evaluations``."""


class Objective:
    """Residuals of candidates, evaluated as Dask tasks through ``client``, cached and logged."""

    def __init__(self, client: Any, spec: CalibrationSpec, target: Target, out_dir: Path,
                 progress: bool = False) -> None:
        self.client = client
        self.spec = spec
        self.target = target
        self.out_dir = out_dir
        self.progress = progress
        self.lateral = spec.target.lateral and target.lateral is not None
        self.values = target.vector(self.lateral)
        self.scale = target.scales(self.lateral)
        self.cache: dict[tuple[float, ...], Evaluation] = {}
        self.history: list[dict[str, Any]] = []
        self.n_runs = 0
        self.n_reused = 0
        self.clock = time.perf_counter()
        self.budget = spec.optimiser.max_evaluations

    def params(self, x: np.ndarray) -> dict[str, float]:
        return {p.key: float(xi * p.scale) for p, xi in zip(self.spec.parameters, x, strict=True)}

    def evaluate(self, xs: Sequence[np.ndarray], purpose: str, *, force: bool = False) -> list[Evaluation]:
        """The evaluations of ``xs`` (cached ones reused; the new ones run together on Dask)."""
        new: list[np.ndarray] = []
        for x in xs:
            if tuple(x) not in self.cache and all(tuple(x) != tuple(n) for n in new):
                new.append(np.array(x, dtype=float))
        if new and not force and len(self.cache) + len(new) > self.budget:
            raise BudgetExhausted(f"optimiser.max_evaluations = {self.budget} reached")
        specs: dict[int, list[Any]] = {}
        for x in new:
            k = len(self.cache) + len(specs)
            values = self.params(x)
            specs[k] = [make_run(self.spec.base, {**values, self.spec.seed_key: s}, k,
                                 self.out_dir / "runs" / f"c{k:04d}_s{s}", self.spec.source,
                                 f"calibration candidate {k}") for s in self.spec.seeds]
        flat = [r for group in specs.values() for r in group]
        todo = [r for r in flat if not is_done(r.run_dir, r.fingerprint)]
        done = {r.run_dir: reused_row(r, HECKEL_MIN_FRACTION) for r in flat if r not in todo}
        rows = run_specs(self.client, todo, heckel_min_fraction=HECKEL_MIN_FRACTION, progress=self.progress,
                         desc=purpose) if todo else []
        self.n_runs += len(todo)
        self.n_reused += len(done)
        by_dir = {**done, **{r["run_dir"]: r for r in rows}}
        for (k, group), x in zip(specs.items(), new, strict=True):
            ev = self._evaluation(k, x, [by_dir[r.run_dir] for r in group])
            self.cache[tuple(x)] = ev
            self.history.append({"candidate": k, "purpose": purpose, **ev.params, "cost": ev.cost,
                                 "rms": math.sqrt(2.0 * ev.cost / len(ev.residual)),
                                 "failed_runs": ev.failed, "elapsed": time.perf_counter() - self.clock})
        if new:
            self.write_history()
        return [self.cache[tuple(x)] for x in xs]

    def write_history(self) -> None:
        """``fit_history.csv`` in the output folder, rewritten atomically after every batch."""
        import pandas as pd

        buf = io.StringIO()
        pd.DataFrame(self.history).to_csv(buf, index=False)
        atomic_write_text(self.out_dir / "fit_history.csv", buf.getvalue())

    def _evaluation(self, k: int, x: np.ndarray, rows: list[dict[str, Any]]) -> Evaluation:
        model = []
        for row in rows:
            try:
                model.append(model_vector(read_curve(row["run_dir"]), self.target, self.lateral))
            except (HedgehogError, OSError):
                model.append(np.full(len(self.values), np.nan))
        m = np.array(model)
        per_seed = np.where(np.isfinite(m), (m - self.values) / self.scale, PENALTY)
        return Evaluation(index=k, x=np.array(x), params=self.params(x), model=m,
                          residual=per_seed.mean(axis=0), per_seed=per_seed, rows=rows)

    def residual(self, x: np.ndarray) -> np.ndarray:
        """The mean residual at ``x`` (scipy's ``fun``)."""
        return self.evaluate([x], "point")[0].residual
