"""The config objects: frozen attrs classes, one per TOML table (keys in ``docs/config.md``).

They are built only by :func:`hedgehog.config.parse_config`, which has validated every
value; the tables of parameters are read-only mappings, so a config cannot change after
validation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import attrs

from hedgehog import registry
from hedgehog.config.derived import derived_defaults
from hedgehog.errors import ConfigError

DEFAULT_KAPPA = 0.25
DEFAULT_LAMBDA = 0.5


def frozen_map(value: Mapping[str, Any]) -> Mapping[str, Any]:
    """A read-only copy, so that a frozen config cannot be changed through its tables."""
    return MappingProxyType(dict(value))


@attrs.frozen
class SizeDistribution:
    """Particle radii (m) drawn from ``kind``: uniform(min, max), normal(mean, std), lognormal(median, sigma).

    Draws are kept within ``[min, max]`` (resampled) where given; ``min`` defaults to a tenth of the
    mean so that no radius is ~0.
    """

    kind: str
    params: Mapping[str, float] = attrs.field(converter=frozen_map)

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
    params: Mapping[str, Any] = attrs.field(converter=frozen_map)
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
    params: Mapping[str, Any] = attrs.field(converter=frozen_map)


@attrs.frozen
class IntegratorConfig(OperationConfig):
    """``[integrator]``: name, parameters, and the kappa/Lambda targets of the derived defaults."""

    kappa: float = DEFAULT_KAPPA
    lambda_: float = DEFAULT_LAMBDA


@attrs.frozen
class OutputConfig:  # type: ignore[no-untyped-def]
    """``[output]``: folder, writers and their parameters, progress-bar period.

    ``formats`` are the writer names the config lists; ``writers`` maps every writer the run
    attaches (``formats`` and ``checkpoint``, in that order) to its parameters, the
    shorthand keys (``frame_period``, ...) included. ``frame_period``, ``history_period``,
    ``checkpoint_period`` (0: stage ends only) and ``vtk_compression`` are those parameters of
    the built-in writers.
    """

    dir: str | None
    frame_period: int
    history_period: int
    formats: tuple[str, ...]
    progress_period: int
    checkpoint_period: int = 1000
    vtk_compression: str = "none"
    writers: Mapping[str, Mapping[str, Any]] = attrs.field(  # type: ignore[var-annotated]
        factory=dict, converter=lambda w: frozen_map({k: frozen_map(v) for k, v in w.items()}))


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


def _frozen_rows(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return tuple(tuple(r) if isinstance(r, list | tuple) else r for r in value)
    return value


@attrs.frozen
class FrictionConfig:  # type: ignore[no-untyped-def]
    """``[friction]`` (docs/model.md §7, :class:`hedgehog.friction.Friction`): coefficients are dimensionless.

    ``particle`` is ``mu`` between particles (one number, or a symmetric matrix with one row per
    material), ``wall`` is ``mu_wall`` of every wall, ``walls`` overrides it per wall name, and
    ``stiffness_ratio`` is ``k_t`` over the spike's ``E A / L``.
    """

    particle: Any = attrs.field(default=0.0, converter=_frozen_rows)
    wall: float = 0.0
    walls: Mapping[str, float] = attrs.field(factory=dict, converter=lambda v: MappingProxyType(dict(v)))  # type: ignore[var-annotated]
    stiffness_ratio: float = 0.5

    def create(self) -> Any:
        """The :class:`~hedgehog.friction.Friction` parameters."""
        from hedgehog.friction import Friction

        return Friction(particle=self.particle, wall=self.wall, walls=dict(self.walls),
                        stiffness_ratio=self.stiffness_ratio)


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
    friction: FrictionConfig = FrictionConfig()
    #: ``[run] threads``: threads of the compiled step (None: ``HEDGEHOG_THREADS``, else every core)
    threads: int | None = None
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
        """The integrator's parameters, the derived defaults (:mod:`hedgehog.config.derived`) filled in."""
        params = dict(self.integrator.params)
        names, _ = registry.parameter_names(registry.load_class("integrator", self.integrator.name))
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
        d["output"]["writers"] = {name: dict(p) for name, p in self.output.writers.items()}
        d["integrator"]["lambda"] = d["integrator"].pop("lambda_")
        d.pop("document", None)
        return d
