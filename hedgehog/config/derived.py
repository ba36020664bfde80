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

Every derived value must be a finite number > 0 (:func:`check_scales`): a modulus of
``1e308`` Pa or a punch speed of ``1e308`` m/s makes ``dt`` underflow to 0 or ``kappa``
overflow, and the error names the key the user set, not the derived one.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from hedgehog import regime
from hedgehog.config.reader import check_number
from hedgehog.errors import ConfigError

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

def _material_key(cfg: Config, name: str, pick: str) -> str:
    """The config key of the material whose parameter ``name`` is the largest (``pick="max"``) or smallest."""
    if len(cfg.materials) == 1:
        return f"material.{name}"
    values = [float(regime.law_bounds([m.create()])[0 if name == "E" else 1]) for m in cfg.materials]
    k = values.index(max(values) if pick == "max" else min(values))
    return f"material.mixture[{k}].{name}"


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


def derived_defaults(cfg: Config) -> dict[str, float]:
    """``dt`` (s), ``translational_resistance`` (N s/m^2), ``rotational_resistance`` (N s).

    From the targets ``integrator.kappa`` and ``integrator.lambda``; see the module docstring.
    Without a compaction stage the punch speed is taken as ``1e-3 r`` per second. A derived
    value that is not a finite number > 0 raises :class:`~hedgehog.errors.ConfigError` naming
    the keys it comes from.
    """
    r = cfg.particles.mean_radius
    n = cfg.particles.spikes
    area = 2.0 * math.pi * r / n
    e_max, s_min = material_bounds(cfg.materials)
    params = cfg.integrator.params
    v = cfg.compact_velocity
    if not _explicit(cfg.integrator.name):
        dt = INCREMENT * (s_min / e_max) * r / (v if v is not None else 1e-3 * r)
        if not _positive(dt):
            raise ConfigError("integrator.dt",
                              f"its default INCREMENT (sigma_y / E) r / v = {dt:g} s is not a "
                                               "finite number > 0; set it (the load increment, s)")
        return {"dt": dt}
    if "translational_resistance" in params:
        r_t = check_number("integrator.translational_resistance", params["translational_resistance"], gt=0.0)
    else:
        r_t = regime.resistance_for(cfg.integrator.lambda_, s_min, area, v if v is not None else 1e-3 * r)
        if not _positive(r_t):
            raise ConfigError("integrator.translational_resistance",
                              f"its default Lambda sigma_y A / v = {r_t:g} N s/m^2 (integrator.lambda = "
                              f"{cfg.integrator.lambda_:g}, {_material_key(cfg, 'yield_stress', 'min')} = "
                              f"{s_min:g} Pa, A = {area:g} m, punch speed {v!r} m/s) is not a finite number "
                              "> 0", suggestion="set integrator.translational_resistance, or bring the yield "
                                                "stress and the stage velocity to the scale of the particles")
    dt = regime.dt_for(cfg.integrator.kappa, r_t, r, n, e_max, area)
    if not _positive(dt):
        raise ConfigError(_material_key(cfg, "E", "max"),
                          f"is {e_max:g} Pa: the default integrator.dt = kappa r_t r / (n E A) = {dt:g} s "
                          f"(r_t = {r_t:g} N s/m^2, r = {r:g} m, n = {n}) is not a finite number > 0",
                          suggestion="set integrator.dt, or give moduli, stresses and velocities of the "
                                     "scale of the particles (docs/model.md §5)")
    r_r = r_t * r * r
    if "rotational_resistance" not in params and not _positive(r_r):
        raise ConfigError("integrator.rotational_resistance",
                          f"its default r_t r^2 = {r_r:g} N s is not a finite number > 0; set it")
    return {"dt": dt, "translational_resistance": r_t, "rotational_resistance": r_r}


#: Most steps a stage may ask for (``duration / dt`` of a hold): beyond, a step count is not representable.
MAX_STAGE_STEPS = float(2**62)


def check_scales(cfg: Config) -> None:
    """Everything derived from the config's numbers is finite and representable (ConfigError otherwise).

    ``n E A / r`` (the spike stiffness scale), ``kappa`` and the stable time step
    ``r_t r / (n E A)`` of docs/model.md §5 for the integrator's ``dt``, the punch travel per
    step ``v dt`` of each stage and the step count ``duration / dt`` of a hold.
    """
    r = cfg.particles.mean_radius
    n = cfg.particles.spikes
    area = 2.0 * math.pi * r / n
    e_max, _ = material_bounds(cfg.materials)
    stiffness = n * e_max * area / r
    if not _positive(stiffness):
        raise ConfigError(_material_key(cfg, "E", "max"),
                          f"is {e_max:g} Pa: the spike stiffness scale n E A / r = {stiffness:g} Pa is not "
                          "finite", suggestion="give E in a unit that keeps it below about 1e300")
    params = cfg.integrator_params()
    dt = params.get("dt")
    r_t = params.get("translational_resistance")
    if isinstance(dt, int | float) and not isinstance(dt, bool):
        dt_key = "integrator.dt" if "dt" in cfg.integrator.params else "integrator.kappa"
        if isinstance(r_t, int | float) and not isinstance(r_t, bool):
            k = stiffness * dt / r_t
            dt_max = r_t / stiffness
            if not (math.isfinite(k) and _positive(dt_max)):
                raise ConfigError(dt_key, f"dt = {dt:g} s with r_t = {r_t:g} N s/m^2 gives kappa = "
                                          f"n (E A / r) dt / r_t = {k:g} and a stable time step "
                                          f"r_t r / (n E A) = "
                                          f"{dt_max:g} s: not finite numbers (docs/model.md §5)",
                                  suggestion="choose dt, the resistances and E of the scale of the particles")
        for i, st in enumerate(cfg.die.stages):
            if st.velocity is not None:
                travel = st.velocity * dt
                if not _positive(travel):
                    raise ConfigError(f"die.stages[{i}].velocity",
                                      f"{st.velocity:g} m/s moves the punch {travel:g} m per step of dt = "
                                      f"{dt:g} s: not a finite distance > 0")
            if st.duration is not None:
                steps = st.duration / dt
                if not (math.isfinite(steps) and steps <= MAX_STAGE_STEPS):
                    raise ConfigError(f"die.stages[{i}].duration",
                                      f"{st.duration:g} s is {steps:g} steps of dt = {dt:g} s: more than can "
                                      f"be counted (at most {MAX_STAGE_STEPS:g})",
                                      suggestion="give the hold in steps, or a shorter duration")
