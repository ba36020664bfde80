"""The run configuration: a TOML file read with :mod:`tomllib` into frozen attrs objects.

Every key, its unit, default and allowed range is documented in ``docs/config.md``.
:func:`load_config` (a path) and :func:`parse_config` (a dict) validate everything
before any work starts: an unknown key, a wrong type or a value out of range raises
:class:`~hedgehog.errors.ConfigError` naming the dotted key (``particles.radius``) and
what is allowed. Names of laws, integrators, broad phases and constraints resolve
through :mod:`hedgehog.registry`, so plugins work, and their parameter names are
checked against the implementing class.

Derived defaults (MODEL.md section 5): with spike length ``r`` (the mean particle
radius), ``n`` spikes of cross-section ``A = 2 pi r / n``, Young's modulus ``E``
(largest over the materials), yield stress ``sigma_y`` (smallest) and the punch speed
``v`` of the first compaction stage, an unset translational resistance is
``r_t = Lambda sigma_y A / v`` and an unset time step ``dt = kappa r_t r / (n E A)``,
with the targets ``integrator.lambda`` (default 0.5) and ``integrator.kappa``
(default 0.25). The rotational resistance defaults to ``r_r = r_t r^2``. The punch
then moves ``kappa Lambda (sigma_y / E) r / n`` per step.
"""

from __future__ import annotations

import inspect
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import attrs

from hedgehog import registry
from hedgehog.errors import ConfigError, PluginError, ValidationError

_REQUIRED = object()

DEFAULT_KAPPA = 0.25
DEFAULT_LAMBDA = 0.5
STAGE_KINDS = ("compact", "hold", "unload")
OUTPUT_FORMATS = ("vtk", "history", "figures")
DISTRIBUTIONS = ("uniform", "normal", "lognormal")
#: Largest die side in particle radii (a sanity bound: 1e6 particles at packing 0.05 need ~8,000).
MAX_DIE_RADII = 1e7


def _frozen_map(value: Mapping[str, Any]) -> Mapping[str, Any]:
    """A read-only copy, so that a frozen config cannot be changed through its tables."""
    return MappingProxyType(dict(value))


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


