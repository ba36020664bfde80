"""hedgehog: discrete-element simulation of powder compaction with deformable polygonal particles.

A particle is a star of radial elasto-plastic spikes (the paper's "hedgehog");
see ``docs/model.md`` and the contract ``MODEL.md`` it follows.
"""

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

__version__ = "0.1.0"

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
]
