"""Conformance kit for any :class:`~hedgehog.constraints.Constraint` (docs/model.md §2.3-2.4).

A constraint corrects the step's spike state after the laws and before the
forces. The checks run real simulations (random dense configurations from
:mod:`hedgehog.testing.strategies`, Prandtl spikes, overdamped Euler) side by
side with the same simulation under :class:`~hedgehog.constraints.NoConstraint`:

* :func:`check_satisfied_unchanged` -- a particle that already satisfies the
  constraint is left unchanged. "Satisfied" is what every constraint must accept:
  the particle is as it was at ``bind`` and touched nothing during the step. In a
  die with every particle apart, several steps must be identical to the
  unconstrained run; in a configuration where some particles are pushed into
  overlaps, every particle that had no contact in the step must come out of it
  (centre, rotation, spike lengths, plastic strains, forces) exactly as without
  the constraint;
* :func:`check_constraint_order_independence` -- permuting the particles permutes
  the constrained run and changes nothing else, to rounding.

Use from a plugin's test suite::

    from hedgehog.testing.constraints import check_constraint
    def test_my_constraint():
        check_constraint(lambda: MyConstraint(stiffness=1.0))

A factory is preferred (constraints may keep state from ``bind``); an instance is
deep-copied for every simulation. Failures raise :class:`AssertionError` naming the
check, the particle and the quantity.
"""

from __future__ import annotations

from collections.abc import Callable

import attrs
import numpy as np
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from hedgehog.constraints import Constraint, NoConstraint
from hedgehog.integrators import OverdampedEuler
from hedgehog.simulation import Simulation
from hedgehog.testing._factory import fresh
from hedgehog.testing.strategies import Configuration, dense_configurations

ConstraintFactory = Callable[[], Constraint]

#: Overdamped Euler for the kit: ``kappa = 2 pi E dt / r_t = 0.31`` for the default law (E = 100).
KIT_INTEGRATOR = OverdampedEuler(dt=5e-4, translational_resistance=1.0, rotational_resistance=1.0)

#: Per-particle quantities compared, as (name, accessor of the state, per-spike?).
_FIELDS: tuple[tuple[str, str, bool], ...] = (
    ("center", "center", False), ("rotation", "rotation", False), ("spike length", "length", True),
    ("plastic strain", "plastic_strain", True), ("spike force", "force", True))


def _fresh(constraint: Constraint | ConstraintFactory) -> Constraint:
    return fresh(constraint, Constraint)  # type: ignore[type-abstract]


