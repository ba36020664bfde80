"""Parsers of the config's tables: particles, materials, die and stages, operations, guards.

Each reads one :class:`~hedgehog.config.reader.Table` into its config object
(:mod:`hedgehog.config.schema`), raising :class:`~hedgehog.errors.ConfigError` naming the
dotted key and what is allowed.
"""

from __future__ import annotations

import math
from typing import Any

import attrs

from hedgehog.config.reader import Table, check_number, type_name
from hedgehog.config.resolve import check_params, instantiate
from hedgehog.config.schema import (
    DieConfig,
    ExplicitParticle,
    FrictionConfig,
    GuardsConfig,
    MaterialConfig,
    ParticlesConfig,
    SizeDistribution,
    StageConfig,
)
from hedgehog.errors import ConfigError, ValidationError

STAGE_KINDS = ("compact", "hold", "unload")
DISTRIBUTIONS = ("uniform", "normal", "lognormal")
#: Largest die side in particle radii (a sanity bound: 1e6 particles at packing 0.05 need ~8,000).
MAX_DIE_RADII = 1e7
#: Most spikes per particle (the paper uses 8-64; beyond this the arrays, not the physics, grow).
MAX_SPIKES = 10_000
#: Largest ``sigma`` of a lognormal size distribution (3 spreads nearly all radii over 5 decades).
MAX_LOGNORMAL_SIGMA = 3.0


