"""The calibration figure: target against fitted (and initial) curves, axial and lateral stress.

Markers: the target. Solid line: the mean over the seeds at the fitted parameters, with the
band between the seeds' extremes. Dashed: the mean at the initial values. Agg canvas, PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hedgehog.calibration.objective import Evaluation
from hedgehog.calibration.target import Target
from hedgehog.io.atomic import atomic_path


def plot_fit(target: Target, fitted: Evaluation, initial: Evaluation | None, lateral: bool,
             path: str | Path, title: str = "") -> Path:
    """Draw the target and the fitted curves into ``path``."""
    from matplotlib.figure import Figure

    n = len(target.density)
    kinds = [("axial stress (Pa)", target.axial, slice(0, n))]
    if lateral and target.lateral is not None:
        kinds.append(("lateral stress (Pa)", target.lateral, slice(n, 2 * n)))
    fig = Figure(figsize=(5.2 * len(kinds), 4.2), dpi=110, layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(kinds)))
    d = target.density
    for ax, (label, values, sl) in zip(axes, kinds, strict=True):
        m = fitted.model[:, sl]
        ax.fill_between(d, np.nanmin(m, axis=0), np.nanmax(m, axis=0), color="C0", alpha=0.2,
                        label=f"fitted, range over {m.shape[0]} seeds")
        ax.plot(d, np.nanmean(m, axis=0), "-", color="C0", label="fitted, mean over seeds")
        if initial is not None:
            ax.plot(d, np.nanmean(initial.model[:, sl], axis=0), "--", color="0.5", label="initial values")
        ax.plot(d, values, "o", color="C3", ms=4, label="target")
        ax.set_xlabel("relative density D")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    text = ", ".join(f"{k} = {v:.4g}" for k, v in fitted.params.items())
    fig.suptitle((title + "\n" if title else "") + "fitted: " + text, fontsize=9)
    out = Path(path)
    with atomic_path(out, fsync=False) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return out
