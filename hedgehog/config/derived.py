"""Derived defaults of the integrator (docs/model.md §5): ``dt`` and the resistances from kappa and Lambda.

With spike length ``r`` (the mean particle radius), ``n`` spikes of cross-section
``A = 2 pi r / n``, Young's modulus ``E`` (largest over the materials), yield stress
``sigma_y`` (smallest) and the punch speed ``v`` of the first compaction stage, an unset
translational resistance is ``r_t = Lambda sigma_y A / v`` and an unset time step
``dt = kappa r_t r / (n E A)`` (:mod:`hedgehog.regime`), with the targets
``integrator.lambda`` (default 0.5) and ``integrator.kappa`` (default 0.25). The rotational
resistance defaults to ``r_r = r_t r^2``. The punch then moves
``kappa Lambda (sigma_y / E) r / n`` per step.

An equilibrium integrator (docs/model.md §6: no drag, so kappa and Lambda do not apply) gets
only a load increment: ``dt = INCREMENT (sigma_y / E) r / v``, the punch moving half a yield
displacement of a spike (:data:`INCREMENT`) per increment.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from hedgehog import regime
from hedgehog.config.reader import check_number

if TYPE_CHECKING:
    from hedgehog.config.schema import Config, MaterialConfig


def _explicit(name: str) -> bool:
    """Whether the registered integrator ``name`` is an explicit (drag) scheme."""
    from hedgehog import registry
    from hedgehog.integrators import ExplicitIntegrator

    return issubclass(registry.load_class("integrator", name), ExplicitIntegrator)


def material_bounds(materials: tuple[MaterialConfig, ...]) -> tuple[float, float]:
    """Largest Young's modulus and smallest yield stress (Pa) over the materials."""
    e_max, s_min, _ = regime.law_bounds(m.create() for m in materials)
    return e_max, s_min


#: default load increment of an equilibrium integrator, in yield displacements ``(sigma_y / E) r`` of a spike
INCREMENT = 0.5


def derived_defaults(cfg: Config) -> dict[str, float]:
    """``dt`` (s), ``translational_resistance`` (N s/m^2), ``rotational_resistance`` (N s).

    From the targets ``integrator.kappa`` and ``integrator.lambda``; see the module docstring.
    Without a compaction stage the punch speed is taken as ``1e-3 r`` per second.
    """
    r = cfg.particles.mean_radius
    n = cfg.particles.spikes
    area = 2.0 * math.pi * r / n
    e_max, s_min = material_bounds(cfg.materials)
    params = cfg.integrator.params
    v = cfg.compact_velocity
    if not _explicit(cfg.integrator.name):
        return {"dt": INCREMENT * (s_min / e_max) * r / (v if v is not None else 1e-3 * r)}
    if "translational_resistance" in params:
        r_t = check_number("integrator.translational_resistance", params["translational_resistance"], gt=0.0)
    else:
        r_t = regime.resistance_for(cfg.integrator.lambda_, s_min, area, v if v is not None else 1e-3 * r)
    dt = regime.dt_for(cfg.integrator.kappa, r_t, r, n, e_max, area)
    return {"dt": dt, "translational_resistance": r_t, "rotational_resistance": r_t * r * r}
