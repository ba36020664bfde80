"""Run by .ci/wheels from an empty folder in a fresh venv holding only the built wheels.

Every first-party plugin is resolved by its entry-point name from the installed
``hedgehog-dem-plugins`` wheel and passes its conformance kit (``hedgehog.testing``, from the
``hedgehog-dem[testing]`` wheel); nothing is imported from the source tree.
"""

from __future__ import annotations

import importlib.metadata
import os
from collections.abc import Callable
from typing import Any

import hedgehog_plugins
import pytest

import hedgehog
from hedgehog import registry
from hedgehog.testing import check_broad_phase, check_constraint, check_spike_law

SOURCE = os.environ.get("HEDGEHOG_SOURCE_TREE", "")

#: Every entry point of hedgehog-dem-plugins and the parameters its kit runs with.
FIRST_PARTY: dict[tuple[str, str], dict[str, Any]] = {
    ("spike_law", "linear_hardening"): {"E": 200.0, "yield_stress": 1.0, "isotropic_modulus": 50.0,
                                        "kinematic_modulus": 50.0},
    ("spike_law", "viscoplastic"): {"E": 100.0, "yield_stress": 1.0, "viscosity": 0.05},
    ("broad_phase", "cell_list"): {"skin": 0.3},
    ("constraint", "area_plastic"): {},
    ("constraint", "area_pressure"): {"bulk_modulus": 50.0},
}

KIND_OF_GROUP = {group: kind for kind, group in registry.GROUPS.items()}


def test_the_packages_come_from_site_packages() -> None:
    for mod in (hedgehog, hedgehog_plugins):
        assert "site-packages" in mod.__file__
        assert not SOURCE or not mod.__file__.startswith(SOURCE)
    assert hedgehog.__version__ == importlib.metadata.version("hedgehog-dem")


def test_every_first_party_entry_point_is_checked() -> None:
    eps = importlib.metadata.distribution("hedgehog-dem-plugins").entry_points
    assert {(KIND_OF_GROUP[ep.group], ep.name) for ep in eps} == set(FIRST_PARTY)


def _factory(kind: str, name: str) -> Callable[[], Any]:
    params = FIRST_PARTY[(kind, name)]
    return lambda: registry.create(kind, name, **params)


@pytest.mark.parametrize("name", [n for k, n in FIRST_PARTY if k == "spike_law"])
def test_spike_law_kit(name: str) -> None:
    check_spike_law(_factory("spike_law", name))


@pytest.mark.parametrize("name", [n for k, n in FIRST_PARTY if k == "broad_phase"])
def test_broad_phase_kit(name: str) -> None:
    check_broad_phase(_factory("broad_phase", name), exact=True)


@pytest.mark.parametrize("name", [n for k, n in FIRST_PARTY if k == "constraint"])
def test_constraint_kit(name: str) -> None:
    check_constraint(_factory("constraint", name), max_examples=4)
