"""The fit: :func:`scipy.optimize.least_squares` with a Jacobian whose columns run in parallel on Dask.

Why this optimiser: the misfit is a sum of squared residuals of a curve, the case a
Gauss-Newton trust-region method (``trf``, bounded) is made for; it uses the residual vector,
not just its sum, and converges fast near a zero-residual minimum, where a derivative-free or
Bayesian optimiser sees one number per candidate.
Each iteration needs the residual at one point and its Jacobian by finite differences: the
perturbed candidates (times the seeds) are independent runs, submitted as one batch of Dask
tasks (:meth:`Objective.evaluate`), so all of them execute at once. Central differences
(default; ``2p`` candidates, second-order accurate) cost no more wall time than forward ones
(``p`` candidates) once there are ``2p x seeds`` workers; forward differences halve the runs
on a small machine.

A DEM misfit is rough away from its minimum: a changed parameter moves the particles'
rearrangements, so a small finite-difference step can see a local wiggle instead of the
trend (measured in docs/sweeps.md). The fit therefore runs in stages of decreasing relative
step ``diff_step`` (default 20 % then 5 %), each a ``least_squares`` run from the best
candidate so far: implicit filtering (C. T. Kelley, *Implicit Filtering*, SIAM 2011), the large
step smoothing over the roughness, the small one refining the minimum. At a bound the
difference is one-sided.

Uncertainty (the spread over seeds): with ``J`` the Jacobian of the mean residual and
``Sigma`` the sample covariance over the ``S`` seeds of the per-seed residuals at the fit,
the linearised covariance of the fitted ``x`` is ``A (Sigma / S) A^T`` with ``A = pinv(J)``:
how far the fit would move for another draw of ``S`` random packings. Reported is its square
root per parameter (one standard deviation, in the parameter's unit); NaN with one seed.
"""

from __future__ import annotations

import math
from typing import Any

import attrs
import numpy as np

from hedgehog.calibration.objective import BudgetExhausted, Evaluation, Objective

#: Jacobians at most evaluated after the optimiser stopped (each at the best candidate so far).
FINAL_STENCILS = 3


@attrs.frozen
class FitResult:
    best: Evaluation
    jacobian: np.ndarray          #: d(mean residual)/dx at ``best``
    uncertainty: dict[str, float]  #: one standard deviation per parameter (its unit)
    message: str
    success: bool
    iterations: int


def _steps(x: np.ndarray, lower: np.ndarray, upper: np.ndarray, diff_step: float) -> np.ndarray:
    """Forward steps, turned backward where the forward point would leave the bounds."""
    h = diff_step * np.maximum(1.0, np.abs(x))
    return np.where(x + h <= upper, h, -h)


def jacobian(obj: Objective, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, diff_step: float,
             difference: str = "central", force: bool = False) -> np.ndarray:
    """Finite-difference Jacobian of the mean residual at ``x``; the whole stencil runs as one Dask batch.

    ``central``: ``(r(x + h e_j) - r(x - h e_j)) / 2h`` (one-sided where a bound is in the way),
    second-order accurate, 2p candidates; ``forward``: ``(r(x + h e_j) - r(x)) / h``, p candidates.
    """
    n = len(x)
    eye = np.eye(n)
    h = diff_step * np.maximum(1.0, np.abs(x))
    if difference == "forward":
        h = _steps(x, lower, upper, diff_step)
        plus, minus = [x + h[j] * eye[j] for j in range(n)], [x] * n
    else:
        up = np.minimum(x + h, upper)
        down = np.maximum(x - h, lower)
        plus, minus = [np.where(eye[j] > 0, up, x) for j in range(n)], [np.where(eye[j] > 0, down, x)
                                                                        for j in range(n)]
    evs = obj.evaluate([x, *plus, *minus], "jacobian", force=force)
    cols = []
    for j in range(n):
        step = plus[j][j] - minus[j][j]
        cols.append((evs[1 + j].residual - evs[1 + n + j].residual) / step)
    return np.stack(cols, axis=1)


def uncertainty(obj: Objective, best: Evaluation, jac: np.ndarray) -> dict[str, float]:
    """One standard deviation of each fitted parameter from the seed-to-seed spread (module docstring)."""
    s = best.per_seed.shape[0]
    keys = [p.key for p in obj.spec.parameters]
    if s < 2:
        return {k: math.nan for k in keys}
    sigma = np.cov(best.per_seed, rowvar=False) / s
    a = np.linalg.pinv(jac)
    cov = a @ sigma @ a.T
    scales = np.array([p.scale for p in obj.spec.parameters])
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * scales
    return dict(zip(keys, (float(v) for v in std), strict=True))


def fit(obj: Objective) -> FitResult:
    """Minimise the misfit from the initial values within the bounds, one stage per step size; then the
    uncertainty.

    Each stage is a :func:`scipy.optimize.least_squares` run with the finite-difference step of
    that stage, started from the best candidate so far (implicit filtering: a large step sees the
    trend of a rough objective, the following smaller ones refine the minimum).
    """
    from scipy.optimize import least_squares

    spec = obj.spec
    opt = spec.optimiser
    x = np.array([p.initial / p.scale for p in spec.parameters])
    lower = np.array([p.lower / p.scale for p in spec.parameters])
    upper = np.array([p.upper / p.scale for p in spec.parameters])
    iterations = 0
    message, success = "", False
    for stage, step in enumerate(opt.diff_steps):
        last = stage == len(opt.diff_steps) - 1

        def jac(x: np.ndarray, step: float = step) -> np.ndarray:
            nonlocal iterations
            iterations += 1
            return jacobian(obj, x, lower, upper, step, opt.difference)

        try:
            res: Any = least_squares(obj.residual, x, jac=jac, bounds=(lower, upper), method=opt.method,
                                     xtol=opt.xtol if last else max(opt.xtol, 0.5 * step), ftol=opt.ftol,
                                     gtol=1e-10, x_scale=1.0)
            message, success = str(res.message), bool(res.success)
        except BudgetExhausted as exc:
            message, success = str(exc), False
            break
        x = min(obj.cache.values(), key=lambda e: e.cost).x
    best = min(obj.cache.values(), key=lambda e: e.cost)
    for _ in range(FINAL_STENCILS):  # the Jacobian at the best candidate; its stencil may find a better one
        jac_best = jacobian(obj, best.x, lower, upper, opt.diff_steps[-1], opt.difference, force=True)
        better = min(obj.cache.values(), key=lambda e: e.cost)
        if better is best:
            break
        best = better
    return FitResult(best=best, jacobian=jac_best, uncertainty=uncertainty(obj, best, jac_best),
                     message=message, success=success, iterations=iterations)
