"""The quasi-static numbers kappa and Lambda (docs/model.md §5): their formulas, in one place.

With ``r`` the spike length (m), ``n`` the spikes per particle, ``A`` a spike's
cross-section (m, ``2 pi r / n`` by default), ``E`` the largest Young's modulus (Pa),
``sigma_y`` the smallest yield stress (Pa), ``r_t`` the translational resistance
(N s/m^2), ``dt`` the time step (s) and ``v`` the punch speed (m/s):

- ``kappa = n (E A / r) dt / r_t``: the fraction of an elastic overlap one explicit
  Euler step relaxes (monotone below 1, unstable from 2);
- ``Lambda = r_t v / (sigma_y A)``: drag at punch speed over one spike's yield force.

The config inverts them for its derived defaults (:func:`resistance_for`,
:func:`dt_for`), the diagnostics report them for a built simulation (:func:`numbers`)
and the guards suggest the time step at ``kappa = 1`` (:func:`stable_dt`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation


def kappa(n: float, E: float, A: float, r: float, dt: float, r_t: float) -> float:
    """``kappa = n (E A / r) dt / r_t`` (dimensionless)."""
    return n * (E * A / r) * dt / r_t


def Lambda(r_t: float, v: float, sigma_y: float, A: float) -> float:
    """``Lambda = r_t v / (sigma_y A)`` (dimensionless)."""
    return r_t * v / (sigma_y * A)


def resistance_for(lambda_: float, sigma_y: float, A: float, v: float) -> float:
    """The translational resistance ``r_t = Lambda sigma_y A / v`` (N s/m^2) that gives ``Lambda``."""
    return lambda_ * sigma_y * A / v


def dt_for(kappa_: float, r_t: float, r: float, n: float, E: float, A: float) -> float:
    """The time step ``dt = kappa r_t r / (n E A)`` (s) that gives ``kappa``."""
    return kappa_ * r_t * r / (n * E * A)


def law_bounds(laws: Iterable[Any]) -> tuple[float, float, float]:
    """Largest ``E`` (Pa), smallest yield stress (Pa) and smallest yield strain over ``laws``.

    A law's ``E`` and ``yield_stress`` may be per-spike arrays. ``(0, inf, inf)`` for no law.
    """
    e_max, s_min, eps_min = 0.0, np.inf, np.inf
    for law in laws:
        e = np.asarray(law.E, dtype=float)
        s = np.asarray(law.yield_stress, dtype=float)
        e_max = max(e_max, float(e.max()))
        s_min = min(s_min, float(s.min()))
        eps_min = min(eps_min, float(np.min(s / e)))
    return e_max, s_min, eps_min


def explicit(sim: Simulation) -> bool:
    """Whether the simulation's integrator is an explicit (drag) scheme, where kappa and Lambda apply."""
    from hedgehog.integrators import ExplicitIntegrator

    return isinstance(sim.integrator, ExplicitIntegrator)


def numbers(sim: Simulation, v_punch: float) -> dict[str, float]:
    """``kappa``, ``Lambda`` of a built simulation and the quantities they are made of.

    ``n`` is the mean number of spikes per particle, ``r`` the mean reference spike length,
    ``A`` the mean cross-section, ``E`` and ``sigma_y`` the :func:`law_bounds` of the law
    groups that have spikes, ``r_t`` the integrator's ``translational_resistance`` (NaN, and
    so are kappa and Lambda, for an integrator without one).
    """
    s = sim.state
    n = s.n_spikes / s.n_particles
    r = float(np.mean(s.ref_length))
    area = float(np.mean(s.cross_section))
    e_max, s_min, eps_y = law_bounds(g.law for g in sim.groups if len(g.index))
    r_t = float(getattr(sim.integrator, "translational_resistance",
                        None) or np.nan) if explicit(sim) else np.nan
    dt = sim.dt
    return {"kappa": kappa(n, e_max, area, r, dt, r_t), "Lambda": Lambda(r_t, v_punch, s_min, area),
            "n_spikes": n, "r": r, "A": area, "E": e_max, "yield_stress": s_min, "yield_strain": eps_y,
            "dt": dt, "r_t": r_t, "v_punch": v_punch}


def stable_dt(sim: Simulation) -> tuple[float, float]:
    """``(dt_max, kappa)``: the time step (s) at which kappa is 1, and kappa now.

    NaN for an integrator without a translational resistance.
    """
    k = float(numbers(sim, 0.0)["kappa"])
    return (sim.dt / k if k > 0 else float("nan")), k


__all__ = ["Lambda", "dt_for", "explicit", "kappa", "law_bounds", "numbers", "resistance_for", "stable_dt"]
