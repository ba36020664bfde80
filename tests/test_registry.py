"""Name resolution: entry points, module:Class paths, interface checks, duplicates, broken plugins.

Fake distributions are real ``*.dist-info`` directories with an ``entry_points.txt`` on a
temporary ``sys.path`` entry, so the tests exercise ``importlib.metadata`` itself.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from hedgehog import OverdampedEuler, Prandtl, SimulationBuilder, registry
from hedgehog.errors import PluginError, ValidationError
from hedgehog.laws import SpikeLaw
from tests.fakedist import make_dist

GOOD_LAW = """
    import attrs
    from hedgehog.laws.prandtl import Prandtl

    @attrs.frozen
    class SoftPrandtl(Prandtl):
        '''A Prandtl law under another name (test fixture).'''
"""


def test_builtin_names_resolve_through_entry_points() -> None:
    assert registry.load_class("spike_law", "prandtl") is Prandtl
    assert registry.load_class("hedgehog.integrators", "overdamped_euler") is OverdampedEuler
    assert "nsquared" in registry.names("broad_phase")
    assert "none" in registry.names("constraint")


def test_module_class_path_resolves_and_creates() -> None:
    assert registry.load_class("spike_law", "hedgehog.laws.prandtl:Prandtl") is Prandtl
    law = registry.create("spike_law", "hedgehog.laws.prandtl:Prandtl", E=10.0, yield_stress=2.0)
    assert isinstance(law, Prandtl) and law.E == 10.0 and law.yield_stress == 2.0


def test_builder_accepts_a_class_path() -> None:
    b = SimulationBuilder().spike_law("hedgehog.laws:Prandtl", E=3.0, yield_stress=1.0)
    assert isinstance(b._law, Prandtl)


@pytest.mark.parametrize("path", ["hedgehog.walls:Die", "hedgehog.laws:SpikeLaw",
                                  "hedgehog.integrators.euler:OverdampedEuler"])
def test_interface_check_rejects_a_wrong_class(path: str) -> None:
    with pytest.raises(PluginError, match="does not implement"):
        registry.load_class("spike_law", path)


def test_class_path_errors_name_the_problem() -> None:
    with pytest.raises(PluginError, match="cannot be imported"):
        registry.load_class("spike_law", "no_such_module_xyz:Law")
    with pytest.raises(PluginError, match="no attribute 'Nope'"):
        registry.load_class("spike_law", "hedgehog.laws:Nope")
    with pytest.raises(PluginError, match=r"installed: .*prandtl"):
        registry.load_class("spike_law", "no_such_law")
    with pytest.raises(PluginError, match=r"no spike_law named 'nsquared'.*'nsquared' is a broad_phase"):
        registry.load_class("spike_law", "nsquared")
    with pytest.raises(PluginError, match="unknown kind"):
        registry.load_class("material", "prandtl")


def test_entry_point_of_a_new_distribution_resolves(site: Path) -> None:
    make_dist(site, "fake-soft", "1.2.3", {"hedgehog.spike_laws": {"soft": "fake_soft:SoftPrandtl"}},
              {"fake_soft": GOOD_LAW})
    cls = registry.load_class("spike_law", "soft")
    assert issubclass(cls, SpikeLaw) and cls.__name__ == "SoftPrandtl"
    assert registry.create("spike_law", "soft", E=1.0, yield_stress=1.0).E == 1.0


def test_entry_point_to_a_wrong_class_is_rejected(site: Path) -> None:
    make_dist(site, "fake-wrong", "0.1", {"hedgehog.spike_laws": {"wrong": "fake_wrong:NotALaw"}},
              {"fake_wrong": "class NotALaw:\n    pass\n"})
    with pytest.raises(PluginError, match=r"'wrong' from distribution fake-wrong.*does not implement"):
        registry.load_class("spike_law", "wrong")


def test_duplicate_name_across_two_distributions_names_both(site: Path) -> None:
    for dist in ("fake-alpha", "fake-beta"):
        make_dist(site, dist, "2.0", {"hedgehog.spike_laws": {"twin": "fake_soft:SoftPrandtl"}})
    (site / "fake_soft.py").write_text(textwrap.dedent(GOOD_LAW))
    with pytest.raises(PluginError) as info:
        registry.load_class("spike_law", "twin")
    msg = str(info.value)
    assert "fake-alpha" in msg and "fake-beta" in msg and "'twin'" in msg
    assert registry.load_class("spike_law", "prandtl") is Prandtl


def test_duplicate_with_a_builtin_name_is_an_error(site: Path) -> None:
    make_dist(site, "fake-shadow", "0.1", {"hedgehog.spike_laws": {"prandtl": "fake_soft:SoftPrandtl"}},
              {"fake_soft": GOOD_LAW})
    both = r"hedgehog-dem 0\.1\.0.*fake-shadow|fake-shadow.*hedgehog-dem 0\.1\.0"
    with pytest.raises(PluginError, match=both):
        registry.load_class("spike_law", "prandtl")
    assert registry.load_class("spike_law", "hedgehog.laws.prandtl:Prandtl") is Prandtl


def test_broken_plugin_is_reported_and_others_still_work(site: Path) -> None:
    make_dist(site, "fake-broken", "0.9",
              {"hedgehog.spike_laws": {"broken": "fake_broken:Law", "missing": "fake_absent_mod:Law"}},
              {"fake_broken": "import numpy\nraise RuntimeError('boom at import')\n"})
    make_dist(site, "fake-soft", "1.0", {"hedgehog.spike_laws": {"soft": "fake_soft:SoftPrandtl"}},
              {"fake_soft": GOOD_LAW})
    with pytest.raises(PluginError) as info:
        registry.load_class("spike_law", "broken")
    msg = str(info.value)
    assert "fake-broken" in msg and "RuntimeError" in msg and "boom at import" in msg
    with pytest.raises(PluginError, match=r"fake-broken.*ModuleNotFoundError.*fake_absent_mod"):
        registry.load_class("spike_law", "missing")
    assert registry.load_class("spike_law", "soft").__name__ == "SoftPrandtl"
    assert registry.load_class("spike_law", "prandtl") is Prandtl
    assert registry.create("integrator", "overdamped_euler", dt=1.0, translational_resistance=1.0,
                           rotational_resistance=1.0).dt == 1.0


def test_scans_are_cached_and_follow_sys_path(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = registry.registrations("spike_law")
    assert registry.registrations("spike_law") is first
    other = site / "later"
    make_dist(other, "fake-late", "0.1", {"hedgehog.spike_laws": {"late": "fake_soft:SoftPrandtl"}})
    assert "late" not in registry.names("spike_law")
    monkeypatch.syspath_prepend(str(other))
    assert "late" in registry.names("spike_law")
    make_dist(site, "fake-installed-later", "0.1",
              {"hedgehog.spike_laws": {"later": "fake_soft:SoftPrandtl"}})
    assert "later" in registry.names("spike_law")


def test_unknown_parameter_names_it_and_the_allowed_ones() -> None:
    with pytest.raises(ValidationError) as info:
        registry.create("spike_law", "prandtl", E=1.0, yield_strees=1.0)
    assert info.value.field == "spike_law.yield_strees"
    assert "'E'" in str(info.value) and "'yield_stress'" in str(info.value)
    assert isinstance(info.value, PluginError)


def test_missing_parameter_is_named() -> None:
    with pytest.raises(registry.ParameterError, match="translational_resistance"):
        registry.create("integrator", "overdamped_euler", dt=1e-3)


def test_wrong_values_are_named() -> None:
    with pytest.raises(ValidationError) as info:
        registry.create("spike_law", "prandtl", E="stiff", yield_stress=1.0)
    assert info.value.field == "Prandtl.E" and "must be a number, got str 'stiff'" in str(info.value)
    with pytest.raises(ValidationError) as info:
        registry.create("spike_law", "prandtl", E=-5.0, yield_stress=1.0)
    assert info.value.field == "spike_law.E" and "> 0" in str(info.value)
    with pytest.raises(ValidationError, match=r"integrator\.dt"):
        registry.create("integrator", "overdamped_euler", dt=0.0, translational_resistance=1.0,
                        rotational_resistance=1.0)


def test_instance_passes_through_and_rejects_parameters() -> None:
    law = Prandtl(E=1.0, yield_stress=1.0)
    assert registry.create("spike_law", law) is law
    with pytest.raises(PluginError, match="together with an instance"):
        registry.create("spike_law", law, E=2.0)
    with pytest.raises(PluginError, match="does not implement"):
        registry.create("spike_law", OverdampedEuler)
