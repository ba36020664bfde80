"""The run configuration: a TOML file read with :mod:`tomllib` into frozen attrs objects.

Every key, its unit, default and allowed range is documented in ``docs/config.md``.
:func:`load_config` (a path) and :func:`parse_config` (a dict) validate everything before
any work starts; an error names the dotted key and what is allowed. Names of laws,
integrators, broad phases, constraints and writers resolve through :mod:`hedgehog.registry`,
so plugins work, and their parameters are checked against the implementing class.

One job per module: :mod:`.schema` (the config objects), :mod:`.reader` (reading a table
with types and ranges checked), :mod:`.sections` (the parsers of the tables),
:mod:`.output` (the writers of ``[output]``), :mod:`.resolve` (names through the registry),
:mod:`.derived` (the integrator's derived defaults from kappa and Lambda, docs/model.md §5)
and :mod:`.parse` (the whole document).
"""

from hedgehog.config.derived import derived_defaults, material_bounds
from hedgehog.config.output import DEFAULT_FORMATS, VTK_COMPRESSIONS
from hedgehog.config.parse import TOP_LEVEL, load_config, parse_config
from hedgehog.config.reader import check_number
from hedgehog.config.resolve import SMALL_N, default_broad_phase
from hedgehog.config.schema import (
    DEFAULT_KAPPA,
    DEFAULT_LAMBDA,
    Config,
    DieConfig,
    ExplicitParticle,
    GuardsConfig,
    IntegratorConfig,
    MaterialConfig,
    OperationConfig,
    OutputConfig,
    ParticlesConfig,
    SizeDistribution,
    StageConfig,
)
from hedgehog.config.sections import DISTRIBUTIONS, MAX_DIE_RADII, STAGE_KINDS

__all__ = [
    "DEFAULT_FORMATS",
    "DEFAULT_KAPPA",
    "DEFAULT_LAMBDA",
    "DISTRIBUTIONS",
    "MAX_DIE_RADII",
    "SMALL_N",
    "STAGE_KINDS",
    "TOP_LEVEL",
    "VTK_COMPRESSIONS",
    "Config",
    "DieConfig",
    "ExplicitParticle",
    "GuardsConfig",
    "IntegratorConfig",
    "MaterialConfig",
    "OperationConfig",
    "OutputConfig",
    "ParticlesConfig",
    "SizeDistribution",
    "StageConfig",
    "check_number",
    "default_broad_phase",
    "derived_defaults",
    "load_config",
    "material_bounds",
    "parse_config",
]