def _settings(max_examples: int, shrink: bool) -> settings:
    phases = [Phase.explicit, Phase.reuse, Phase.generate] + ([Phase.shrink] if shrink else [])
    return settings(max_examples=max_examples, deadline=None, database=None, phases=phases,
                    report_multiple_bugs=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def build(config: Configuration, constraint: Constraint, integrator: OverdampedEuler = KIT_INTEGRATOR
          ) -> Simulation:
    """A simulation of ``config`` under ``constraint`` (initial overlaps allowed)."""
    return (config.builder().integrator(integrator).constraint(constraint).allow_overlaps().build())


def squeezed(config: Configuration, factor: float, fraction: float) -> Configuration:
    """``config`` with the lower ``fraction`` of the particles (by height) pulled together by ``factor``.

    The pulled particles overlap each other where ``factor`` (< 1) closes their gaps; the rest
    keep their places, out of contact.
    """
    ps = config.particles
    if not ps or fraction <= 0:
        return config
    y = np.array([p.center[1] for p in ps])
    k = max(1, round(fraction * len(ps)))
    low = np.argsort(y, kind="stable")[:k]
    mid = np.mean([ps[i].center for i in low], axis=0)
    moved = list(ps)
    for i in low:
        moved[i] = attrs.evolve(ps[i], center=mid + factor * (ps[i].center - mid))
    return attrs.evolve(config, particles=moved)


def _contact_particles(sim: Simulation) -> np.ndarray:
    s = sim.state
    loaded = s.force > 0
    touched = np.zeros(s.n_particles, dtype=bool)
    touched[s.owner[loaded]] = True
    partner = s.partner[loaded]
    touched[partner[partner >= 0]] = True
    return touched


def _per_particle(sim: Simulation, attr: str, spiky: bool, p: int) -> np.ndarray:
    arr = getattr(sim.state, attr)
    return arr[sim.spike_slice(p)] if spiky else arr[p]


def _compare_particle(a: Simulation, pa: int, b: Simulation, pb: int, rtol: float, what: str) -> None:
    for label, attr, spiky in _FIELDS:
        x, y = _per_particle(a, attr, spiky, pa), _per_particle(b, attr, spiky, pb)
        if rtol == 0.0:
            same = np.array_equal(x, y)
        else:
            full = getattr(a.state, attr)
            scale = max(float(np.max(np.abs(full))) if np.size(full) else 0.0, 1e-300)
            same = bool(np.all(np.abs(np.asarray(x) - np.asarray(y)) <= rtol * scale))
        if not same:
            raise AssertionError(f"{what}: particle {pa}: {label} is {np.asarray(x).tolist()}, "
                                 f"expected {np.asarray(y).tolist()}")


def check_satisfied_unchanged(constraint: Constraint | ConstraintFactory, *, max_examples: int = 15,
                              n_steps: int = 3, shrink: bool = False) -> None:
    """A particle that satisfies the constraint (unchanged since ``bind``, no contact) is left alone.

    Two parts per example: ``n_steps`` steps of separated particles in a still die must equal
    the :class:`~hedgehog.constraints.NoConstraint` run exactly; one step with some particles
    squeezed into overlaps must leave every particle without contact exactly as the
    unconstrained step leaves it. ``shrink`` turns on hypothesis's shrinking of a failing
    example (slow: each example is a few simulations).
    """
    _fresh(constraint)

    @_settings(max_examples, shrink)
    @given(dense_configurations(die=True, n_particles=st.integers(2, 10)), st.floats(0.65, 0.9),
           st.floats(0.2, 0.7))
    def run(config: Configuration, factor: float, fraction: float) -> None:
        sim, ref = build(config, _fresh(constraint)), build(config, NoConstraint())
        for step in range(n_steps):
            sim.step()
            ref.step()
            for p in range(ref.n_particles):
                _compare_particle(sim, p, ref, p, 0.0, f"separated particles, step {step + 1}")
        tight = squeezed(config, factor, fraction)
        sim, ref = build(tight, _fresh(constraint)), build(tight, NoConstraint())
        sim.step()
        ref.step()
        quiet = ~(_contact_particles(ref) | _contact_particles(sim))
        for p in np.flatnonzero(quiet):  # type: ignore[assignment]
            _compare_particle(sim, int(p), ref, int(p), 0.0,
                              "particle without contact next to squeezed ones, step 1")

    run()


def check_constraint_order_independence(constraint: Constraint | ConstraintFactory, *,
                                        max_examples: int = 10, n_steps: int = 3,
                                        rtol: float = 1e-9, shrink: bool = False) -> None:
    """Permuting the particles of a squeezed configuration permutes the constrained run (to ``rtol``).

    Examples without any contact after the first step are discarded (they test nothing).
    """
    _fresh(constraint)

    @_settings(max_examples, shrink)
    @given(dense_configurations(die=True, n_particles=st.integers(3, 9), size_ratio=1.2),
           st.floats(0.6, 0.8), st.randoms(use_true_random=False))
    def run(config: Configuration, factor: float, rnd: object) -> None:
        tight = squeezed(config, factor, 1.0)
        n = len(tight.particles)
        perm = rnd.sample(range(n), n)  # type: ignore[attr-defined]
        shuffled = attrs.evolve(tight, particles=[tight.particles[i] for i in perm])
        a, b = build(tight, _fresh(constraint)), build(shuffled, _fresh(constraint))
        for step in range(n_steps):
            a.step()
            b.step()
            if step == 0:
                assume(bool(np.any(a.state.force > 0)))
            for k, p in enumerate(perm):
                _compare_particle(b, k, a, p, rtol, f"order dependence (particle {p} placed at "
                                  f"position {k}), step {step + 1}")

    run()


def check_constraint(constraint: Constraint | ConstraintFactory, *, max_examples: int = 12) -> None:
    """Run every check of this module on ``constraint`` (a factory, or an instance to deep-copy)."""
    check_satisfied_unchanged(constraint, max_examples=max_examples)
    check_constraint_order_independence(constraint, max_examples=max(3, max_examples * 2 // 3))


__all__ = ["KIT_INTEGRATOR", "build", "check_constraint", "check_constraint_order_independence",
           "check_satisfied_unchanged", "squeezed"]
