"""Conformance kit for any :class:`~hedgehog.integrators.Integrator` (docs/model.md §2.5).

An integrator maps centres (m), rotations (rad), forces (N/m) and moments (N)
to new centres and rotations over its step ``dt`` (s). The checks:

* :func:`check_zero_force` -- zero force and moment give no motion when the walls
  are still; with a moving punch, no motion either unless the integrator has
  ``background == "die"``, in which case every centre moves by exactly the die's
  affine flow ``v_punch (y - y_bottom) / (y_punch - y_bottom) dt`` (docs/model.md §2.5) and no
  rotation changes;
* :func:`check_order_independence` -- permuting the particles permutes the result
  and changes nothing else (the paper: no particle is preferred);
* :func:`check_pure_and_shapes` -- inputs are not mutated; outputs are fresh finite
  float arrays of shapes ``(N, 2)`` and ``(N,)``;
* :func:`check_increment` -- any integrator, explicit or an equilibrium solver, through
  ``increment(problem)`` on real simulations: it writes nothing, returns a finite
  :class:`~hedgehog.step.Increment`, reaches docs/model.md §6.4's equilibrium when it has a
  ``tolerance`` and is not explicit, and does not depend on the order of the particles.

Use from a plugin's test suite::

    from hedgehog.testing.integrators import check_integrator
    def test_my_integrator():
        check_integrator(MyIntegrator(dt=1e-3, ...))

Each check draws random inputs with hypothesis (``max_examples`` of them) and
raises one :class:`AssertionError` naming the check and the failing quantity (the first
failure hypothesis finds, shrunk; never an ``ExceptionGroup`` of several). The inputs are
handed to ``advance`` as read-only arrays, so an integrator that writes into them fails
:func:`check_pure_and_shapes` for every input, also where its write happens to change no
value (a zero force).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import attrs
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hedgehog.boundary import Boundary, DieRoles
from hedgehog.integrators import Integrator
from hedgehog.walls import Die

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation
    from hedgehog.step import Increment
    from hedgehog.testing.strategies import Configuration as StrategyConfiguration

IntegratorFactory = Callable[[], Integrator]


def _as_integrator(integrator: Integrator | IntegratorFactory) -> Integrator:
    return integrator if isinstance(integrator, Integrator) else integrator()


def die_walls(width: float = 10.0, height: float = 8.0, punch_velocity: float = 0.0,
              origin: tuple[float, float] = (0.0, 0.0)) -> Boundary:
    """The :class:`~hedgehog.boundary.Boundary` of a die (m, m/s): bottom, right, top (punch), left."""
    ws = Die(width=width, height=height, punch_velocity=punch_velocity, origin=origin).walls()
    return Boundary(p0=np.array([w.p0 for w in ws]), p1=np.array([w.p1 for w in ws]),
                    velocity=np.array([w.velocity for w in ws]), names=[w.name for w in ws],
                    force=np.zeros((len(ws), 2)), die=DieRoles(bottom=0, right=1, top=2, left=3))


def affine_die_flow(center: np.ndarray, walls: Boundary) -> np.ndarray:
    """The die's affine background velocity (m/s) at ``center`` (docs/model.md §2.5).

    ``v_bg(c) = v_punch * s / gap`` with ``s`` the distance of ``c`` from the bottom wall
    along the pressing direction and ``gap`` the punch-bottom distance; zero for a still punch.
    """
    die = walls.require_die("the affine die flow")
    bottom, top = die.bottom, die.top
    v = walls.velocity[top]
    speed = float(np.hypot(*v))
    if speed == 0.0:
        return np.zeros_like(center)
    direction = v / speed
    gap = float((walls.p0[top] - walls.p0[bottom]) @ direction)
    return ((center - walls.p0[bottom]) @ direction / gap)[:, None] * v[None, :]


@st.composite
def integrator_inputs(draw: st.DrawFn, min_particles: int = 1, max_particles: int = 40
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Random ``(center (N, 2) m, rotation (N,) rad, force (N, 2) N/m, moment (N,) N, punch speed m/s)``.

    Centres lie in the die of :func:`die_walls` (10 m x 8 m); forces and moments span
    several decades and include exact zeros.
    """
    n = draw(st.integers(min_particles, max_particles))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    center = np.column_stack([rng.uniform(0.0, 10.0, n), rng.uniform(0.0, 8.0, n)])
    rotation = rng.uniform(-10.0, 10.0, n)
    scale = 10.0 ** draw(st.integers(-3, 3))
    force = rng.normal(0.0, scale, (n, 2)) * (rng.random((n, 1)) > 0.2)
    moment = rng.normal(0.0, scale, n) * (rng.random(n) > 0.2)
    speed = draw(st.sampled_from([0.0, 0.1, 3.0]))
    return center, rotation, force, moment, speed


