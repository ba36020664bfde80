"""The sweep file (``SWEEP.toml``): a base config plus the axes, read and validated before any run starts.

::

    description = "yield stress x seed"
    base = "sweep_die.toml"             # a config file (relative to this file), or an inline [base] table
    out = "sweep_yield_out"             # output folder, relative to the working directory like
                                        # output.dir (default: <sweep file stem>_out)
    colour_by = "material.yield_stress" # the figure's colour (default: the first swept key)
    seeds = [1, 2]                      # repeated seeds (or {start = 1, count = 4}) on seed_key
    seed_key = "particles.seed"

    [grid]                              # Cartesian product
    "material.yield_stress" = [2.0, 4.0, 8.0, 16.0]
    "integrator.lambda" = {start = 0.5, stop = 2.0, num = 4, log = true}

    [lhs]                               # Latin hypercube, crossed with the grid
    samples = 8
    seed = 0
    "material.E" = {min = 50.0, max = 200.0, log = true}

Every point's config is built and validated (:func:`hedgehog.config.parse_config`) here, so
a bad axis is a one-line error naming the key before any work starts.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import attrs

from hedgehog.analysis import HECKEL_MIN_FRACTION
from hedgehog.errors import ConfigError
from hedgehog.sweeps.design import DEFAULT_SEED_KEY, Axis, design, lhs_points, parse_axis, parse_seeds
from hedgehog.sweeps.overrides import apply, parse_key
from hedgehog.sweeps.record import fingerprint
from hedgehog.sweeps.task import RunSpec

SWEEP_KEYS = ("description", "base", "out", "colour_by", "seeds", "seed_key", "grid", "lhs",
              "heckel_min_fraction")


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict (ConfigError naming the file when it cannot be read or parsed)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), f"cannot be read: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), f"is not valid TOML: {exc}") from None


def load_base(value: Any, relative_to: Path | None, key: str = "base") -> tuple[dict[str, Any], str | None]:
    """The base config document and its source: a file path (relative to ``relative_to``) or a table."""
    if isinstance(value, str):
        path = Path(value)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        return read_toml(path), str(path)
    if isinstance(value, dict):
        return dict(value), None
    raise ConfigError(key, "is required: a config file name or an inline [base] table")


def check_keys(data: Mapping[str, Any], allowed: Sequence[str], where: str = "") -> None:
    """ConfigError naming the first key of ``data`` not in ``allowed``."""
    for name in data:
        if name not in allowed:
            raise ConfigError(f"{where}{name}", f"unknown key; allowed here: {sorted(allowed)}")


def read_head(data: Any, path: str | Path | None, allowed: Sequence[str], what: str
              ) -> tuple[Path | None, dict[str, Any], str | None, str]:
    """The keys a sweep and a calibration file share: ``(folder of the file, base config, its source,
    description)``, after rejecting unknown top-level keys."""
    if not isinstance(data, Mapping):
        raise ConfigError(what, "must be a table")
    check_keys(data, allowed)
    here = Path(path).parent if path is not None else None
    base, source = load_base(data.get("base"), here)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("description", "must be a string")
    return here, base, source, description


def out_folder(data: Mapping[str, Any], path: str | Path | None, out: str | Path | None,
               default: str) -> Path:
    """``out`` if given, else the file's ``out`` key, else ``<file stem>_out`` (``default``: no file)."""
    if out is not None:
        return Path(out)
    if "out" in data:
        if not isinstance(data["out"], str):
            raise ConfigError("out", "must be a folder name (a string)")
        return Path(data["out"])
    return Path(f"{Path(path).stem if path else default}_out")


def _describe(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items()) or "the base config"


def make_run(base: Mapping[str, Any], values: Mapping[str, Any], index: int, run_dir: Path,
             source: str | None, context: str | None = None) -> RunSpec:
    """The validated :class:`RunSpec` of ``base`` with ``values`` set (ConfigError naming the key)."""
    from hedgehog.config import parse_config

    document = apply(base, values)
    try:
        cfg = parse_config(document, source=source)
    except ConfigError as exc:
        where = context or f"run {index}"
        message = str(exc)[len(exc.field) + 2:]
        raise ConfigError(exc.field, f"{message} ({where}: {_describe(values)})") from None
    from hedgehog.io.runinfo import to_jsonable

    return RunSpec(index=index, run_dir=str(run_dir), document=to_jsonable(document),
                   values=dict(values), seed=cfg.particles.seed, fingerprint=fingerprint(cfg.to_dict()),
                   source=source)


def _fraction(data: Mapping[str, Any], key: str) -> float:
    value = data.get(key, HECKEL_MIN_FRACTION)
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value < 1.0:
        raise ConfigError(key, f"must be a number in [0, 1), got {value!r}")
    return float(value)


@attrs.frozen
class SweepSpec:
    """A validated sweep: where it writes, what it colours by, and its runs."""

    path: str | None
    description: str
    out_dir: Path
    axes: tuple[str, ...]
    colour_by: str | None
    runs: tuple[RunSpec, ...]
    base: dict[str, Any]
    heckel_min_fraction: float = HECKEL_MIN_FRACTION


def parse_sweep(data: Mapping[str, Any], path: str | Path | None = None, out: str | Path | None = None
                ) -> SweepSpec:
    """Validate a sweep document (``path`` is the file it came from, for relative names)."""
    _, base, source, description = read_head(data, path, SWEEP_KEYS, "sweep")
    grid_spec = data.get("grid", {})
    if not isinstance(grid_spec, dict):
        raise ConfigError("grid", "must be a table of \"dotted.key\" = [values] or {start, stop, num}")
    axes: list[Axis] = [parse_axis(k, v, "grid") for k, v in grid_spec.items()]
    lhs_spec = data.get("lhs")
    if lhs_spec is not None and not isinstance(lhs_spec, dict):
        raise ConfigError("lhs", "must be a table with samples, seed and the axes")
    lhs = lhs_points(lhs_spec) if lhs_spec else []
    seed_key = data.get("seed_key", DEFAULT_SEED_KEY)
    parse_key(seed_key)
    seeds = parse_seeds(data["seeds"]) if "seeds" in data else None
    points = design(axes, lhs, seeds, seed_key)
    keys = [a.key for a in axes] + (list(lhs[0]) if lhs else []) + ([seed_key] if seeds else [])
    colour_by = data.get("colour_by")
    if colour_by is not None and colour_by not in keys:
        raise ConfigError("colour_by", f"must be one of the swept keys {keys}, got {colour_by!r}")
    if colour_by is None:
        colour_by = next((k for k in keys if k != seed_key), keys[0] if keys else None)
    out_dir = out_folder(data, path, out, "sweep")
    runs_dir = out_dir / "runs"
    width = max(4, len(str(len(points) - 1)))
    runs = tuple(make_run(base, p, i, runs_dir / f"run_{i:0{width}d}", source, f"sweep run {i}")
                 for i, p in enumerate(points))
    return SweepSpec(path=str(path) if path is not None else None, description=description,
                     out_dir=out_dir, axes=tuple(keys), colour_by=colour_by, runs=runs, base=base,
                     heckel_min_fraction=_fraction(data, "heckel_min_fraction"))


def load_sweep(path: str | Path, out: str | Path | None = None) -> SweepSpec:
    """Read and validate ``SWEEP.toml``."""
    return parse_sweep(read_toml(path), path, out)
