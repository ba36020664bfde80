"""Small die-compaction configs (TOML text) shared by the CLI, checkpoint, restart and bad-input tests."""

from __future__ import annotations


def die_config(*, description: str = "test die", count: int = 4, spikes: int = 12, seed: int = 2,
               packing_fraction: float = 0.3, until_density: float = 0.45, hold_steps: int | None = 20,
               integrator: str = "kappa = 0.5\nlambda = 2.0", broad_phase: str = "nsquared",
               output: str = "history_period = 5") -> str:
    """A few Prandtl particles compacted to ``until_density``, held ``hold_steps`` steps, unloaded.

    ``integrator`` and ``output`` are the bodies of their tables (TOML lines).
    """
    hold = f'[[die.stages]]\nkind = "hold"\nsteps = {hold_steps}\n' if hold_steps is not None else ""
    return f'''description = "{description}"
[particles]
count = {count}
spikes = {spikes}
radius = 1.0
seed = {seed}
packing_fraction = {packing_fraction}
[material]
law = "prandtl"
E = 100.0
yield_stress = 5.0
[die]
width = 5.0
[[die.stages]]
kind = "compact"
velocity = 0.01
until_density = {until_density}
{hold}[[die.stages]]
kind = "unload"
[integrator]
{integrator}
[broad_phase]
name = "{broad_phase}"
[output]
{output}
'''