def parse_radius(t: Table) -> float | SizeDistribution:
    value = t.raw("radius", 1.0)
    if not isinstance(value, dict):
        return t.number("radius", 1.0, gt=0.0)
    d = Table(value, t.key("radius"))
    kind = d.string("distribution", choices=DISTRIBUTIONS)
    need = {"uniform": ("min", "max"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}[kind]
    params: dict[str, float] = {}
    for k in need:
        params[k] = d.number(k, gt=0.0, le=MAX_LOGNORMAL_SIGMA) if k == "sigma" else d.number(k, gt=0.0)
    for k in ("min", "max"):
        if k not in params and d.has(k):
            params[k] = d.number(k, gt=0.0)
        d.known.append(k)
    d.done()
    if params.get("min", 0.0) >= params.get("max", math.inf):
        raise ConfigError(d.key("max"), f"must be > min = {params['min']:g}, got {params['max']:g}")
    dist = SizeDistribution(kind, params)
    if not (math.isfinite(dist.mean) and math.isfinite(dist.upper)):
        raise ConfigError(t.key("radius"), f"the {kind} distribution {dict(params)} has no finite mean or "
                                           "upper radius; give smaller parameters or a max")
    return dist


def parse_particles(t: Table, n_materials: int) -> ParticlesConfig:
    spikes = t.number("spikes", 24, ge=3, le=MAX_SPIKES, integer=True)
    radius = parse_radius(t)
    angle_jitter = t.number("angle_jitter", 0.3, ge=0.0, lt=1.0)
    length_jitter = t.number("length_jitter", 0.2, ge=0.0, lt=1.0)
    seed = t.number("seed", 0, ge=0, integer=True)
    packing = t.number("packing_fraction", None, gt=0.0, lt=1.0)
    sweeps = t.number("shake_sweeps", 20, ge=0, le=10_000, integer=True)
    listed = t.raw("list", None)
    explicit = None
    if listed is not None:
        if not isinstance(listed, list) or not listed:
            raise ConfigError(t.key("list"), "must be a non-empty array of tables ([[particles.list]])")
        if packing is not None:
            raise ConfigError(t.key("packing_fraction"),
                              "cannot be combined with particles.list (explicit positions)")
        items = []
        for k, entry in enumerate(listed):
            e = Table(entry, f"{t.key('list')}[{k}]")
            c = e.raw("center")
            if not (isinstance(c, list) and len(c) == 2):
                raise ConfigError(e.key("center"), "must be a list of 2 numbers [x, y] (m)")
            center = (check_number(e.key("center") + "[0]", c[0]),
                      check_number(e.key("center") + "[1]", c[1]))
            mat = e.number("material", None, ge=0, lt=n_materials, integer=True)
            items.append(ExplicitParticle(center=center, radius=e.number("radius", None, gt=0.0),
                                          spikes=e.number("spikes", None, ge=3, le=MAX_SPIKES,
                                                                 integer=True),
                                          rotation=e.number("rotation", None), material=mat))
            e.done()
        explicit = tuple(items)
        if isinstance(radius, SizeDistribution) and any(p.radius is None for p in explicit):
            raise ConfigError(t.key("radius"),
                              "a size distribution cannot be combined with particles.list; give each "
                              "listed particle a radius or particles.radius a number")
    if explicit is not None:
        count = t.number("count", len(explicit), ge=1, integer=True)
        if count != len(explicit):
            raise ConfigError(t.key("count"), f"is {count} but particles.list has {len(explicit)} entries")
    else:
        count = t.number("count", ge=1, le=1_000_000, integer=True)
    t.done()
    return ParticlesConfig(count=count, spikes=spikes, radius=radius, angle_jitter=angle_jitter,
                           length_jitter=length_jitter, seed=seed, packing_fraction=packing,
                           explicit=explicit, shake_sweeps=sweeps)


def parse_material_entry(t: Table, fraction: float) -> MaterialConfig:
    law = t.string("law", "prandtl")
    params = {k: v for k, v in t.data.items() if k not in ("law", "fraction")}
    check_params("spike_law", law, params, t.prefix)
    law_obj = instantiate("spike_law", law, params, t.prefix)
    for attr in ("E", "yield_stress"):
        if not hasattr(law_obj, attr):
            raise ConfigError(f"{t.prefix}.law", f"law {law!r} has no {attr!r}; every spike law needs E and "
                                                 "yield_stress (docs/model.md §5)")
    return MaterialConfig(law=law, params=params, fraction=fraction)


def parse_materials(data: Any) -> tuple[MaterialConfig, ...]:
    t = Table(data, "material")
    if "mixture" not in t.data:
        return (parse_material_entry(t, 1.0),)
    extra = sorted(k for k in t.data if k != "mixture")
    if extra:
        raise ConfigError(f"material.{extra[0]}", "give either a single law or [[material.mixture]], "
                                                  "not both")
    mix = t.data["mixture"]
    if not isinstance(mix, list) or not mix:
        raise ConfigError("material.mixture", "must be a non-empty array of tables ([[material.mixture]])")
    out = []
    for k, entry in enumerate(mix):
        e = Table(entry, f"material.mixture[{k}]")
        frac = e.number("fraction", gt=0.0, le=1.0)
        out.append(parse_material_entry(e, frac))
    total = sum(m.fraction for m in out)
    if abs(total - 1.0) > 1e-6:
        raise ConfigError("material.mixture", f"fractions must sum to 1, got {total:g}")
    return tuple(out)


def parse_stage(data: Any, k: int, seen: set[str]) -> StageConfig:
    t = Table(data, f"die.stages[{k}]")
    kind = t.string("kind", choices=STAGE_KINDS)
    name = t.string("name", kind if kind not in seen else f"{kind}_{k}")
    if name in seen:
        raise ConfigError(t.key("name"), f"stage name {name!r} is used twice")
    seen.add(name)
    max_steps = t.number("max_steps", 1_000_000, ge=1, integer=True)
    if kind == "compact":
        st = StageConfig(kind, name, velocity=t.number("velocity", gt=0.0),
                         until_density=t.number("until_density", None, gt=0.0, lt=1.0),
                         until_force=t.number("until_force", None, gt=0.0), max_steps=max_steps)
        if st.until_density is None and st.until_force is None:
            raise ConfigError(t.key("until_density"), "a compact stage needs until_density (0-1) or "
                                                      "until_force (N/m), or both")
    elif kind == "hold":
        steps = t.number("steps", None, ge=1, integer=True)
        duration = t.number("duration", None, gt=0.0)
        if (steps is None) == (duration is None):
            raise ConfigError(t.key("steps"), "a hold stage needs exactly one of steps (integer >= 1) "
                                              "or duration (s, > 0)")
        st = StageConfig(kind, name, steps=steps, duration=duration, max_steps=max_steps)
    else:
        st = StageConfig(kind, name, velocity=t.number("velocity", None, gt=0.0),
                         force_fraction=t.number("force_fraction", 1e-3, gt=0.0, lt=1.0),
                         settle_steps=t.number("settle_steps", 10, ge=1, integer=True), max_steps=max_steps,
                         background=t.string("background", None, choices=("none", "die")))
    t.done()
    return st


def parse_die(t: Table) -> DieConfig:
    width = t.number("width", gt=0.0)
    height = t.number("height", None, gt=0.0)
    stages_raw = t.raw("stages")
    if not isinstance(stages_raw, list) or not stages_raw:
        raise ConfigError(t.key("stages"), "must be a non-empty array of tables ([[die.stages]])")
    seen: set[str] = set()
    stages = [parse_stage(s, k, seen) for k, s in enumerate(stages_raw)]
    last_v = None
    for k, st in enumerate(stages):
        if st.kind == "compact":
            last_v = st.velocity
        if st.kind == "unload" and st.velocity is None:
            if last_v is None:
                raise ConfigError(f"die.stages[{k}].velocity", "is required (m/s, > 0) when no compact "
                                                                "stage comes before the unload stage")
            stages[k] = attrs.evolve(st, velocity=last_v)
    t.done()
    return DieConfig(width=width, height=height, stages=tuple(stages))


def parse_operation(data: Any, prefix: str, default: str, extra: tuple[str, ...] = ()) -> tuple[str, dict]:
    t = Table(data, prefix)
    name = t.string("name", default)
    params = {k: v for k, v in t.data.items() if k != "name" and k not in extra}
    return name, params


def parse_guards(t: Table) -> GuardsConfig:
    enabled = t.raw("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(t.key("enabled"), f"must be a boolean (true or false), got {type_name(enabled)}")
    frac = t.number("max_indentation", 0.1, gt=0.0, le=1.0)
    period = t.number("snapshot_period", 100, ge=1, integer=True)
    t.done()
    return GuardsConfig(enabled=enabled, max_indentation=frac, snapshot_period=period)


def parse_friction(t: Table, n_materials: int) -> FrictionConfig:
    """``[friction]`` (docs/model.md §7): ``particle`` (a number, or one row per material), ``wall``,
    ``walls.<name>`` and ``stiffness_ratio``; absent or all 0: no friction."""
    from hedgehog.friction import Friction

    particle = t.raw("particle", 0.0)
    if isinstance(particle, list) and len(particle) != n_materials:
        raise ConfigError(t.key("particle"), f"has {len(particle)} rows for {n_materials} material(s): give "
                                             "one number, or one row (of one number per material) per "
                                             "material")
    wall = t.number("wall", 0.0, ge=0.0)
    walls = t.raw("walls", {})
    if not isinstance(walls, dict):
        raise ConfigError(t.key("walls"),
                          f"must be a table of wall names to coefficients, got {type_name(walls)}")
    for name, value in walls.items():
        check_number(f"{t.key('walls')}.{name}", value, ge=0.0)
    ratio = t.number("stiffness_ratio", 0.5, gt=0.0)
    t.done()
    try:
        Friction(particle=particle, wall=wall, walls=walls, stiffness_ratio=ratio)
    except ValidationError as exc:
        raise ConfigError(exc.field, str(exc)[len(exc.field) + 2:]) from None
    return FrictionConfig(particle=particle, wall=wall, walls=walls, stiffness_ratio=ratio)


def check_die_scale(particles: ParticlesConfig, die: DieConfig) -> None:
    """Each die side at most :data:`MAX_DIE_RADII` particle radii (beyond, the geometry overflows)."""
    upper = particles.radius.upper if isinstance(particles.radius, SizeDistribution) else particles.radius
    if particles.explicit:
        upper = max([upper, *(p.radius for p in particles.explicit if p.radius is not None)])
    grown = upper * (1.0 + particles.length_jitter)
    limit = MAX_DIE_RADII * upper
    if die.width > limit:
        raise ConfigError("die.width", f"is {die.width:g} m, more than {MAX_DIE_RADII:g} particle radii "
                                       f"({upper:g} m): the die is too large for its particles")
    if die.height is not None and die.height > limit:
        raise ConfigError("die.height", f"is {die.height:g} m, more than {MAX_DIE_RADII:g} particle radii "
                                        f"({upper:g} m): the die is too large for its particles")
    if particles.packing_fraction is not None:
        est = particles.count * math.pi * grown * grown / (particles.packing_fraction * die.width)
        if not (math.isfinite(est) and est <= limit):
            raise ConfigError("particles.packing_fraction",
                              f"gives a die of {die.width:g} x about {est:g} m for particles of radius "
                              f"{upper:g} m: too dilute (each side at most {MAX_DIE_RADII:g} radii); raise "
                              "particles.packing_fraction or lower die.width")
