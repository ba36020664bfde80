"""The calibration file (``CALIBRATE.toml``), read and validated before any run starts.

::

    description = "..."
    base = "calibrate_die.toml"          # a config file (relative to this file) or an inline [base]
    out = "calibrate_synthetic_out"      # output folder (default: <file stem>_out)
    seeds = [1, 2, 3]                    # every candidate runs on each seed of seed_key (particles.seed)

    [parameters]                         # the fitted config keys: start value and bounds
    "material.yield_stress" = {initial = 3.0, min = 0.5, max = 20.0}
    "material.isotropic_modulus" = {initial = 80.0, min = 0.0, max = 600.0}

    [target]
    file = "target.csv"                  # relative_density, axial_stress (Pa)[, lateral_stress (Pa)]
    true = {"material.yield_stress" = 5.0}   # optional: the known values, reported beside the fit
    # or, instead of file: made by hedgehog on the same seeds with known values
    synthetic = {"material.yield_stress" = 5.0, "material.isotropic_modulus" = 150.0}
    densities = {start = 0.6, stop = 0.78, num = 19}   # where the synthetic curve is sampled
    lateral = true                       # fit the lateral stress too (when the target has it)

    [optimiser]                          # scipy.optimize.least_squares
    method = "trf"                       # "trf" or "dogbox" (both honour the bounds)
    difference = "central"               # finite differences of the Jacobian: "central" or "forward"
    diff_step = [0.2, 0.05]              # finite-difference steps of the stages, relative to max(1, |x|)
                                         # of x = p / scale (a number: one stage)
    xtol = 1e-4
    ftol = 1e-6
    max_evaluations = 60                 # candidates (each one run on every seed)
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import attrs

from hedgehog.errors import ConfigError
from hedgehog.sweeps.design import DEFAULT_SEED_KEY, parse_seeds
from hedgehog.sweeps.overrides import parse_key
from hedgehog.sweeps.spec import check_keys, make_run, out_folder, read_head, read_toml

TOP_KEYS = ("description", "base", "out", "seeds", "seed_key", "parameters", "target", "optimiser")
METHODS = ("trf", "dogbox")
DIFFERENCES = ("central", "forward")


def _num(key: str, value: Any, *, gt: float | None = None, ge: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != value \
            or value in (float("inf"), float("-inf")):
        raise ConfigError(key, f"must be a finite number, got {value!r}")
    if (gt is not None and not value > gt) or (ge is not None and not value >= ge):
        bound = f"> {gt:g}" if gt is not None else f">= {ge:g}"
        raise ConfigError(key, f"must be {bound}, got {value!r}")
    return float(value)


@attrs.frozen
class Parameter:
    """A fitted config key: start value and bounds (in the key's own unit) and the optimiser's scale."""

    key: str
    initial: float
    lower: float
    upper: float

    @property
    def scale(self) -> float:
        """The optimiser works on ``x = p / scale`` so that every parameter is of order 1."""
        return abs(self.initial) if self.initial != 0.0 else (self.upper - self.lower)


@attrs.frozen
class TargetSpec:
    """Where the target comes from: ``file`` (a CSV) or ``synthetic`` values; ``true`` known values."""

    file: Path | None
    synthetic: dict[str, float] | None
    true: dict[str, float]
    densities: tuple[float, float, int] | None
    lateral: bool


@attrs.frozen
class OptimiserSpec:
    method: str = "trf"
    difference: str = "central"
    diff_steps: tuple[float, ...] = (0.2, 0.05)
    xtol: float = 1e-4
    ftol: float = 1e-6
    max_evaluations: int = 60


@attrs.frozen
class CalibrationSpec:
    path: str | None
    description: str
    base: dict[str, Any]
    source: str | None
    out_dir: Path
    seeds: tuple[int, ...]
    seed_key: str
    parameters: tuple[Parameter, ...]
    target: TargetSpec
    optimiser: OptimiserSpec


def _parameters(data: Any) -> tuple[Parameter, ...]:
    if not isinstance(data, dict) or not data:
        raise ConfigError("parameters", "is required: \"dotted.key\" = {initial = ..., min = ..., max = ...}")
    out = []
    for key, t in data.items():
        label = f"parameters['{key}']"
        parse_key(key)
        if not isinstance(t, dict):
            raise ConfigError(label, "must be a table {initial, min, max}")
        check_keys(t, ("initial", "min", "max"), f"{label}.")
        for name in ("initial", "min", "max"):
            if name not in t:
                raise ConfigError(f"{label}.{name}", "is required")
        p = Parameter(key, _num(f"{label}.initial", t["initial"]), _num(f"{label}.min", t["min"]),
                      _num(f"{label}.max", t["max"]))
        if not p.lower < p.upper:
            raise ConfigError(f"{label}.max", f"must be > min = {p.lower:g}, got {p.upper:g}")
        if not p.lower <= p.initial <= p.upper:
            raise ConfigError(f"{label}.initial", f"must lie in [min, max] = [{p.lower:g}, {p.upper:g}], "
                                                  f"got {p.initial:g}")
        out.append(p)
    return tuple(out)


def _values(data: Any, key: str) -> dict[str, float]:
    if not isinstance(data, dict):
        raise ConfigError(key, "must be a table of \"dotted.key\" = value")
    for k, v in data.items():
        parse_key(k)
        _num(f"{key}['{k}']", v)
    return {k: float(v) for k, v in data.items()}


def _target(data: Any, here: Path | None, keys: set[str]) -> TargetSpec:
    if not isinstance(data, dict):
        raise ConfigError("target", "is required: file = \"target.csv\" or synthetic = {...}")
    check_keys(data, ("file", "synthetic", "true", "densities", "lateral"), "target.")
    if ("file" in data) == ("synthetic" in data):
        raise ConfigError("target", "give exactly one of target.file (a CSV) and target.synthetic (values)")
    lateral = data.get("lateral", False)
    if not isinstance(lateral, bool):
        raise ConfigError("target.lateral", f"must be true or false, got {lateral!r}")
    file = None
    synthetic = None
    true = _values(data.get("true", {}), "target.true")
    if "file" in data:
        if not isinstance(data["file"], str):
            raise ConfigError("target.file", "must be a file name")
        file = Path(data["file"])
        if here is not None and not file.is_absolute():
            file = here / file
    else:
        synthetic = _values(data["synthetic"], "target.synthetic")
        missing = sorted(keys - set(synthetic))
        if missing:
            raise ConfigError("target.synthetic", f"must give a value for every fitted parameter; missing "
                                                  f"{missing}")
        true = {**synthetic, **true}
    densities = None
    if "densities" in data:
        d = data["densities"]
        if not isinstance(d, dict):
            raise ConfigError("target.densities", "must be a table {start, stop, num}")
        check_keys(d, ("start", "stop", "num"), "target.densities.")
        lo, hi = _num("target.densities.start", d.get("start"), gt=0.0), _num("target.densities.stop",
                                                                               d.get("stop"), gt=0.0)
        num = d.get("num", 20)
        if isinstance(num, bool) or not isinstance(num, int) or num < 2:
            raise ConfigError("target.densities.num", f"must be an integer >= 2, got {num!r}")
        if not lo < hi < 1.0:
            raise ConfigError("target.densities.stop", f"must satisfy start < stop < 1, got {lo:g}, {hi:g}")
        densities = (lo, hi, num)
    return TargetSpec(file=file, synthetic=synthetic, true=true, densities=densities, lateral=lateral)


def _optimiser(data: Any) -> OptimiserSpec:
    if not isinstance(data, dict):
        raise ConfigError("optimiser", "must be a table")
    check_keys(data, ("method", "difference", "diff_step", "xtol", "ftol", "max_evaluations"), "optimiser.")
    d = OptimiserSpec()
    method = data.get("method", d.method)
    if method not in METHODS:
        raise ConfigError("optimiser.method", f"must be one of {list(METHODS)}, got {method!r}")
    difference = data.get("difference", d.difference)
    if difference not in DIFFERENCES:
        raise ConfigError("optimiser.difference", f"must be one of {list(DIFFERENCES)}, got {difference!r}")
    n = data.get("max_evaluations", d.max_evaluations)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError("optimiser.max_evaluations", f"must be an integer >= 2, got {n!r}")
    raw = data.get("diff_step", list(d.diff_steps))
    raw = raw if isinstance(raw, list) else [raw]
    if not raw:
        raise ConfigError("optimiser.diff_step", "must be a number or a non-empty list of numbers")
    steps = tuple(_num(f"optimiser.diff_step[{k}]", v, gt=0.0) for k, v in enumerate(raw))
    return OptimiserSpec(method=method, difference=difference, diff_steps=steps,
                         xtol=_num("optimiser.xtol", data.get("xtol", d.xtol), gt=0.0),
                         ftol=_num("optimiser.ftol", data.get("ftol", d.ftol), gt=0.0), max_evaluations=n)


def parse_calibration(data: Mapping[str, Any], path: str | Path | None = None,
                      out: str | Path | None = None) -> CalibrationSpec:
    """Validate a calibration document; the base config with the initial, the bounds' and the true values."""
    here, base, source, description = read_head(data, path, TOP_KEYS, "calibration")
    params = _parameters(data.get("parameters"))
    seed_key = data.get("seed_key", DEFAULT_SEED_KEY)
    parse_key(seed_key)
    if "seeds" not in data:
        raise ConfigError("seeds", "is required: the packings every candidate runs on, e.g. [1, 2, 3]")
    seeds = parse_seeds(data["seeds"])
    keys = {p.key for p in params}
    if seed_key in keys:
        raise ConfigError("parameters", f"{seed_key!r} is the seed key and cannot be fitted")
    target = _target(data.get("target"), here, keys)
    optimiser = _optimiser(data.get("optimiser", {}))
    out_dir = out_folder(data, path, out, "calibration")
    # Validate the base config at the start point, both bounds and the true values before any run.
    probes = [("initial", {p.key: p.initial for p in params}),
              ("lower bound", {p.key: p.lower for p in params}),
              ("upper bound", {p.key: p.upper for p in params})]
    if target.synthetic:
        probes.append(("target.synthetic", target.synthetic))
    for k, (what, values) in enumerate(probes):
        make_run(base, {**values, seed_key: seeds[0]}, k, out_dir / "probe", source, f"calibration, {what}")
    return CalibrationSpec(path=str(path) if path is not None else None, description=description, base=base,
                           source=source, out_dir=out_dir, seeds=seeds, seed_key=seed_key, parameters=params,
                           target=target, optimiser=optimiser)


def load_calibration(path: str | Path, out: str | Path | None = None) -> CalibrationSpec:
    """Read and validate ``CALIBRATE.toml``."""
    return parse_calibration(read_toml(path), path, out)
