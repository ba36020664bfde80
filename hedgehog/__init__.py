"""hedgehog: discrete-element simulation of powder compaction with deformable polygonal particles.

A particle is a star of radial elasto-plastic spikes (the paper's "hedgehog");
see ``docs/model.md`` and the contract ``MODEL.md`` it follows.
"""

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
from hedgehog.integrators import Integrator, OverdampedEuler
from hedgehog.laws import Prandtl, SpikeLaw
from hedgehog.particles import Particle
from hedgehog.simulation import Simulation
from hedgehog.walls import Die, Wall

__version__ = "0.1.0"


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
    "BroadPhase",
    "Callback",
    "ConfigError",
    "Constraint",
    "Die",
    "Every",
    "HedgehogError",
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
    "ValidationError",
    "Wall",
    "__version__",
    "calibrate",
    "sweep",
]
