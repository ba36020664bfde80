"""hedgehog: discrete-element simulation of powder compaction with deformable polygonal particles.

A particle is a star of radial elasto-plastic spikes (the paper's "hedgehog");
see ``docs/model.md``, the model's contract.
"""

import importlib.metadata

from hedgehog.boundary import Boundary
from hedgehog.broadphase import BroadPhase, NSquared
from hedgehog.builder import SimulationBuilder
from hedgehog.callbacks import Callback, Every
from hedgehog.constraints import Constraint, NoConstraint
from hedgehog.errors import (
    ConfigError,
    HedgehogError,
    PluginError,
    SimulationError,
    ValidationError,
)
from hedgehog.integrators import ExplicitIntegrator, Integrator, OverdampedEuler
from hedgehog.laws import Prandtl, SpikeLaw
from hedgehog.particles import Particle
from hedgehog.simulation import Simulation
from hedgehog.state import Configuration
from hedgehog.step import Adjustment, Evaluation, Increment
from hedgehog.topology import Topology
from hedgehog.walls import Die, Wall

#: Name of the distribution that installs this package (the import name stays ``hedgehog``).
DISTRIBUTION = "hedgehog-dem"

try:
    __version__: str = importlib.metadata.version(DISTRIBUTION)
except importlib.metadata.PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"


def __getattr__(name: str) -> object:
    """``hedgehog.sweep`` and ``hedgehog.calibrate``, imported on first use (they need the 'sweep' extra)."""
    if name == "sweep":
        from hedgehog.sweeps import sweep

        return sweep
    if name == "calibrate":
        from hedgehog.calibration import calibrate

        return calibrate
    raise AttributeError(f"module 'hedgehog' has no attribute {name!r}")

__all__ = [
    "Adjustment",
    "Boundary",
    "BroadPhase",
    "Callback",
    "ConfigError",
    "Configuration",
    "Constraint",
    "Die",
    "Evaluation",
    "Every",
    "ExplicitIntegrator",
    "HedgehogError",
    "Increment",
    "Integrator",
    "NSquared",
    "NoConstraint",
    "OverdampedEuler",
    "Particle",
    "PluginError",
    "Prandtl",
    "Simulation",
    "SimulationBuilder",
    "SimulationError",
    "SpikeLaw",
    "Topology",
    "ValidationError",
    "Wall",
    "__version__",
    "calibrate",
    "sweep",
]
