"""The sweep figure: every run's compaction curve and Heckel plot, coloured by a swept value.

Left: axial stress (Pa) against relative density over the whole run (loading, hold and
unloading). Right: the Heckel plot ``ln(1/(1-D))`` against axial stress on the loading branch
(docs/model.md §4 for ``D``). Numeric values get a colour bar (logarithmic when they span a
decade or more), other values a legend. Drawn with the Agg canvas, no screen needed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hedgehog.analysis import read_curve
from hedgehog.errors import ValidationError
from hedgehog.io.atomic import atomic_path

CMAP = "viridis"


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool | np.bool_) \
        and math.isfinite(float(v))


def plot_curves(rows: Sequence[Mapping[str, Any]], colour_by: str | None, path: str | Path,
                title: str = "") -> Path | None:
    """Draw the runs of ``rows`` (their ``run_dir``) into ``path`` (PNG); None when no run has a curve."""
    from matplotlib import cm, colormaps, colors
    from matplotlib.figure import Figure

    curves = []
    for row in rows:
        try:
            curves.append((row, read_curve(row["run_dir"])))
        except (ValidationError, OSError):
            continue
    curves = [(r, c) for r, c in curves if len(c)]
    if not curves:
        return None
    values = [r.get(colour_by) if colour_by else None for r, _ in curves]
    numeric = colour_by is not None and all(_is_number(v) for v in values)
    fig = Figure(figsize=(11, 4.2), dpi=110, layout="constrained")
    ax, hx = fig.subplots(1, 2)
    if numeric:
        vals = np.array(values, dtype=float)
        lo, hi = float(vals.min()), float(vals.max())
        norm: Any = colors.LogNorm(lo, hi) if lo > 0 and hi >= 10 * lo else colors.Normalize(lo, hi or 1.0)
        cmap = colormaps[CMAP]
        colour = [cmap(norm(v)) for v in vals]
    else:
        labels = sorted({str(v) for v in values})
        palette = {lab: f"C{k % 10}" for k, lab in enumerate(labels)}
        colour = [palette[str(v)] for v in values]
    seen: set[str] = set()
    for (row, c), col, v in zip(curves, colour, values, strict=True):
        label = None
        if not numeric and str(v) not in seen:
            seen.add(str(v))
            label = f"{colour_by} = {v}" if colour_by else None
        style = "-" if row.get("status") == "finished" else ":"
        ax.plot(c.density, c.axial_stress, style, color=col, lw=1.0, label=label)
        d, s, _ = c.loading_branch()
        with np.errstate(divide="ignore", invalid="ignore"):
            hx.plot(s, -np.log1p(-d), style, color=col, lw=1.0)
    ax.set_xlabel("relative density D")
    ax.set_ylabel("axial stress (Pa)")
    ax.set_title("compaction curves")
    hx.set_xlabel("axial stress (Pa)")
    hx.set_ylabel("ln(1 / (1 - D))")
    hx.set_title("Heckel plot (loading)")
    if numeric:
        sm = cm.ScalarMappable(norm=norm, cmap=CMAP)
        fig.colorbar(sm, ax=[ax, hx], label=colour_by, shrink=0.9)
    elif seen and colour_by:
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    out = Path(path)
    with atomic_path(out, fsync=False) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return out
