"""From a config to the objects of a run: the simulation, its output folder and its writers."""

from __future__ import annotations

from pathlib import Path

from hedgehog import registry
from hedgehog.builder import SimulationBuilder
from hedgehog.config import Config
from hedgehog.errors import ConfigError, ValidationError
from hedgehog.placement import particles_from_config
from hedgehog.simulation import Simulation
from hedgehog.walls import Die
from hedgehog.writers import Writer


def build_simulation(cfg: Config, *, force: bool = False) -> Simulation:
    """Place the particles and build the simulation (punch at rest; the stages move it).

    First the memory estimate (:func:`~hedgehog.runner.resources.check_memory`): a config that
    does not fit the memory available raises :class:`~hedgehog.errors.ResourceError` before
    anything is allocated, unless ``force``.
    """
    from hedgehog.runner.resources import check_memory

    check_memory(cfg, force=force, what="building the simulation")
    particles, height = particles_from_config(cfg)
    try:
        b = (SimulationBuilder().add_particles(particles).add_die(Die(cfg.die.width, height))
             .integrator(cfg.integrator.name, **cfg.integrator_params())
             .broad_phase(cfg.broad_phase.name, **dict(cfg.broad_phase.params))
             .constraint(cfg.constraint.name, **dict(cfg.constraint.params))
             .friction(cfg.friction.create())
             .threads(cfg.threads)
             .metadata(stage="", config=cfg.source or ""))
        return b.build()
    except ValidationError as exc:
        if exc.field.startswith("particle[") and cfg.particles.explicit is not None:
            message = str(exc)[len(exc.field) + 2:]
            raise ConfigError("particles.list[" + exc.field[len("particle["):], message) from None
        raise


def default_out_dir(cfg: Config) -> Path:
    """``output.dir`` if set, else ``<config stem>_out`` in the current directory."""
    if cfg.output.dir:
        return Path(cfg.output.dir)
    stem = Path(cfg.source).stem if cfg.source else "hedgehog"
    return Path(f"{stem}_out")


def make_writers(cfg: Config) -> dict[str, Writer]:
    """The writers of ``cfg.output.writers`` by name, built through the registry (not yet open)."""
    return {name: registry.create("writer", name, **dict(params))
            for name, params in cfg.output.writers.items()}
