"""Sweep designs and files: dotted keys, grids, Latin hypercubes, seeds, fingerprints, validation up front."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
from configs import die_config
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog.config import parse_config
from hedgehog.errors import ConfigError
from hedgehog.sweeps import design, overrides
from hedgehog.sweeps.record import fingerprint
from hedgehog.sweeps.spec import parse_sweep

BASE = tomllib.loads(die_config(output='formats = ["history"]'))


def test_parse_key_reads_tables_and_indices() -> None:
    assert overrides.parse_key("material.mixture[0].E") == ("material", "mixture", 0, "E")
    assert overrides.parse_key("integrator.lambda") == ("integrator", "lambda")
    for bad in ("", "a..b", ".a", "a.", "a[x]", "[0].a", "a b"):
        with pytest.raises(ConfigError, match="dotted config key"):
            overrides.parse_key(bad)


names = st.text(alphabet="abcdefgh_", min_size=1, max_size=6)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(path=st.lists(names, min_size=1, max_size=4), value=st.floats(allow_nan=False) | st.text(max_size=4))
def test_set_key_then_get_key_gives_the_value_and_leaves_the_base(path: list[str], value: object) -> None:
    key = ".".join(path)
    base = copy.deepcopy(BASE)
    out = overrides.set_key(base, key, value)
    assert overrides.get_key(out, key) == value
    assert base == BASE


def test_set_key_into_an_array_of_tables_and_errors() -> None:
    doc = {"material": {"mixture": [{"E": 1.0}, {"E": 2.0}]}}
    assert overrides.set_key(doc, "material.mixture[1].E", 5.0)["material"]["mixture"][1]["E"] == 5.0
    with pytest.raises(ConfigError, match=r"material.mixture\[2\].E: index \[2\] is out of range"):
        overrides.set_key(doc, "material.mixture[2].E", 5.0)
    with pytest.raises(ConfigError, match="no array"):
        overrides.set_key({}, "material.mixture[0].E", 5.0)


def test_grid_is_the_product_with_the_first_axis_slowest() -> None:
    a = design.parse_axis("material.E", [1.0, 2.0], "grid")
    b = design.parse_axis("particles.count", {"start": 2, "stop": 6, "num": 3, "integer": True}, "grid")
    pts = design.design([a, b], [], (7, 8))
    assert len(pts) == 2 * 3 * 2
    assert pts[0] == {"material.E": 1.0, "particles.count": 2, "particles.seed": 7}
    assert pts[1]["particles.seed"] == 8 and pts[2]["particles.count"] == 4
    assert [p["material.E"] for p in pts[:6]] == [1.0] * 6


def test_ranges_hit_their_ends_exactly() -> None:
    lin = design.parse_axis("k.x", {"start": 2.5, "stop": 10.0, "num": 4}, "grid")
    assert lin.values == (2.5, 5.0, 7.5, 10.0)
    log = design.parse_axis("k.x", {"start": 2.5, "stop": 20.0, "num": 4, "log": True}, "grid")
    assert log.values[0] == 2.5 and log.values[-1] == 20.0
    np.testing.assert_allclose(log.values, [2.5, 5.0, 10.0, 20.0], rtol=1e-14)
    with pytest.raises(ConfigError, match=r"grid\['k.x'\].num"):
        design.parse_axis("k.x", {"start": 1, "stop": 2, "num": 5, "integer": True}, "grid")


@settings(derandomize=True, max_examples=25, deadline=None)
@given(n=st.integers(1, 30), seed=st.integers(0, 1000))
def test_latin_hypercube_puts_one_sample_in_every_stratum(n: int, seed: int) -> None:
    pts = design.lhs_points({"samples": n, "seed": seed, "a.x": {"min": 2.0, "max": 4.0},
                             "a.y": {"min": 1.0, "max": 100.0, "log": True}})
    assert len(pts) == n
    x = np.array([p["a.x"] for p in pts])
    y = np.array([p["a.y"] for p in pts])
    assert sorted(np.floor((x - 2.0) / 2.0 * n).astype(int)) == list(range(n))
    assert sorted(np.floor(np.log(y) / np.log(100.0) * n).astype(int)) == list(range(n))
    assert pts == design.lhs_points({"samples": n, "seed": seed, "a.x": {"min": 2.0, "max": 4.0},
                                     "a.y": {"min": 1.0, "max": 100.0, "log": True}})


def test_integer_hypercube_axis_covers_every_integer() -> None:
    axis = {"min": 4, "max": 8, "integer": True}
    pts = design.lhs_points({"samples": 5, "seed": 3, "particles.count": axis})
    assert sorted(p["particles.count"] for p in pts) == [4, 5, 6, 7, 8]


def test_seeds() -> None:
    assert design.parse_seeds({"start": 3, "count": 3}) == (3, 4, 5)
    with pytest.raises(ConfigError, match=r"seeds.*twice"):
        design.parse_seeds([1, 1])
    with pytest.raises(ConfigError, match=r"seeds\[1\]"):
        design.parse_seeds([1, -2])


def test_fingerprint_follows_values_not_location() -> None:
    cfg = parse_config(BASE, source="a.toml")
    same = parse_config({**BASE, "output": {**BASE["output"], "dir": "elsewhere"}}, source="b.toml")
    other = parse_config(overrides.set_key(BASE, "material.yield_stress", 5.5), source="a.toml")
    assert fingerprint(cfg.to_dict()) == fingerprint(same.to_dict())
    assert fingerprint(cfg.to_dict()) != fingerprint(other.to_dict())


def test_sweep_file_makes_one_validated_run_per_point(tmp_path: Path) -> None:
    doc = {"base": BASE, "out": str(tmp_path / "o"), "seeds": [1, 2],
           "grid": {"material.yield_stress": [4.0, 6.0]},
           "lhs": {"samples": 2, "seed": 1, "integrator.lambda": {"min": 1.0, "max": 3.0}}}
    s = parse_sweep(doc)
    assert len(s.runs) == 8
    assert s.axes == ("material.yield_stress", "integrator.lambda", "particles.seed")
    assert s.colour_by == "material.yield_stress"
    assert [r.seed for r in s.runs[:2]] == [1, 2]
    assert len({r.fingerprint for r in s.runs}) == 8
    assert Path(s.runs[3].run_dir).name == "run_0003"


@pytest.mark.parametrize(("axis", "values", "match"), [
    ("material.yield_stress", [5.0, -1.0],
     r"^material.yield_stress: must be finite and > 0, got -1.0 "
     r"\(sweep run 1: material.yield_stress = -1.0\)$"),
    ("material.yeld_stress", [5.0], r"^material.yeld_stress: unknown parameter"),
    ("integrator.lambda", ["fast"], r"^integrator.lambda: must be a number"),
    ("friction.mu", [0.3], r"^friction.mu: unknown key"),
])
def test_a_bad_axis_is_one_error_naming_its_key(axis: str, values: list[object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_sweep({"base": BASE, "grid": {axis: values}})


def test_sweep_file_errors_name_the_sweep_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^gird: unknown key"):
        parse_sweep({"base": BASE, "gird": {}})
    with pytest.raises(ConfigError, match="colour_by"):
        parse_sweep({"base": BASE, "grid": {"material.E": [1.0]}, "colour_by": "material.F"})
    with pytest.raises(ConfigError, match="is also a grid axis"):
        parse_sweep({"base": BASE, "grid": {"material.E": [100.0]},
                     "lhs": {"samples": 2, "material.E": {"min": 1.0, "max": 2.0}}})
    with pytest.raises(ConfigError, match="cannot be read"):
        parse_sweep({"base": "missing.toml"}, tmp_path / "s.toml")