def _run(integ: Integrator, center: np.ndarray, rotation: np.ndarray, force: np.ndarray,
         moment: np.ndarray, walls: Boundary) -> tuple[np.ndarray, np.ndarray]:
    out = integ.advance(center.copy(), rotation.copy(), force.copy(), moment.copy(), walls)  # type: ignore[attr-defined]
    if not (isinstance(out, tuple) and len(out) == 2):
        raise AssertionError(f"advance must return (center, rotation), got {type(out).__name__}")
    return np.asarray(out[0]), np.asarray(out[1])


def _settings(max_examples: int) -> settings:
    """The kit's hypothesis settings: one failure reported (``report_multiple_bugs=False``), no database."""
    return settings(max_examples=max_examples, deadline=None, database=None, report_multiple_bugs=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a``: writing into it raises ValueError."""
    out = np.array(a, copy=True)
    out.flags.writeable = False
    return out


def check_zero_force(integrator: Integrator | IntegratorFactory, *, max_examples: int = 30,
                     rtol: float = 1e-12) -> None:
    """Zero force and moment: no motion, or exactly the affine die flow for ``background == "die"``.

    With still walls every integrator must return the input centres and rotations
    exactly. With a moving punch the expected displacement is ``v_bg(c) dt``
    (:func:`affine_die_flow`) if ``getattr(integrator, "background", "none") == "die"``,
    else zero; centres must match to ``rtol`` of the displacement scale, rotations exactly.
    """
    integ = _as_integrator(integrator)
    follows_die = getattr(integ, "background", "none") == "die"

    @_settings(max_examples)
    @given(integrator_inputs())
    def run(inputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]) -> None:
        center, rotation, _, _, speed = inputs
        n = len(center)
        zf, zm = np.zeros((n, 2)), np.zeros(n)
        still = die_walls()
        c1, r1 = _run(integ, center, rotation, zf, zm, still)
        if not np.array_equal(c1, center):
            k = int(np.flatnonzero(np.any(c1 != center, axis=1))[0])
            raise AssertionError(f"zero force, still walls: particle {k} moved from "
                                 f"{center[k].tolist()} to {c1[k].tolist()}")
        if not np.array_equal(r1, rotation):
            k = int(np.flatnonzero(r1 != rotation)[0])
            raise AssertionError(f"zero moment, still walls: particle {k} rotated from "
                                 f"{rotation[k]!r} to {r1[k]!r}")
        moving = die_walls(punch_velocity=speed)
        c2, r2 = _run(integ, center, rotation, zf, zm, moving)
        expected = center + (affine_die_flow(center, moving) * integ.dt if follows_die else 0.0)
        scale = max(speed * integ.dt, float(np.max(np.abs(center))) * 1e-3, 1e-300)
        err = np.abs(c2 - expected)
        if np.any(err > rtol * scale):
            k = int(np.argmax(np.max(err, axis=1)))
            what = "the affine die flow" if follows_die else "no motion (background is not 'die')"
            raise AssertionError(f"zero force, punch at {speed} m/s: particle {k} at "
                                 f"{c2[k].tolist()}, expected {what}: {expected[k].tolist()}")
        if not np.array_equal(r2, rotation):
            k = int(np.flatnonzero(r2 != rotation)[0])
            raise AssertionError(f"zero moment, moving punch: particle {k} rotated from "
                                 f"{rotation[k]!r} to {r2[k]!r}")

    run()


def check_order_independence(integrator: Integrator | IntegratorFactory, *, max_examples: int = 30,
                             rtol: float = 1e-12) -> None:
    """Permuting the particles permutes the new centres and rotations, to ``rtol`` of their scale."""
    integ = _as_integrator(integrator)

    @_settings(max_examples)
    @given(integrator_inputs(min_particles=2), st.randoms(use_true_random=False))
    def run(inputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float], rnd: object) -> None:
        center, rotation, force, moment, speed = inputs
        n = len(center)
        perm = np.array(rnd.sample(range(n), n))  # type: ignore[attr-defined]
        walls = die_walls(punch_velocity=speed)
        c, r = _run(integ, center, rotation, force, moment, walls)
        cp, rp = _run(integ, center[perm], rotation[perm], force[perm], moment[perm], walls)
        tol_c = rtol * max(float(np.max(np.abs(c))), 1e-300)
        tol_r = rtol * max(float(np.max(np.abs(r))), 1e-300)
        bad_c = np.any(np.abs(cp - c[perm]) > tol_c, axis=1)
        bad_r = np.abs(rp - r[perm]) > tol_r
        if bad_c.any() or bad_r.any():
            k = int(np.flatnonzero(bad_c | bad_r)[0])
            raise AssertionError(f"order dependence: particle {int(perm[k])} (at position {k} after "
                                 f"permuting) gets centre {cp[k].tolist()} and rotation {rp[k]!r}, "
                                 f"unpermuted {c[perm[k]].tolist()} and {r[perm[k]]!r}")

    run()


def check_pure_and_shapes(integrator: Integrator | IntegratorFactory, *, max_examples: int = 20) -> None:
    """Inputs unchanged; outputs new finite float arrays of shape ``(N, 2)`` and ``(N,)``."""
    integ = _as_integrator(integrator)

    @_settings(max_examples)
    @given(integrator_inputs())
    def run(inputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]) -> None:
        center, rotation, force, moment, speed = inputs
        walls = die_walls(punch_velocity=speed)
        args = [_read_only(a) for a in (center, rotation, force, moment)]
        wall_before = (walls.p0.copy(), walls.p1.copy(), walls.velocity.copy())
        try:
            c, r = integ.advance(*args, walls)  # type: ignore[attr-defined]
        except ValueError as exc:
            if "read-only" not in str(exc):
                raise
            raise AssertionError(f"advance mutated its input (wrote into a read-only argument: {exc})"
                                 ) from None
        for name, a, b in zip(("center", "rotation", "force", "moment"), args,
                              (center, rotation, force, moment), strict=True):
            if not np.array_equal(a, b):
                raise AssertionError(f"advance mutated its input {name!r}")
        for name, a, b in zip(("p0", "p1", "velocity"), (walls.p0, walls.p1, walls.velocity),
                              wall_before, strict=True):
            if not np.array_equal(a, b):
                raise AssertionError(f"advance mutated walls.{name}")
        n = len(center)
        for name, out, shape, inp in (("center", c, (n, 2), args[0]), ("rotation", r, (n,), args[1])):
            out = np.asarray(out)
            if out.shape != shape or out.dtype.kind != "f":
                raise AssertionError(f"new {name}: shape {out.shape} dtype {out.dtype}, "
                                     f"expected {shape} float")
            if not np.all(np.isfinite(out)):
                raise AssertionError(f"new {name} is not finite for finite input")
            if np.shares_memory(out, inp):
                raise AssertionError(f"new {name} shares memory with the input (must be a new array)")

    run()


def _snapshot(sim: Simulation) -> dict[str, np.ndarray]:
    """Copies of every array of the simulation's state and boundary (what ``increment`` must not write)."""
    out: dict[str, np.ndarray] = {}
    for owner, obj in (("state", sim.state), ("boundary", sim.walls)):
        for f in attrs.fields(type(obj)):
            value = getattr(obj, f.name)
            if isinstance(value, np.ndarray):
                out[f"{owner}.{f.name}"] = value.copy()
    return out


def _compressed(config: StrategyConfiguration, factor: float) -> StrategyConfiguration:
    """``config`` with every centre and the die scaled by ``factor`` (< 1) about the die's origin."""
    die = config.die
    assert die is not None
    parts = [attrs.evolve(p, center=factor * np.asarray(p.center, dtype=float)) for p in config.particles]
    return attrs.evolve(config, particles=parts,
                        die=attrs.evolve(die, width=factor * die.width, height=factor * die.height))


def check_increment(integrator: Integrator | IntegratorFactory, *, max_examples: int = 6,
                    increments: int = 2, atol: float = 1e-6, shrink: bool = False) -> None:
    """Any integrator, through :meth:`Integrator.increment` on real simulations (docs/model.md §2.6, §6).

    Random dense dies with a moving punch, compressed affinely (centres and die) into
    overlaps, so that particles stay loaded at equilibrium. Each of ``increments`` increments
    must (1) write nothing (the state and the walls
    are bitwise as before ``increment``; the simulation commits), (2) return finite centres
    ``(N, 2)``, rotations ``(N,)`` and walls ``(W, 2)`` with ``0 < dt <= integrator.dt``,
    (3) for an integrator with a ``tolerance`` that is not an
    :class:`~hedgehog.integrators.ExplicitIntegrator` (an equilibrium integrator), return an
    evaluation whose every particle meets docs/model.md §6.4: ``|F_p| <= tol f_ref`` and
    ``|m_p| <= tol f_ref R_p``, and (4) not depend on the order of the particles: the permuted
    run gives the permuted centres and rotations to ``atol`` (m, rad; an iterative solver's
    rounding differs with the order). Each example builds and solves real simulations, so a
    failure is reported unshrunk unless ``shrink``.
    """
    from hypothesis import Phase, assume

    from hedgehog.integrators import ExplicitIntegrator
    from hedgehog.integrators.quasistatic import residuals
    from hedgehog.testing._factory import fresh
    from hedgehog.testing.strategies import dense_configurations

    def make() -> Integrator:
        return fresh(integrator, Integrator)  # type: ignore[type-abstract]

    probe = make()
    equilibrium = not isinstance(probe, ExplicitIntegrator) and hasattr(probe, "tolerance")

    phases = [Phase.explicit, Phase.reuse, Phase.generate] + ([Phase.shrink] if shrink else [])

    @settings(_settings(max_examples), phases=phases)
    @given(dense_configurations(die=True, punch_velocity=0.05, n_particles=st.integers(3, 7)),
           st.floats(0.88, 0.95), st.randoms(use_true_random=False))
    def run(config: object, factor: float, rnd: object) -> None:
        tight = _compressed(config, factor)  # type: ignore[arg-type]
        n = len(tight.particles)
        perm = rnd.sample(range(n), n)  # type: ignore[attr-defined]
        shuffled = attrs.evolve(tight, particles=[tight.particles[i] for i in perm])
        sims = [tight.builder().integrator(make()).allow_overlaps().build(),
                shuffled.builder().integrator(make()).allow_overlaps().build()]
        loaded = False
        for k in range(increments):
            incs: list[Increment] = []
            for sim in sims:
                before = _snapshot(sim)
                inc = sim.integrator.increment(sim.problem)
                for name, value in _snapshot(sim).items():
                    if not np.array_equal(value, before[name], equal_nan=True):
                        raise AssertionError(f"increment wrote {name} (increment {k + 1}): an "
                                             "integrator returns an Increment, the simulation commits it")
                w = len(sim.walls.p0)
                for name, a, shape in (("center", inc.center, (n, 2)), ("rotation", inc.rotation, (n,)),
                                       ("wall_p0", inc.wall_p0, (w, 2)), ("wall_p1", inc.wall_p1, (w, 2))):
                    a = np.asarray(a)
                    if a.shape != shape or not np.all(np.isfinite(a)):
                        raise AssertionError(f"Increment.{name}: shape {a.shape} (expected {shape}) or "
                                             f"not finite (increment {k + 1})")
                if not (0.0 < inc.dt <= sim.integrator.dt * (1 + 1e-12)):
                    raise AssertionError(f"Increment.dt = {inc.dt!r}, expected in "
                                         f"(0, {sim.integrator.dt!r}]")
                if equilibrium:
                    worst = residuals(inc.evaluation, sim.problem.reference_force)
                    tol = float(sim.integrator.tolerance)  # type: ignore[attr-defined]
                    if len(worst) and float(worst.max()) > tol * (1 + 1e-9):
                        p = int(np.argmax(worst))
                        raise AssertionError(f"increment {k + 1}: particle {p} keeps a relative "
                                             f"residual {float(worst[p]):.3g} > tolerance {tol:g} "
                                             "(docs/model.md §6.4)")
                loaded = loaded or bool(np.any(inc.evaluation.force > 0))
                sim.commit(inc)
                incs.append(inc)
            first, second = incs
            bad = ((np.abs(second.center - first.center[perm]).max(axis=1) > atol)
                   | (np.abs(second.rotation - first.rotation[perm]) > atol))
            if np.any(bad):
                q = int(np.flatnonzero(bad)[0])
                raise AssertionError(f"order dependence, increment {k + 1}: particle {perm[q]} (at {q} "
                                     f"after permuting) goes to {second.center[q].tolist()}, "
                                     f"{second.rotation[q]!r}; unpermuted {first.center[perm[q]].tolist()}, "
                                     f"{first.rotation[perm[q]]!r}")
        assume(loaded)

    run()


def check_integrator(integrator: Integrator | IntegratorFactory, *, max_examples: int = 30) -> None:
    """Run every check of this module on ``integrator`` (an instance or a factory of one).

    An :class:`~hedgehog.integrators.ExplicitIntegrator` gets the checks of ``advance`` and
    :func:`check_increment`; any other integrator (an equilibrium solver) :func:`check_increment`.
    """
    from hedgehog.integrators import ExplicitIntegrator

    integ = _as_integrator(integrator)
    if not (np.isfinite(integ.dt) and integ.dt > 0):
        raise AssertionError(f"dt must be finite and > 0, got {integ.dt!r}")
    if isinstance(integ, ExplicitIntegrator):
        check_pure_and_shapes(integ, max_examples=max(5, max_examples // 2))
        check_zero_force(integ, max_examples=max_examples)
        check_order_independence(integ, max_examples=max_examples)
    check_increment(integrator, max_examples=max(3, max_examples // 5))


__all__ = ["affine_die_flow", "check_increment", "check_integrator", "check_order_independence",
           "check_pure_and_shapes", "check_zero_force", "die_walls", "integrator_inputs"]
