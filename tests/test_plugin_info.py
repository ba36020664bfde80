"""The plugin listing (``hedgehog plugins``) and the provenance recorded in a run's metadata."""

from __future__ import annotations

from pathlib import Path

from hedgehog import NoConstraint, NSquared, OverdampedEuler, Prandtl, plugin_info, registry
from tests.fakedist import make_dist

LAW = """
    from typing import ClassVar

    import attrs
    import numpy as np

    from hedgehog.laws import SpikeLaw, parameter_field


    @attrs.frozen
    class Toy(SpikeLaw):
        '''Linear elastic toy law (test fixture).'''

        E: float = parameter_field("Pa", "Young's modulus", default=5.0)
        yield_stress: float = attrs.field(default=1.0)
        parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
        units: ClassVar[dict[str, str]] = {"yield_stress": "MPa"}

        def initial_state(self, n):
            return {"plastic_strain": np.zeros(n)}

        def stress(self, strain, state, dt):
            return self.E * (strain - state["plastic_strain"]), dict(state)
"""


def by_name(infos: list[plugin_info.PluginInfo], name: str) -> list[plugin_info.PluginInfo]:
    return [i for i in infos if i.name == name]


def test_builtins_are_listed_with_distribution_and_parameters() -> None:
    infos = plugin_info.list_plugins()
    groups = {i.group for i in infos}
    assert set(registry.GROUPS.values()) <= groups
    (prandtl,) = by_name(infos, "prandtl")
    assert prandtl.ok and prandtl.distribution == "hedgehog-dem" and prandtl.version
    assert prandtl.class_path == "hedgehog.laws.prandtl:Prandtl"
    params = {p.name: p for p in prandtl.parameters}
    assert set(params) == {"E", "yield_stress"}
    assert params["E"].required and params["E"].unit == "Pa"
    (euler,) = by_name(infos, "overdamped_euler")
    eparams = {p.name: p for p in euler.parameters}
    assert eparams["dt"].unit == "s" and eparams["dt"].required
    assert not eparams["background"].required and eparams["background"].default == "none"
    assert "time step" in eparams["dt"].doc


def test_units_from_metadata_and_from_the_units_mapping(site: Path) -> None:
    make_dist(site, "fake-toy", "3.1", {"hedgehog.spike_laws": {"toy": "fake_toy:Toy"}}, {"fake_toy": LAW})
    (toy,) = by_name(plugin_info.list_plugins("spike_law"), "toy")
    params = {p.name: p for p in toy.parameters}
    assert (params["E"].default, params["E"].unit, params["E"].doc) == (5.0, "Pa", "Young's modulus")
    assert (params["yield_stress"].default, params["yield_stress"].unit) == (1.0, "MPa")
    assert toy.distribution == "fake-toy" and toy.version == "3.1"


def test_broken_and_duplicate_plugins_are_listed_not_raised(site: Path) -> None:
    make_dist(site, "fake-bad", "0.2", {"hedgehog.broad_phases": {"bad": "fake_bad:Grid"}},
              {"fake_bad": "raise ImportError('needs libfoo')\n"})
    make_dist(site, "fake-one", "1.0", {"hedgehog.spike_laws": {"dup": "fake_toy:Toy"}}, {"fake_toy": LAW})
    make_dist(site, "fake-two", "1.0", {"hedgehog.spike_laws": {"dup": "fake_toy:Toy"}})
    infos = plugin_info.list_plugins()
    (bad,) = by_name(infos, "bad")
    assert bad.status == "broken" and "fake-bad" in bad.error and "needs libfoo" in bad.error
    dups = by_name(infos, "dup")
    assert len(dups) == 2 and all(d.status == "duplicate" for d in dups)
    assert "fake-two" in next(d for d in dups if d.distribution == "fake-one").error
    assert by_name(infos, "prandtl")[0].ok
    table = plugin_info.format_plugin_table()
    assert "[BROKEN]" in table and "needs libfoo" in table and "[DUPLICATE]" in table


def test_table_lists_every_group_name_version_and_units() -> None:
    table = plugin_info.format_plugin_table()
    for group in registry.GROUPS.values():
        assert group in table
    line = next(ln for ln in table.splitlines() if ln.strip().startswith("prandtl "))
    assert "hedgehog-dem 0.1.0" in line and "hedgehog.laws.prandtl:Prandtl" in line
    assert any(ln.split()[:3] == ["dt", "required", "s"] for ln in table.splitlines())
    assert plugin_info.format_plugin_table("integrator").startswith("hedgehog.integrators")


def test_provenance_of_builtins_and_of_plain_classes(site: Path) -> None:
    p = plugin_info.provenance(Prandtl(E=1.0, yield_stress=1.0))
    assert p == {"kind": "spike_law", "name": "prandtl", "distribution": "hedgehog-dem", "version": "0.1.0",
                 "class": "hedgehog.laws.prandtl:Prandtl"}
    assert plugin_info.provenance(NSquared())["name"] == "nsquared"
    assert plugin_info.provenance(OverdampedEuler)["name"] == "overdamped_euler"
    assert plugin_info.provenance(NoConstraint())["name"] == "none"
    make_dist(site, "fake-toy", "3.1", {"hedgehog.spike_laws": {"toy": "fake_toy:Toy"}}, {"fake_toy": LAW})
    toy = registry.create("spike_law", "toy")
    assert plugin_info.provenance(toy) == {"kind": "spike_law", "name": "toy", "distribution": "fake-toy",
                                           "version": "3.1", "class": "fake_toy:Toy"}


def test_provenance_of_an_unregistered_class_path() -> None:
    from hedgehog.walls import Die

    p = plugin_info.provenance(Die(1.0, 1.0))
    assert p["name"] is None and p["class"] == "hedgehog.walls:Die" and p["distribution"] == "hedgehog-dem"
