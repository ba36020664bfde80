"""The runs of a sweep: a grid (lists or ranges) over dotted config keys, a Latin hypercube, repeated seeds.

Every design is a list of points, each a dict ``{dotted key: value}``; the runs are the
product grid x hypercube x seeds, in that order (the first grid axis varies slowest, the seed
fastest). Ranges and hypercube bounds may be logarithmic (``log = true``) and integer
(``integer = true``, rounded to the nearest integer).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import attrs

from hedgehog.errors import ConfigError
from hedgehog.sweeps.overrides import parse_key

DEFAULT_SEED_KEY = "particles.seed"


def _number(key: str, value: Any, *, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(key, f"must be a finite number, got {value!r}")
    if integer and not float(value).is_integer():
        raise ConfigError(key, f"must be an integer, got {value!r}")
    return float(value)


def _bool(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(key, f"must be true or false, got {value!r}")
    return value


def _check_table(key: str, table: Mapping[str, Any], allowed: Sequence[str], required: Sequence[str]) -> None:
    for name in table:
        if name not in allowed:
            raise ConfigError(f"{key}.{name}", f"unknown key; allowed here: {sorted(allowed)}")
    for name in required:
        if name not in table:
            raise ConfigError(f"{key}.{name}", "is required")


def _spaced(lo: float, hi: float, u: Any, log: bool) -> Any:
    """``u`` in [0, 1] mapped onto [lo, hi] (geometrically when ``log``)."""
    import numpy as np

    u = np.asarray(u, dtype=float)
    if log:
        return np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
    return lo + u * (hi - lo)


def _cast(values: Any, integer: bool) -> tuple[Any, ...]:
    if integer:
        return tuple(round(float(v)) for v in values)
    return tuple(float(v) for v in values)


@attrs.frozen
class Axis:
    """A config key and the values a grid takes on it."""

    key: str
    values: tuple[Any, ...]


def parse_axis(key: str, spec: Any, where: str) -> Axis:
    """A grid axis: a list of values, or ``{start, stop, num, log = false, integer = false}``."""
    label = f"{where}['{key}']"
    parse_key(key)
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(label, "must list at least one value")
        return Axis(key, tuple(spec))
    if not isinstance(spec, dict):
        raise ConfigError(label, f"must be a list of values or a range {{start, stop, num}}, got {spec!r}")
    _check_table(label, spec, ("start", "stop", "num", "log", "integer"), ("start", "stop", "num"))
    integer = _bool(f"{label}.integer", spec.get("integer", False))
    log = _bool(f"{label}.log", spec.get("log", False))
    lo = _number(f"{label}.start", spec["start"], integer=integer)
    hi = _number(f"{label}.stop", spec["stop"], integer=integer)
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f"{label}.num", f"must be an integer >= 1, got {num!r}")
    if log and (lo <= 0.0 or hi <= 0.0):
        raise ConfigError(f"{label}.start", "a logarithmic range needs start > 0 and stop > 0")
    if num == 1:
        return Axis(key, _cast([lo], integer))
    import numpy as np

    values = _cast((np.geomspace if log else np.linspace)(lo, hi, num), integer)
    if integer and len(set(values)) < len(values):
        raise ConfigError(f"{label}.num", f"gives repeated integers {list(values)}: lower num")
    return Axis(key, values)


def grid_points(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """The Cartesian product of the axes (the first axis varies slowest); ``[{}]`` without axes."""
    return [dict(zip([a.key for a in axes], combo, strict=True))
            for combo in itertools.product(*(a.values for a in axes))]


def lhs_points(spec: Mapping[str, Any], where: str = "lhs") -> list[dict[str, Any]]:
    """A seeded Latin hypercube (``scipy.stats.qmc.LatinHypercube``) over ``{key: {min, max, log, integer}}``.

    ``spec`` holds ``samples`` (integer >= 1), ``seed`` (integer, default 0) and the axes.
    """
    from scipy.stats import qmc

    samples = spec.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"{where}.samples", f"is required: an integer >= 1, got {samples!r}")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}.seed", f"must be an integer >= 0, got {seed!r}")
    axes = {k: v for k, v in spec.items() if k not in ("samples", "seed")}
    if not axes:
        raise ConfigError(where, "needs at least one axis: \"key\" = {min = ..., max = ...}")
    bounds = []
    for key, b in axes.items():
        label = f"{where}['{key}']"
        parse_key(key)
        if not isinstance(b, dict):
            raise ConfigError(label, f"must be a table {{min, max, log = false, integer = false}}, got {b!r}")
        _check_table(label, b, ("min", "max", "log", "integer"), ("min", "max"))
        integer = _bool(f"{label}.integer", b.get("integer", False))
        log = _bool(f"{label}.log", b.get("log", False))
        lo = _number(f"{label}.min", b["min"], integer=integer)
        hi = _number(f"{label}.max", b["max"], integer=integer)
        if not hi > lo:
            raise ConfigError(f"{label}.max", f"must be > min = {lo:g}, got {hi:g}")
        if log and lo <= 0.0:
            raise ConfigError(f"{label}.min", "a logarithmic axis needs min > 0")
        bounds.append((key, lo, hi, log, integer))
    u = qmc.LatinHypercube(d=len(bounds), seed=seed).random(samples)
    columns = []
    for j, (_key, lo, hi, log, integer) in enumerate(bounds):
        if integer:  # strata over [lo - 0.5, hi + 0.5) so that every integer has its share
            columns.append(_cast(_spaced(lo - 0.5 + 1e-9, hi + 0.5 - 1e-9, u[:, j], False), True))
        else:
            columns.append(_cast(_spaced(lo, hi, u[:, j], log), False))
    keys = [b[0] for b in bounds]
    return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]


def parse_seeds(spec: Any, where: str = "seeds") -> tuple[int, ...]:
    """A list of integer seeds, or ``{start, count}`` for ``start, start + 1, ...``."""
    if isinstance(spec, dict):
        _check_table(where, spec, ("start", "count"), ("count",))
        start, count = spec.get("start", 0), spec["count"]
        for name, v, lo in (("start", start, 0), ("count", count, 1)):
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"{where}.{name}", f"must be an integer >= {lo}, got {v!r}")
        return tuple(range(start, start + count))
    if not isinstance(spec, list) or not spec:
        raise ConfigError(where, f"must be a non-empty list of integers or {{start, count}}, got {spec!r}")
    for k, v in enumerate(spec):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"{where}[{k}]", f"must be an integer >= 0, got {v!r}")
    if len(set(spec)) < len(spec):
        raise ConfigError(where, f"lists a seed twice: {spec}")
    return tuple(spec)


def design(grid: Sequence[Axis], lhs: Sequence[Mapping[str, Any]], seeds: Sequence[int] | None,
           seed_key: str = DEFAULT_SEED_KEY) -> list[dict[str, Any]]:
    """The points of grid x hypercube x seeds (a key given by two parts is an error)."""
    lhs = list(lhs) or [{}]
    seed_points = [{seed_key: s} for s in seeds] if seeds else [{}]
    grid_keys = {a.key for a in grid}
    lhs_keys = set(lhs[0])
    for key in sorted(grid_keys & lhs_keys):
        raise ConfigError(f"lhs['{key}']", "is also a grid axis: sweep a key in one place")
    if seeds and seed_key in grid_keys | lhs_keys:
        raise ConfigError("seeds", f"{seed_key!r} is also swept by the grid or the hypercube")
    return [{**g, **h, **s} for g in grid_points(grid) for h in lhs for s in seed_points]
