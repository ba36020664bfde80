"""From a TOML document to a validated :class:`~hedgehog.config.schema.Config`.

:func:`load_config` (a path) and :func:`parse_config` (a dict) validate everything before
any work starts: an unknown key, a wrong type or a value out of range raises
:class:`~hedgehog.errors.ConfigError` naming the dotted key (``particles.radius``) and what
is allowed. Each table has its parser (:mod:`.sections`, :mod:`.output`); here are the
checks that span tables and the implementations' own checks, run once on the whole config.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hedgehog import parallel
from hedgehog.config.derived import check_scales
from hedgehog.config.output import parse_output
from hedgehog.config.reader import Table, type_name
from hedgehog.config.resolve import check_params, default_broad_phase, instantiate
from hedgehog.config.schema import DEFAULT_KAPPA, DEFAULT_LAMBDA, Config, IntegratorConfig, OperationConfig
from hedgehog.config.sections import (
    check_die_scale,
    parse_die,
    parse_friction,
    parse_guards,
    parse_materials,
    parse_operation,
    parse_particles,
)
from hedgehog.errors import ConfigError

#: The tables (and keys) of a config document.
TOP_LEVEL = ("description", "particles", "material", "die", "integrator", "broad_phase", "constraint",
             "output", "guards", "friction", "run")


def _document(data: Mapping[str, Any]) -> str:
    """The TOML document as JSON text (dates as ISO strings)."""
    return json.dumps(data, default=str, sort_keys=True)


def parse_config(data: Mapping[str, Any], source: str | None = None) -> Config:
    """Validate a parsed TOML document into a :class:`Config` (ConfigError naming the key otherwise)."""
    if not isinstance(data, Mapping):
        raise ConfigError("config", f"must be a table (a mapping of sections), got {type_name(data)}")
    top = Table(dict(data), "")
    description = top.string("description", "")
    if "material" not in top.data:
        raise ConfigError("material", "is required: [material] with law = \"prandtl\", E and yield_stress")
    materials = parse_materials(top.raw("material"))
    particles = parse_particles(Table(top.raw("particles"), "particles"), len(materials))
    die = parse_die(Table(top.raw("die"), "die"))
    if particles.explicit is None and particles.packing_fraction is None and die.height is None:
        raise ConfigError("particles.packing_fraction", "give particles.packing_fraction (0-1) or "
                                                        "die.height (m) for the random placement")
    if particles.packing_fraction is not None and die.height is not None:
        raise ConfigError("particles.packing_fraction", "give either particles.packing_fraction (the die "
                                                        "height follows) or die.height, not both")
    check_die_scale(particles, die)
    if particles.explicit is not None and die.height is None:
        raise ConfigError("die.height", "is required (m, > 0) with an explicit particles.list")
    for k, e in enumerate(particles.explicit or ()):
        x, y = e.center
        if not (0.0 < x < die.width and 0.0 < y < float(die.height)):  # type: ignore[arg-type]
            raise ConfigError(f"particles.list[{k}].center",
                              f"must lie inside the die (0, {die.width:g}) x (0, {die.height:g}) m, "
                              f"got [{x:g}, {y:g}]")

    iname, iparams = parse_operation(top.raw("integrator", {}), "integrator", "overdamped_euler",
                                     extra=("kappa", "lambda"))
    it = Table(top.raw("integrator", {}), "integrator")
    kappa = it.number("kappa", DEFAULT_KAPPA, gt=0.0, lt=2.0)
    lam = it.number("lambda", DEFAULT_LAMBDA, gt=0.0)
    integ = IntegratorConfig(iname, iparams, kappa=kappa, lambda_=lam)
    bname, bparams = parse_operation(top.raw("broad_phase", {}), "broad_phase",
                                     default_broad_phase(particles.count))
    cname, cparams = parse_operation(top.raw("constraint", {}), "constraint", "none")
    output = parse_output(top.table("output"))
    guards = parse_guards(top.table("guards"))
    friction = parse_friction(top.table("friction"), len(materials))
    run = top.table("run")
    threads = run.number("threads", None, ge=1, le=parallel.available(), integer=True)
    run.done()
    top.done()

    check_params("integrator", iname, iparams, "integrator",
                 provided=("dt", "translational_resistance", "rotational_resistance"))
    cfg = Config(particles=particles, materials=materials, die=die, integrator=integ,
                 broad_phase=OperationConfig(bname, bparams), constraint=OperationConfig(cname, cparams),
                 output=output, description=description, source=source, guards=guards, friction=friction,
                 threads=threads,
                 document=_document(data))
    instantiate("integrator", iname, cfg.integrator_params(), "integrator")
    check_scales(cfg)
    background = cfg.integrator_params().get("background", "none")
    if background == "die" and cfg.compact_velocity is None:
        raise ConfigError("integrator.background", "'die' needs a compact stage (the punch velocity)")
    check_params("broad_phase", bname, bparams, "broad_phase")
    instantiate("broad_phase", bname, bparams, "broad_phase")
    check_params("constraint", cname, cparams, "constraint")
    instantiate("constraint", cname, cparams, "constraint")
    return cfg


def _decode(p: Path, data: bytes) -> str:
    """The text of a config file: UTF-8 (a byte-order mark is allowed); ConfigError otherwise."""
    boms = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"),
            (b"\xfe\xff", "UTF-16"))
    for bom, name in boms:
        if data.startswith(bom):
            raise ConfigError(str(p), f"is {name} text; a config must be UTF-8",
                              suggestion="save the file as UTF-8")
    if b"\x00" in data:
        k = data.index(b"\x00")
        raise ConfigError(str(p), f"is not a text file (a NUL byte at offset {k}); a config is UTF-8 TOML "
                                  "text (docs/config.md)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ConfigError(str(p), f"is not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line} cannot be "
                                  "decoded); a config must be UTF-8",
                          suggestion="save the file as UTF-8 (e.g. `iconv -f latin1 -t utf-8`)") from None


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file (UTF-8 text)."""
    if isinstance(path, bytes) or not isinstance(path, str | Path):
        raise ConfigError("path", f"must be the path of a TOML file (a str or pathlib.Path), got "
                                  f"{type_name(path)}")
    p = Path(path)
    if p.is_dir():
        raise ConfigError(str(p), "is a directory, not a TOML config file")
    try:
        data = p.read_bytes()
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(str(p), f"cannot be read: {reason}") from None
    text = _decode(p, data)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), f"is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(str(p), "is not valid TOML: nested too deeply") from None
    return parse_config(doc, source=str(p))
