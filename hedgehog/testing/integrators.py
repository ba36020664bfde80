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
  float arrays of shapes ``(N, 2)`` and ``(N,)``.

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

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hedgehog.boundary import Boundary, DieRoles
from hedgehog.integrators import Integrator
from hedgehog.walls import Die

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


def check_integrator(integrator: Integrator | IntegratorFactory, *, max_examples: int = 30) -> None:
    """Run every check of this module on ``integrator`` (an instance or a factory of one)."""
    integ = _as_integrator(integrator)
    if not (np.isfinite(integ.dt) and integ.dt > 0):
        raise AssertionError(f"dt must be finite and > 0, got {integ.dt!r}")
    check_pure_and_shapes(integ, max_examples=max(5, max_examples // 2))
    check_zero_force(integ, max_examples=max_examples)
    check_order_independence(integ, max_examples=max_examples)


__all__ = ["affine_die_flow", "check_integrator", "check_order_independence", "check_pure_and_shapes",
           "check_zero_force", "die_walls", "integrator_inputs"]
