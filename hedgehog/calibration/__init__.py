"""Calibration of law (and any other config) parameters to target compaction curves, on Dask.

``hedgehog calibrate CALIBRATE.toml`` and :func:`hedgehog.calibrate` (docs/sweeps.md). The
modules: :mod:`.spec` (the calibration file), :mod:`.target` (target curves: a CSV, or made by
hedgehog with known parameters), :mod:`.objective` (residuals; candidates run in parallel as
Dask tasks), :mod:`.fit` (scipy.optimize.least_squares with a parallel finite-difference
Jacobian; the uncertainty from the spread over seeds), :mod:`.figure`, :mod:`.api`.
"""

from __future__ import annotations

from typing import Any


def calibrate(*args: Any, **kwargs: Any) -> Any:
    """:func:`hedgehog.calibration.api.calibrate` (imported on first use)."""
    from hedgehog.calibration.api import calibrate as _calibrate

    return _calibrate(*args, **kwargs)


__all__ = ["calibrate"]