class _Table:
    """Reads one TOML table, checking types and ranges; :meth:`done` rejects the keys left over."""

    def __init__(self, data: Any, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(prefix, f"must be a table, got {_type_name(data)}")
        self.data = data
        self.prefix = prefix
        self.known: list[str] = []

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        self.known.append(name)
        if name not in self.data:
            if default is _REQUIRED:
                raise ConfigError(self.key(name), "is required")
            return default
        return self.data[name]

    def number(self, name: str, default: Any = _REQUIRED, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None,
               integer: bool = False) -> Any:
        """A number (an integer if ``integer``) within the given bounds, or ``default`` when absent."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        return check_number(self.key(name), value, gt=gt, ge=ge, lt=lt, le=le, integer=integer)

    def string(self, name: str, default: Any = _REQUIRED, choices: tuple[str, ...] | None = None) -> Any:
        value = self.raw(name, default)
        if name not in self.data:
            return value
        if not isinstance(value, str):
            raise ConfigError(self.key(name), f"must be a string, got {_type_name(value)}")
        if choices is not None and value not in choices:
            raise ConfigError(self.key(name), f"must be one of {list(choices)}, got {value!r}")
        return value

    def table(self, name: str) -> _Table:
        return _Table(self.raw(name, {}), self.key(name))

    def done(self, allowed_extra: tuple[str, ...] = ()) -> None:
        for name in self.data:
            if name not in self.known and name not in allowed_extra:
                allowed = sorted(set(self.known) | set(allowed_extra))
                raise ConfigError(self.key(name), f"unknown key; allowed here: {allowed}")


def check_number(key: str, value: Any, *, gt: float | None = None, ge: float | None = None,
                 lt: float | None = None, le: float | None = None, integer: bool = False) -> Any:
    """``value`` as int/float, or :class:`ConfigError` naming ``key`` and the allowed range."""
    kind = "an integer" if integer else "a number"
    bounds = [f"> {gt:g}" if gt is not None else "", f">= {ge:g}" if ge is not None else "",
              f"< {lt:g}" if lt is not None else "", f"<= {le:g}" if le is not None else ""]
    allowed = kind + (" " + " and ".join(b for b in bounds if b) if any(bounds) else "")
    wrong_type = isinstance(value, bool) or not isinstance(value, int | float)
    if wrong_type or (integer and not isinstance(value, int)):
        raise ConfigError(key, f"must be {allowed}, got {_type_name(value)} {value!r}")
    if not math.isfinite(value):
        raise ConfigError(key, f"must be finite ({allowed}), got {value!r}")
    if ((gt is not None and not value > gt) or (ge is not None and not value >= ge)
            or (lt is not None and not value < lt) or (le is not None and not value <= le)):
        raise ConfigError(key, f"must be {allowed}, got {value!r}")
    return int(value) if integer else float(value)


def _config_error(exc: ValidationError, prefix: str = "") -> ConfigError:
    """A ValidationError from an implementation as a ConfigError under the config key ``prefix``."""
    field = exc.field
    text = str(exc)
    message = text[len(field) + 2:] if text.startswith(f"{field}: ") else text
    if prefix and not field.startswith(prefix):
        tail = field.split(".", 1)[-1]
        field = f"{prefix}.{tail}"
    return ConfigError(field, message)


# -- the config objects -----------------------------------------------------------------------------
@attrs.frozen
class SizeDistribution:
    """Particle radii (m) drawn from ``kind``: uniform(min, max), normal(mean, std), lognormal(median, sigma).

    Draws are kept within ``[min, max]`` (resampled) where given; ``min`` defaults to a tenth of the
    mean so that no radius is ~0.
    """

    kind: str
    params: Mapping[str, float] = attrs.field(converter=_frozen_map)

    @property
    def mean(self) -> float:
        """Expected radius (m), used for the derived defaults."""
        p = self.params
        if self.kind == "uniform":
            return 0.5 * (p["min"] + p["max"])
        if self.kind == "normal":
            return p["mean"]
        return p["median"] * math.exp(0.5 * p["sigma"] ** 2)

    @property
    def upper(self) -> float:
        """A radius (m) that bounds nearly all draws (the maximum where one is set)."""
        p = self.params
        if "max" in p:
            return p["max"]
        if self.kind == "normal":
            return p["mean"] + 3.0 * p["std"]
        return p["median"] * math.exp(3.0 * p["sigma"])

    def sample(self, rng: Any, n: int) -> Any:
        """``n`` radii (m) from the seeded numpy generator ``rng``."""
        import numpy as np

        p = self.params
        lo = p.get("min", 0.1 * self.mean)
        hi = p.get("max", math.inf)
        out = np.empty(0)
        for _ in range(1000):
            if self.kind == "uniform":
                draw = rng.uniform(p["min"], p["max"], n)
            elif self.kind == "normal":
                draw = rng.normal(p["mean"], p["std"], n)
            else:
                draw = rng.lognormal(math.log(p["median"]), p["sigma"], n)
            out = np.concatenate([out, draw[(draw >= lo) & (draw <= hi)]])
            if len(out) >= n:
                return out[:n]
        raise ConfigError("particles.radius", "the bounds [min, max] exclude nearly every draw")


@attrs.frozen
class ExplicitParticle:
    """One particle of ``particles.list``: centre (m) and optional overrides."""

    center: tuple[float, float]
    radius: float | None = None
    spikes: int | None = None
    rotation: float | None = None
    material: int | None = None


@attrs.frozen
class ParticlesConfig:
    """``[particles]``: how many, their shape, and where they start."""

    count: int
    spikes: int
    radius: float | SizeDistribution
    angle_jitter: float
    length_jitter: float
    seed: int
    packing_fraction: float | None
    explicit: tuple[ExplicitParticle, ...] | None
    shake_sweeps: int = 20

    @property
    def mean_radius(self) -> float:
        if isinstance(self.radius, SizeDistribution):
            return self.radius.mean
        if self.explicit:
            radii = [p.radius if p.radius is not None else self.radius for p in self.explicit]
            return sum(radii) / len(radii)
        return self.radius


@attrs.frozen
class MaterialConfig:
    """One material: a spike law by registered name, its parameters and its number fraction."""

    law: str
    params: Mapping[str, Any] = attrs.field(converter=_frozen_map)
    fraction: float = 1.0

    def create(self) -> Any:
        """The :class:`~hedgehog.laws.SpikeLaw` instance."""
        return registry.create("spike_law", self.law, **dict(self.params))


@attrs.frozen
class StageConfig:
    """One punch stage (see :mod:`hedgehog.stages`).

    ``compact``: punch moves down at ``velocity`` (m/s) until the relative density reaches
    ``until_density`` or the punch force reaches ``until_force`` (N/m), whichever first.
    ``hold``: punch at rest for ``steps`` steps or ``duration`` s. ``unload``: punch moves up at
    ``velocity`` until the punch force stays below ``force_fraction`` times its value at the
    start of the stage for ``settle_steps`` consecutive steps; ``background`` (None: the
    integrator's own) may switch the affine die flow off or on while unloading. Every stage
    ends after at most ``max_steps`` steps.
    """

    kind: str
    name: str
    velocity: float | None = None
    until_density: float | None = None
    until_force: float | None = None
    steps: int | None = None
    duration: float | None = None
    force_fraction: float = 1e-3
    settle_steps: int = 10
    max_steps: int = 1_000_000
    background: str | None = None


@attrs.frozen
class DieConfig:
    """``[die]``: inner width and height (m) and the punch stages."""

    width: float
    height: float | None
    stages: tuple[StageConfig, ...]


@attrs.frozen
class OperationConfig:
    """An implementation by registered name with its parameters (integrator, broad phase, constraint)."""

    name: str
    params: Mapping[str, Any] = attrs.field(converter=_frozen_map)


@attrs.frozen
class IntegratorConfig(OperationConfig):
    """``[integrator]``: name, parameters, and the kappa/Lambda targets of the derived defaults."""

    kappa: float = DEFAULT_KAPPA
    lambda_: float = DEFAULT_LAMBDA


@attrs.frozen
class OutputConfig:
    """``[output]``: folder, write periods (steps), formats and the checkpoint period (0: stage ends only)."""

    dir: str | None
    frame_period: int
    history_period: int
    formats: tuple[str, ...]
    progress_period: int
    checkpoint_period: int = 1000
    vtk_compression: str = "none"


@attrs.frozen
class GuardsConfig:
    """``[guards]``: the run-time checks of :mod:`hedgehog.guards` (docs/reliability.md).

    ``max_indentation``: largest strain increment (indentation change over the spike length
    ``L``, dimensionless) a loaded spike may take in one step; ``snapshot_period``: steps
    between the in-memory snapshots a failure is replayed from (the last good state).
    """

    enabled: bool = True
    max_indentation: float = 0.1
    snapshot_period: int = 100


@attrs.frozen
class Config:
    """A validated run configuration."""

    particles: ParticlesConfig
    materials: tuple[MaterialConfig, ...]
    die: DieConfig
    integrator: IntegratorConfig
    broad_phase: OperationConfig
    constraint: OperationConfig
    output: OutputConfig
    description: str = ""
    source: str | None = None
    guards: GuardsConfig = GuardsConfig()
    #: The validated TOML document as JSON text, to rebuild the run from a checkpoint.
    document: str = attrs.field(default="", eq=False, repr=False)

    @property
    def compact_velocity(self) -> float | None:
        """Punch speed (m/s) of the first compaction stage (None without one)."""
        for st in self.die.stages:
            if st.kind == "compact":
                return st.velocity
        return None

    def integrator_params(self) -> dict[str, Any]:
        """The integrator's parameters with the derived defaults of the module docstring filled in."""
        params = dict(self.integrator.params)
        names = _init_names(registry.load_class("integrator", self.integrator.name))
        derived = derived_defaults(self)
        for key, value in derived.items():
            if key in names and key not in params:
                params[key] = value
        return params

    def to_dict(self) -> dict[str, Any]:
        """The resolved config as plain data (for ``run.json``), derived defaults included."""
        d = attrs.asdict(self, recurse=True,
                         value_serializer=lambda _i, _a, v: dict(v) if isinstance(v, Mapping) else v)
        d["integrator"]["params"] = self.integrator_params()
        d["integrator"]["lambda"] = d["integrator"].pop("lambda_")
        d.pop("document", None)
        return d


# -- derived defaults ---------------------------------------------------------------------------------
def material_bounds(materials: tuple[MaterialConfig, ...]) -> tuple[float, float]:
    """Largest Young's modulus and smallest yield stress (Pa) over the materials (MODEL.md section 5)."""
    import numpy as np

    laws = [m.create() for m in materials]
    e_max = max(float(np.max(law.E)) for law in laws)
    s_min = min(float(np.min(law.yield_stress)) for law in laws)
    return e_max, s_min


def derived_defaults(cfg: Config) -> dict[str, float]:
    """``dt`` (s), ``translational_resistance`` (N s/m^2), ``rotational_resistance`` (N s).

    From the targets ``kappa`` and ``Lambda`` of MODEL.md section 5; see the module docstring.
    """
    r = cfg.particles.mean_radius
    n = cfg.particles.spikes
    area = 2.0 * math.pi * r / n
    e_max, s_min = material_bounds(cfg.materials)
    params = cfg.integrator.params
    v = cfg.compact_velocity
    if "translational_resistance" in params:
        r_t = check_number("integrator.translational_resistance", params["translational_resistance"], gt=0.0)
    elif v is not None:
        r_t = cfg.integrator.lambda_ * s_min * area / v
    else:
        r_t = cfg.integrator.lambda_ * s_min * area / (1e-3 * r)
    dt = cfg.integrator.kappa * r_t * r / (n * e_max * area)
    return {"dt": dt, "translational_resistance": r_t, "rotational_resistance": r_t * r * r}


# -- parsing ------------------------------------------------------------------------------------------
def _init_names(cls: type) -> dict[str, bool]:
    """Constructor parameter names of ``cls`` -> whether each is required."""
    if attrs.has(cls):
        return {f.alias: f.default is attrs.NOTHING for f in attrs.fields(cls) if f.init}
    sig = inspect.signature(cls)
    return {name: p.default is inspect.Parameter.empty for name, p in sig.parameters.items()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}


def _check_params(kind: str, name: str, params: dict[str, Any], prefix: str, *,
                  provided: tuple[str, ...] = ()) -> type:
    """Resolve ``name`` and check ``params`` against the class' constructor; returns the class."""
    try:
        cls = registry.load_class(kind, name)
    except PluginError as exc:
        raise ConfigError(f"{prefix}.{'law' if kind == 'spike_law' else 'name'}", str(exc)) from None
    names = _init_names(cls)
    units = getattr(cls, "units", {}) or {}

    def describe() -> str:
        return ", ".join(f"{k} ({units[k]})" if units.get(k) else k for k in names) or "none"

    for key, value in params.items():
        if key not in names:
            raise ConfigError(f"{prefix}.{key}", f"unknown parameter of {kind} {name!r}; "
                                                 f"parameters: {describe()}")
        numeric = key in getattr(cls, "parameters", ())
        if numeric and (isinstance(value, bool) or not isinstance(value, int | float)):
            unit = f" ({units[key]})" if units.get(key) else ""
            raise ConfigError(f"{prefix}.{key}", f"must be a number{unit}, got {_type_name(value)} {value!r}")
        if not isinstance(value, int | float | str | bool):
            raise ConfigError(f"{prefix}.{key}", f"must be a number, string or boolean, got "
                                                 f"{_type_name(value)}")
    for key, required in names.items():
        if required and key not in params and key not in provided:
            raise ConfigError(f"{prefix}.{key}", f"is required by {kind} {name!r}; parameters: {describe()}")
    return cls


def _instantiate(kind: str, name: str, params: dict[str, Any], prefix: str) -> Any:
    try:
        obj = registry.create(kind, name, **params)
        if kind == "spike_law":
            obj.validate(prefix)
    except ValidationError as exc:
        raise _config_error(exc, prefix) from None
    except PluginError as exc:
        raise ConfigError(prefix, str(exc)) from None
    return obj


def _parse_radius(t: _Table) -> float | SizeDistribution:
    value = t.raw("radius", 1.0)
    if not isinstance(value, dict):
        return t.number("radius", 1.0, gt=0.0)
    d = _Table(value, t.key("radius"))
    kind = d.string("distribution", choices=DISTRIBUTIONS)
    need = {"uniform": ("min", "max"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}[kind]
    params: dict[str, float] = {}
    for k in need:
        params[k] = d.number(k, gt=0.0)
    for k in ("min", "max"):
        if k not in params and d.has(k):
            params[k] = d.number(k, gt=0.0)
        d.known.append(k)
    d.done()
    if params.get("min", 0.0) >= params.get("max", math.inf):
        raise ConfigError(d.key("max"), f"must be > min = {params['min']:g}, got {params['max']:g}")
    return SizeDistribution(kind, params)


def _parse_particles(t: _Table, n_materials: int) -> ParticlesConfig:
    spikes = t.number("spikes", 24, ge=3, integer=True)
    radius = _parse_radius(t)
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
            e = _Table(entry, f"{t.key('list')}[{k}]")
            c = e.raw("center")
            if not (isinstance(c, list) and len(c) == 2):
                raise ConfigError(e.key("center"), "must be a list of 2 numbers [x, y] (m)")
            center = (check_number(e.key("center") + "[0]", c[0]),
                      check_number(e.key("center") + "[1]", c[1]))
            mat = e.number("material", None, ge=0, lt=n_materials, integer=True)
            items.append(ExplicitParticle(center=center, radius=e.number("radius", None, gt=0.0),
                                          spikes=e.number("spikes", None, ge=3, integer=True),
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


def _parse_material_entry(t: _Table, fraction: float) -> MaterialConfig:
    law = t.string("law", "prandtl")
    params = {k: v for k, v in t.data.items() if k not in ("law", "fraction")}
    _check_params("spike_law", law, params, t.prefix)
    law_obj = _instantiate("spike_law", law, params, t.prefix)
    for attr in ("E", "yield_stress"):
        if not hasattr(law_obj, attr):
            raise ConfigError(f"{t.prefix}.law", f"law {law!r} has no {attr!r}; every spike law needs E and "
                                                 "yield_stress (MODEL.md section 5)")
    return MaterialConfig(law=law, params=params, fraction=fraction)


def _parse_materials(data: Any) -> tuple[MaterialConfig, ...]:
    t = _Table(data, "material")
    if "mixture" not in t.data:
        return (_parse_material_entry(t, 1.0),)
    extra = sorted(k for k in t.data if k != "mixture")
    if extra:
        raise ConfigError(f"material.{extra[0]}", "give either a single law or [[material.mixture]], "
                                                  "not both")
    mix = t.data["mixture"]
    if not isinstance(mix, list) or not mix:
        raise ConfigError("material.mixture", "must be a non-empty array of tables ([[material.mixture]])")
    out = []
    for k, entry in enumerate(mix):
        e = _Table(entry, f"material.mixture[{k}]")
        frac = e.number("fraction", gt=0.0, le=1.0)
        out.append(_parse_material_entry(e, frac))
    total = sum(m.fraction for m in out)
    if abs(total - 1.0) > 1e-6:
        raise ConfigError("material.mixture", f"fractions must sum to 1, got {total:g}")
    return tuple(out)


def _parse_stage(data: Any, k: int, seen: set[str]) -> StageConfig:
    t = _Table(data, f"die.stages[{k}]")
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


def _parse_die(t: _Table) -> DieConfig:
    width = t.number("width", gt=0.0)
    height = t.number("height", None, gt=0.0)
    stages_raw = t.raw("stages")
    if not isinstance(stages_raw, list) or not stages_raw:
        raise ConfigError(t.key("stages"), "must be a non-empty array of tables ([[die.stages]])")
    seen: set[str] = set()
    stages = [_parse_stage(s, k, seen) for k, s in enumerate(stages_raw)]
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


def _parse_operation(data: Any, prefix: str, default: str, extra: tuple[str, ...] = ()) -> tuple[str, dict]:
    t = _Table(data, prefix)
    name = t.string("name", default)
    params = {k: v for k, v in t.data.items() if k != "name" and k not in extra}
    return name, params


#: Up to this many particles the default broad phase is ``nsquared``: it then runs fused with the
#: compiled narrow phase in one call per step, faster than a cell list (docs/performance.md).
SMALL_N = 200


def default_broad_phase(n_particles: int | None = None) -> str:
    """``nsquared`` for at most :data:`SMALL_N` particles, else ``cell_list`` if installed."""
    if n_particles is not None and n_particles <= SMALL_N:
        return "nsquared"
    try:
        registry.load_class("broad_phase", "cell_list")
    except PluginError:
        return "nsquared"
    return "cell_list"


#: ``output.vtk_compression``: raw binary frames (fast) or meshio's zlib / lzma (smaller).
VTK_COMPRESSIONS = ("none", "zlib", "lzma")


def _parse_output(t: _Table) -> OutputConfig:
    directory = t.string("dir", None)
    frame = t.number("frame_period", 100, ge=1, integer=True)
    history = t.number("history_period", 10, ge=1, integer=True)
    progress = t.number("progress_period", 50, ge=1, integer=True)
    formats = t.raw("formats", list(OUTPUT_FORMATS))
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise ConfigError(t.key("formats"), f"must be a list of strings from {list(OUTPUT_FORMATS)}")
    for k, f in enumerate(formats):
        if f not in OUTPUT_FORMATS:
            raise ConfigError(f"{t.key('formats')}[{k}]", f"must be one of {list(OUTPUT_FORMATS)}, got {f!r}")
    if "figures" in formats and "history" not in formats:
        raise ConfigError(t.key("formats"), "'figures' are drawn from history.csv: add 'history'")
    checkpoint = t.number("checkpoint_period", 1000, ge=0, integer=True)
    compression = t.string("vtk_compression", "none", choices=VTK_COMPRESSIONS)
    t.done()
    return OutputConfig(dir=directory, frame_period=frame, history_period=history,
                        formats=tuple(dict.fromkeys(formats)), progress_period=progress,
                        checkpoint_period=checkpoint, vtk_compression=compression)


def _parse_guards(t: _Table) -> GuardsConfig:
    enabled = t.raw("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(t.key("enabled"), f"must be a boolean (true or false), got {_type_name(enabled)}")
    frac = t.number("max_indentation", 0.1, gt=0.0, le=1.0)
    period = t.number("snapshot_period", 100, ge=1, integer=True)
    t.done()
    return GuardsConfig(enabled=enabled, max_indentation=frac, snapshot_period=period)


def _document(data: Mapping[str, Any]) -> str:
    """The TOML document as JSON text (dates as ISO strings)."""
    import json

    return json.dumps(data, default=str, sort_keys=True)


def _check_die_scale(particles: ParticlesConfig, die: DieConfig) -> None:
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


TOP_LEVEL = ("description", "particles", "material", "die", "integrator", "broad_phase", "constraint",
             "output", "guards")


def parse_config(data: Mapping[str, Any], source: str | None = None) -> Config:
    """Validate a parsed TOML document into a :class:`Config` (ConfigError naming the key otherwise)."""
    if not isinstance(data, Mapping):
        raise ConfigError("config", f"must be a table (a mapping of sections), got {_type_name(data)}")
    top = _Table(dict(data), "")
    description = top.string("description", "")
    if "material" not in top.data:
        raise ConfigError("material", "is required: [material] with law = \"prandtl\", E and yield_stress")
    materials = _parse_materials(top.raw("material"))
    particles = _parse_particles(_Table(top.raw("particles"), "particles"), len(materials))
    die = _parse_die(_Table(top.raw("die"), "die"))
    if particles.explicit is None and particles.packing_fraction is None and die.height is None:
        raise ConfigError("particles.packing_fraction", "give particles.packing_fraction (0-1) or "
                                                        "die.height (m) for the random placement")
    if particles.packing_fraction is not None and die.height is not None:
        raise ConfigError("particles.packing_fraction", "give either particles.packing_fraction (the die "
                                                        "height follows) or die.height, not both")
    _check_die_scale(particles, die)
    if particles.explicit is not None and die.height is None:
        raise ConfigError("die.height", "is required (m, > 0) with an explicit particles.list")
    for k, e in enumerate(particles.explicit or ()):
        x, y = e.center
        if not (0.0 < x < die.width and 0.0 < y < float(die.height)):  # type: ignore[arg-type]
            raise ConfigError(f"particles.list[{k}].center",
                              f"must lie inside the die (0, {die.width:g}) x (0, {die.height:g}) m, "
                              f"got [{x:g}, {y:g}]")

    iname, iparams = _parse_operation(top.raw("integrator", {}), "integrator", "overdamped_euler",
                                      extra=("kappa", "lambda"))
    it = _Table(top.raw("integrator", {}), "integrator")
    kappa = it.number("kappa", DEFAULT_KAPPA, gt=0.0, lt=2.0)
    lam = it.number("lambda", DEFAULT_LAMBDA, gt=0.0)
    integ = IntegratorConfig(iname, iparams, kappa=kappa, lambda_=lam)
    bname, bparams = _parse_operation(top.raw("broad_phase", {}), "broad_phase",
                                      default_broad_phase(particles.count))
    cname, cparams = _parse_operation(top.raw("constraint", {}), "constraint", "none")
    output = _parse_output(top.table("output"))
    guards = _parse_guards(top.table("guards"))
    top.done()

    _check_params("integrator", iname, iparams, "integrator",
                  provided=("dt", "translational_resistance", "rotational_resistance"))
    cfg = Config(particles=particles, materials=materials, die=die, integrator=integ,
                 broad_phase=OperationConfig(bname, bparams), constraint=OperationConfig(cname, cparams),
                 output=output, description=description, source=source, guards=guards,
                 document=_document(data))
    _instantiate("integrator", iname, cfg.integrator_params(), "integrator")
    background = cfg.integrator_params().get("background", "none")
    if background == "die" and cfg.compact_velocity is None:
        raise ConfigError("integrator.background", "'die' needs a compact stage (the punch velocity)")
    _check_params("broad_phase", bname, bparams, "broad_phase")
    _instantiate("broad_phase", bname, bparams, "broad_phase")
    _check_params("constraint", cname, cparams, "constraint")
    _instantiate("constraint", cname, cparams, "constraint")
    return cfg


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), f"cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), f"is not valid TOML: {exc}") from None
    return parse_config(data, source=str(p))

