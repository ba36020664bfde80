"""The integrator kit passes OverdampedEuler (both backgrounds) and catches broken integrators."""

from __future__ import annotations

import attrs
import numpy as np
import pytest

from hedgehog import OverdampedEuler
from hedgehog.integrators import ExplicitIntegrator
from hedgehog.testing.integrators import (
    affine_die_flow,
    check_integrator,
    check_order_independence,
    check_pure_and_shapes,
    check_zero_force,
    die_walls,
)


@pytest.mark.parametrize("background", ["none", "die"])
def test_overdamped_euler_passes(background: str) -> None:
    check_integrator(OverdampedEuler(dt=1e-3, translational_resistance=2.0, rotational_resistance=0.5,
                                     background=background), max_examples=25)


def test_factory_is_accepted() -> None:
    check_zero_force(lambda: OverdampedEuler(dt=0.1, translational_resistance=1.0,
                                             rotational_resistance=1.0), max_examples=5)


def test_affine_flow_closed_form() -> None:
    walls = die_walls(width=4.0, height=2.0, punch_velocity=0.5, origin=(1.0, 3.0))
    c = np.array([[1.5, 3.0], [2.0, 4.0], [3.0, 5.0]])
    np.testing.assert_allclose(affine_die_flow(c, walls), [[0, 0], [0, -0.25], [0, -0.5]], atol=1e-15)


@attrs.frozen
class Drifting(ExplicitIntegrator):
    """Broken: moves every particle by a constant velocity, force or not."""

    dt: float = 1e-2

    def advance(self, center, rotation, force, moment, walls):
        return center + force * self.dt + np.array([1e-3, 0.0]), rotation + moment * self.dt


@attrs.frozen
class UniformPunchFlow(OverdampedEuler):
    """Broken: claims the die background but moves everything at the punch velocity."""

    def background_velocity(self, center, walls):
        return np.broadcast_to(walls.velocity[walls.index("top")], center.shape).copy()


@attrs.frozen
class FirstParticleFavoured(ExplicitIntegrator):
    """Broken: particle 0 (whichever it is) gets half the resistance."""

    dt: float = 1e-2

    def advance(self, center, rotation, force, moment, walls):
        w = np.ones(len(center))
        w[0] = 2.0
        return center + w[:, None] * force * self.dt, rotation + w * moment * self.dt


@attrs.frozen
class InPlace(ExplicitIntegrator):
    """Broken: updates the input arrays in place."""

    dt: float = 1e-2

    def advance(self, center, rotation, force, moment, walls):
        center += force * self.dt
        rotation += moment * self.dt
        return center, rotation


@attrs.frozen
class TouchesRotations(ExplicitIntegrator):
    """Broken: rotates particles without a moment."""

    dt: float = 1e-2

    def advance(self, center, rotation, force, moment, walls):
        return center + force * self.dt, rotation + 1e-9


def test_kit_catches_drift() -> None:
    with pytest.raises(AssertionError, match="still walls: particle"):
        check_zero_force(Drifting(), max_examples=10)


def test_kit_catches_a_wrong_background_flow() -> None:
    broken = UniformPunchFlow(dt=1e-2, translational_resistance=1.0, rotational_resistance=1.0,
                              background="die")
    with pytest.raises(AssertionError, match="expected the affine die flow"):
        check_zero_force(broken, max_examples=20)


def test_kit_catches_die_flow_without_die_background() -> None:
    @attrs.frozen
    class Sneaky(OverdampedEuler):
        def advance(self, center, rotation, force, moment, walls):
            return (center + (force / self.translational_resistance + affine_die_flow(center, walls))
                    * self.dt, rotation + moment * self.dt / self.rotational_resistance)

    with pytest.raises(AssertionError, match="no motion"):
        check_zero_force(Sneaky(dt=1e-2, translational_resistance=1.0, rotational_resistance=1.0),
                         max_examples=20)


def test_kit_catches_order_dependence() -> None:
    with pytest.raises(AssertionError, match="order dependence"):
        check_order_independence(FirstParticleFavoured(), max_examples=20)


@attrs.frozen
class InPlaceNoChange(ExplicitIntegrator):
    """Broken: writes into its inputs, but values that leave them as they were (a zero increment)."""

    dt: float = 1e-2

    def advance(self, center, rotation, force, moment, walls):
        center *= 1.0
        return center.copy(), rotation.copy()


def test_kit_catches_mutation() -> None:
    """One AssertionError (not an ExceptionGroup), whatever examples are drawn: also for a zero force."""
    with pytest.raises(AssertionError, match="mutated its input") as info:
        check_pure_and_shapes(InPlace(), max_examples=10)
    assert type(info.value) is AssertionError


def test_kit_catches_a_write_that_changes_no_value() -> None:
    with pytest.raises(AssertionError, match="mutated its input"):
        check_pure_and_shapes(InPlaceNoChange(), max_examples=3)


def test_kit_catches_rotation_without_moment() -> None:
    with pytest.raises(AssertionError, match="rotated"):
        check_integrator(TouchesRotations(), max_examples=10)


# check_increment: any integrator through increment(problem), equilibrium solvers included.

from hedgehog.integrators import Integrator, Problem  # noqa: E402
from hedgehog.integrators.quasistatic import QuasiStatic  # noqa: E402
from hedgehog.step import Increment  # noqa: E402
from hedgehog.testing.integrators import check_increment  # noqa: E402


def test_the_quasi_static_integrator_passes() -> None:
    check_integrator(lambda: QuasiStatic(dt=0.2), max_examples=20)


@attrs.define
class OneEvaluation(Integrator):
    """Claims a tolerance but stops after one evaluation: not in equilibrium."""

    dt: float = 0.2
    tolerance: float = 1e-6

    def increment(self, problem: Problem) -> Increment:
        cfg = problem.configuration
        p0, p1 = problem.boundary.moved(cfg.wall_p0, cfg.wall_p1, self.dt)
        ev = problem.evaluate(cfg, self.dt)
        return Increment(evaluation=ev, center=cfg.center.copy(), rotation=cfg.rotation.copy(),
                         wall_p0=p0, wall_p1=p1, dt=self.dt)


@attrs.define
class WritesTheState(OneEvaluation):
    """Moves the committed centres itself instead of returning them."""

    def increment(self, problem: Problem) -> Increment:
        inc = super().increment(problem)
        problem.state.center[:] += 1e-3
        return inc


@attrs.define
class TooLong(OneEvaluation):
    def increment(self, problem: Problem) -> Increment:
        return attrs.evolve(super().increment(problem), dt=2 * self.dt)


@attrs.define
class FirstParticleSpecial(OneEvaluation):
    """Out-of-equilibrium aside, moves whichever particle comes first."""

    tolerance: float = 1e9

    def increment(self, problem: Problem) -> Increment:
        inc = super().increment(problem)
        center = inc.center.copy()
        center[0, 0] += 1e-3
        return attrs.evolve(inc, center=center)


@pytest.mark.parametrize(("integrator", "message"), [
    (OneEvaluation, "relative residual"), (WritesTheState, "increment wrote state.center"),
    (TooLong, "Increment.dt"), (FirstParticleSpecial, "order dependence")])
def test_check_increment_catches(integrator: type, message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_increment(integrator, max_examples=4)
