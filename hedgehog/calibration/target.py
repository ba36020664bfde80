"""Target compaction curves: axial (and optionally lateral) stress (Pa) at given relative densities.

A target CSV has a header and the columns ``relative_density`` (-), ``axial_stress`` (Pa) and,
optionally, ``lateral_stress`` (Pa), one line per point on the loading branch (measured in a
die, or made by hedgehog: :func:`from_runs` averages the runs of known parameters over the
seeds, the synthetic target of ``examples/calibrate_synthetic.toml``).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path

import attrs
import numpy as np

from hedgehog.analysis import CompactionCurve, stress_at_density
from hedgehog.errors import ConfigError
from hedgehog.io.atomic import atomic_write_text

#: Where a synthetic target starts by default: the density where every seed's stress exceeds this
#: fraction of its peak (below, the curve is the first contacts' noise).
ONSET_FRACTION = 0.05


@attrs.frozen
class Target:
    """``density`` (-), ``axial`` (Pa) and ``lateral`` (Pa, or None) at the same points."""

    density: np.ndarray
    axial: np.ndarray
    lateral: np.ndarray | None = None

    def vector(self, lateral: bool) -> np.ndarray:
        """The fitted values: axial, then lateral when ``lateral``."""
        if lateral and self.lateral is not None:
            return np.concatenate([self.axial, self.lateral])
        return self.axial

    def scales(self, lateral: bool) -> np.ndarray:
        """Residual scale per entry (Pa): the largest |stress| of its kind (residuals are fractions of it)."""
        out = [np.full(len(self.axial), float(np.max(np.abs(self.axial))) or 1.0)]
        if lateral and self.lateral is not None:
            out.append(np.full(len(self.lateral), float(np.max(np.abs(self.lateral))) or 1.0))
        return np.concatenate(out)


def model_vector(curve: CompactionCurve, target: Target, lateral: bool) -> np.ndarray:
    """A run's stresses at the target densities, ordered as :meth:`Target.vector` (NaN where not reached)."""
    parts = [stress_at_density(curve, target.density)]
    if lateral and target.lateral is not None:
        parts.append(stress_at_density(curve, target.density, lateral=True))
    return np.concatenate(parts)


def read_csv(path: str | Path) -> Target:
    """A target CSV (ConfigError naming the file and the problem)."""
    import pandas as pd

    p = Path(path)
    try:
        df = pd.read_csv(p)
    except (OSError, ValueError) as exc:
        raise ConfigError(str(p), f"cannot be read as a target CSV: {' '.join(str(exc).split())}") from None
    for col in ("relative_density", "axial_stress"):
        if col not in df.columns:
            raise ConfigError(str(p), f"has no column {col!r} (columns: relative_density, axial_stress (Pa), "
                                      "optionally lateral_stress (Pa))")
    d = df["relative_density"].to_numpy(float)
    a = df["axial_stress"].to_numpy(float)
    lat = df["lateral_stress"].to_numpy(float) if "lateral_stress" in df.columns else None
    if len(d) < 2 or not np.all(np.isfinite(d)) or not np.all(np.isfinite(a)):
        raise ConfigError(str(p), "needs at least 2 lines of finite numbers")
    if not np.all(np.diff(d) > 0) or not (0.0 < d[0] and d[-1] < 1.0):
        raise ConfigError(str(p), "relative_density must increase strictly within (0, 1)")
    if lat is not None and not np.all(np.isfinite(lat)):
        raise ConfigError(str(p), "lateral_stress has non-finite values")
    return Target(d, a, lat)


def write_csv(target: Target, path: str | Path, spread: Target | None = None) -> Path:
    """Write ``target`` (and the seed-to-seed standard deviation ``spread``, if given) atomically."""
    import pandas as pd

    cols = {"relative_density": target.density, "axial_stress": target.axial}
    if target.lateral is not None:
        cols["lateral_stress"] = target.lateral
    if spread is not None:
        cols["axial_stress_std"] = spread.axial
        if spread.lateral is not None:
            cols["lateral_stress_std"] = spread.lateral
    buf = io.StringIO()
    pd.DataFrame(cols).to_csv(buf, index=False, float_format="%.17g")
    return atomic_write_text(path, buf.getvalue())


def default_densities(curves: Sequence[CompactionCurve], num: int = 20) -> tuple[float, float, int]:
    """From where every curve exceeds :data:`ONSET_FRACTION` of its peak stress to the least final density."""
    lo, hi = 0.0, math.inf
    for c in curves:
        d, s, _ = c.loading_branch()
        if len(d) < 2:
            raise ConfigError("target.synthetic", "a target run has no loading curve")
        lo = max(lo, float(d[np.argmax(s >= ONSET_FRACTION * np.max(s))]))
        hi = min(hi, float(d[-1]))
    hi -= 0.1 * (hi - lo) / num
    if not lo < hi:
        raise ConfigError("target.densities", "the target runs give no density range: set target.densities")
    return lo, hi, num


def from_curves(curves: Sequence[CompactionCurve], densities: tuple[float, float, int] | None
                ) -> tuple[Target, Target]:
    """The mean curve over the seeds' ``curves`` at ``densities`` (start, stop, num), and its std."""
    if densities is None:
        densities = default_densities(curves)
    d = np.linspace(*densities)
    axial = np.array([stress_at_density(c, d) for c in curves])
    lateral = np.array([stress_at_density(c, d, lateral=True) for c in curves])
    if not np.all(np.isfinite(axial)):
        raise ConfigError("target.densities", f"[{d[0]:g}, {d[-1]:g}] is not covered by every target run's "
                                              "loading curve: narrow it")
    mean = Target(d, axial.mean(axis=0), lateral.mean(axis=0))
    spread = Target(d, axial.std(axis=0), lateral.std(axis=0))
    return mean, spread
