"""The constraint kit passes NoConstraint and catches broken constraints."""

from __future__ import annotations

import attrs
import numpy as np
import pytest

from hedgehog.constraints import Constraint, NoConstraint
from hedgehog.step import Adjustment
from hedgehog.testing.constraints import (
    check_constraint,
    check_constraint_order_independence,
    check_satisfied_unchanged,
)


def test_no_constraint_passes() -> None:
    check_constraint(NoConstraint, max_examples=8)


def test_instance_is_copied_for_each_simulation() -> None:
    check_satisfied_unchanged(NoConstraint(), max_examples=3)


@attrs.frozen
class AlwaysShrink(Constraint):
    """Broken: shortens every spike by 0.1 %, satisfied or not."""

    def adjust(self, trial):
        return Adjustment(length=trial.spikes.length * 0.999)


@attrs.define
class PushesFirstBound(Constraint):
    """Broken: pushes whichever particle was first at bind, in contact or not."""

    def adjust(self, trial):
        force = np.zeros((trial.topology.n_particles, 2))
        force[0] = (1e-3, 0.0)
        return Adjustment(force=force)


@attrs.frozen
class FavoursParticleZero(Constraint):
    """Broken: doubles the loaded spike forces of particle 0 only (touches only particles in contact)."""

    def adjust(self, trial):
        f = trial.spikes.force
        return Adjustment(spike_force=np.where((f > 0) & (trial.topology.owner == 0), f, 0.0))


def test_kit_catches_changing_a_satisfied_particle() -> None:
    with pytest.raises(AssertionError, match="separated particles, step 1: particle 0: spike length"):
        check_satisfied_unchanged(AlwaysShrink, max_examples=5)


def test_kit_catches_extra_force_on_a_satisfied_particle() -> None:
    with pytest.raises(AssertionError, match="particle 0: center"):
        check_satisfied_unchanged(PushesFirstBound, max_examples=5)


def test_order_dependent_constraint_passes_the_first_check_but_not_the_second() -> None:
    check_satisfied_unchanged(FavoursParticleZero, max_examples=5)
    with pytest.raises(AssertionError, match="order dependence"):
        check_constraint_order_independence(FavoursParticleZero, max_examples=10)


def test_factory_must_return_a_constraint() -> None:
    with pytest.raises(AssertionError, match="not a Constraint"):
        check_satisfied_unchanged(lambda: "area", max_examples=2)
