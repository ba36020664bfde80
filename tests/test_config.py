"""The config schema: valid files parse, every error path names its key and what is allowed."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest

from hedgehog.config import (
    DEFAULT_KAPPA,
    DEFAULT_LAMBDA,
    Config,
    SizeDistribution,
    derived_defaults,
    load_config,
    parse_config,
)
from hedgehog.errors import ConfigError

BASE: dict[str, Any] = {
    "particles": {"count": 4, "spikes": 12, "radius": 1.0, "seed": 3, "packing_fraction": 0.3},
    "material": {"law": "prandtl", "E": 100.0, "yield_stress": 5.0},
    "die": {"width": 6.0, "stages": [{"kind": "compact", "velocity": 0.01, "until_density": 0.6},
                                     {"kind": "unload"}]},
}


def cfg_with(**changes: Any) -> dict[str, Any]:
    """BASE with dotted keys set (a value of DELETE removes the key); list items as ``stages.0``."""
    d = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        parts = dotted.split("__")
        node: Any = d
        for p in parts[:-1]:
            node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
        last = parts[-1]
        if value is DELETE:
            del node[last]
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return d


DELETE = object()


def test_base_config_parses_with_documented_defaults() -> None:
    cfg = parse_config(BASE)
    assert isinstance(cfg, Config)
    assert cfg.particles.count == 4 and cfg.particles.spikes == 12
    assert cfg.particles.angle_jitter == 0.3 and cfg.particles.length_jitter == 0.2
    assert cfg.integrator.name == "overdamped_euler"
    assert cfg.integrator.kappa == DEFAULT_KAPPA and cfg.integrator.lambda_ == DEFAULT_LAMBDA
    assert cfg.constraint.name == "none"
    assert cfg.broad_phase.name in ("cell_list", "nsquared")
    assert cfg.output.frame_period == 100 and cfg.output.history_period == 10
    assert cfg.output.formats == ("vtk", "history", "figures")
    unload = cfg.die.stages[1]
    assert unload.velocity == 0.01, "unload speed defaults to the preceding compaction speed"
    assert [s.name for s in cfg.die.stages] == ["compact", "unload"]


def test_derived_defaults_hit_the_kappa_and_lambda_targets() -> None:
    """docs/model.md §5: kappa = n (E A / r) dt / r_t and Lambda = r_t v / (sigma_y A) as configured."""
    cfg = parse_config(cfg_with(integrator={"kappa": 0.4, "lambda": 2.0}))
    p = cfg.integrator_params()
    n, r, e, sy, v = 12, 1.0, 100.0, 5.0, 0.01
    a = 2 * math.pi * r / n
    assert n * (e * a / r) * p["dt"] / p["translational_resistance"] == pytest.approx(0.4)
    assert p["translational_resistance"] * v / (sy * a) == pytest.approx(2.0)
    assert p["rotational_resistance"] == pytest.approx(p["translational_resistance"] * r * r)


def test_explicit_integrator_parameters_win_over_derived_ones() -> None:
    cfg = parse_config(cfg_with(integrator={"dt": 1e-3, "translational_resistance": 7.0}))
    p = cfg.integrator_params()
    assert p["dt"] == 1e-3 and p["translational_resistance"] == 7.0
    assert p["rotational_resistance"] == pytest.approx(7.0)


def test_mixture_uses_stiffest_and_weakest_material_for_the_defaults() -> None:
    mix = {"mixture": [{"fraction": 0.25, "law": "prandtl", "E": 400.0, "yield_stress": 5.0},
                       {"fraction": 0.75, "law": "prandtl", "E": 100.0, "yield_stress": 2.0}]}
    cfg = parse_config(cfg_with(material=mix))
    assert [m.fraction for m in cfg.materials] == [0.25, 0.75]
    d = derived_defaults(cfg)
    a = 2 * math.pi / 12
    assert d["translational_resistance"] == pytest.approx(DEFAULT_LAMBDA * 2.0 * a / 0.01)
    assert 12 * 400.0 * a * d["dt"] / d["translational_resistance"] == pytest.approx(DEFAULT_KAPPA)


def test_plugin_law_parameters_are_validated_against_its_class() -> None:
    mat = {"law": "linear_hardening", "E": 100.0, "yield_stress": 5.0, "isotropic_modulus": 10.0}
    cfg = parse_config(cfg_with(material=mat))
    assert cfg.materials[0].create().isotropic_modulus == 10.0
    with pytest.raises(ConfigError, match=r"material\.hardening: unknown parameter .*isotropic_modulus"):
        parse_config(cfg_with(material={**mat, "hardening": 1.0}))


def test_law_by_module_path() -> None:
    cfg = parse_config(cfg_with(material__law="hedgehog.laws.prandtl:Prandtl"))
    assert type(cfg.materials[0].create()).__name__ == "Prandtl"


def test_size_distribution_and_explicit_list() -> None:
    cfg = parse_config(cfg_with(particles__radius={"distribution": "uniform", "min": 0.8, "max": 1.2}))
    assert isinstance(cfg.particles.radius, SizeDistribution)
    assert cfg.particles.mean_radius == pytest.approx(1.0)
    listed = cfg_with(particles={"list": [{"center": [1.5, 1.5]}, {"center": [4, 1.5], "radius": 0.8}]},
                      die__height=4.0)
    cfg = parse_config(listed)
    assert cfg.particles.count == 2 and cfg.particles.explicit[1].radius == 0.8


def test_to_dict_is_plain_data_with_resolved_integrator() -> None:
    d = parse_config(BASE).to_dict()
    assert set(d["integrator"]["params"]) >= {"dt", "translational_resistance", "rotational_resistance"}
    assert d["integrator"]["lambda"] == DEFAULT_LAMBDA
    assert d["die"]["stages"][0]["kind"] == "compact"


# Every error path: (changes, key named in the message, fragment of what is allowed).
ERRORS: list[tuple[dict[str, Any], str, str]] = [
    ({"bogus": 1}, "bogus", "unknown key"),
    ({"description": 3}, "description", "must be a string"),
    ({"material": DELETE}, "material", "is required"),
    ({"particles": DELETE}, "particles", "is required"),
    ({"die": DELETE}, "die", "is required"),
    ({"particles": 5}, "particles", "must be a table"),
    ({"particles__count": DELETE}, "particles.count", "is required"),
    ({"particles__count": "4"}, "particles.count", "must be an integer >= 1"),
    ({"particles__count": True}, "particles.count", "must be an integer"),
    ({"particles__count": 2.5}, "particles.count", "must be an integer"),
    ({"particles__count": 0}, "particles.count", ">= 1"),
    ({"particles__spikes": 2}, "particles.spikes", ">= 3"),
    ({"particles__radius": -1.0}, "particles.radius", "> 0"),
    ({"particles__radius": math.inf}, "particles.radius", "must be finite"),
    ({"particles__radius": {"min": 1}}, "particles.radius.distribution", "is required"),
    ({"particles__radius": {"distribution": "weibull"}}, "particles.radius.distribution",
     "one of ['uniform', 'normal', 'lognormal']"),
    ({"particles__radius": {"distribution": "normal", "mean": 1.0}}, "particles.radius.std", "is required"),
    ({"particles__radius": {"distribution": "uniform", "min": 2.0, "max": 1.0}}, "particles.radius.max",
     "must be > min"),
    ({"particles__radius": {"distribution": "lognormal", "median": 1.0, "sigma": 0.1, "shape": 2}},
     "particles.radius.shape", "unknown key"),
    ({"particles__angle_jitter": 1.0}, "particles.angle_jitter", "< 1"),
    ({"particles__length_jitter": -0.1}, "particles.length_jitter", ">= 0"),
    ({"particles__seed": -1}, "particles.seed", ">= 0"),
    ({"particles__packing_fraction": 1.0}, "particles.packing_fraction", "> 0 and < 1"),
    ({"particles__shake_sweeps": -1}, "particles.shake_sweeps", ">= 0"),
    ({"particles__colour": "red"}, "particles.colour", "unknown key"),
    ({"particles__packing_fraction": DELETE}, "particles.packing_fraction", "or die.height"),
    ({"die__height": 5.0}, "particles.packing_fraction", "not both"),
    ({"particles": {"list": []}}, "particles.list", "non-empty array"),
    ({"particles": {"list": [{"center": [1, 1]}], "packing_fraction": 0.3}}, "particles.packing_fraction",
     "cannot be combined"),
    ({"particles": {"list": [{"center": [1, 1]}]}}, "die.height", "is required"),
    ({"particles": {"list": [{"center": [1]}]}, "die__height": 4.0}, "particles.list[0].center",
     "list of 2 numbers"),
    ({"particles": {"list": [{"center": [1, "a"]}]}, "die__height": 4.0}, "particles.list[0].center[1]",
     "must be a number"),
    ({"particles": {"list": [{"center": [1, 4.5]}]}, "die__height": 4.0}, "particles.list[0].center",
     "must lie inside the die (0, 6) x (0, 4) m"),
    ({"particles": {"list": [{"center": [1, 1], "material": 1}]}, "die__height": 4.0},
     "particles.list[0].material", "< 1"),
    ({"particles": {"list": [{"center": [1, 1], "size": 1}]}, "die__height": 4.0},
     "particles.list[0].size", "unknown key"),
    ({"particles": {"list": [{"center": [1, 1]}], "count": 3}, "die__height": 4.0}, "particles.count",
     "has 1 entries"),
    ({"particles": {"list": [{"center": [1, 1]}], "radius": {"distribution": "normal", "mean": 1.0,
                                                            "std": 0.1}}, "die__height": 4.0},
     "particles.radius", "cannot be combined with particles.list"),
    ({"material__law": "no_such_law"}, "material.law", "no spike_law named 'no_such_law'"),
    ({"material__law": 3}, "material.law", "must be a string"),
    ({"material__stiffness": 3.0}, "material.stiffness", "parameters: E (Pa), yield_stress (Pa)"),
    ({"material__E": DELETE}, "material.E", "is required by spike_law 'prandtl'"),
    ({"material__E": -5.0}, "material.E", "must be finite and > 0"),
    ({"material__yield_stress": [1.0, 2.0]}, "material.yield_stress", "must be a number"),
    ({"material__E": True}, "material.E", "must be a number (Pa), got a boolean"),
    ({"material__E": "100"}, "material.E", "must be a number (Pa), got a string"),
    ({"material": {"mixture": [], "law": "prandtl"}}, "material.law", "not both"),
    ({"material": {"mixture": []}}, "material.mixture", "non-empty array"),
    ({"material": {"mixture": [{"law": "prandtl", "E": 1.0, "yield_stress": 0.1}]}},
     "material.mixture[0].fraction", "is required"),
    ({"material": {"mixture": [{"fraction": 1.5, "E": 1.0, "yield_stress": 0.1}]}},
     "material.mixture[0].fraction", "<= 1"),
    ({"material": {"mixture": [{"fraction": 0.5, "E": 1.0, "yield_stress": 0.1}]}}, "material.mixture",
     "must sum to 1"),
    ({"material": {"mixture": [{"fraction": 1.0, "E": 1.0, "yield_stress": 0.1, "nu": 0.3}]}},
     "material.mixture[0].nu", "unknown parameter"),
    ({"die__width": DELETE}, "die.width", "is required"),
    ({"die__width": 0.0}, "die.width", "> 0"),
    ({"die__depth": 1.0}, "die.depth", "unknown key"),
    ({"die__stages": []}, "die.stages", "non-empty array"),
    ({"die__stages": DELETE}, "die.stages", "is required"),
    ({"die__stages": [{"velocity": 1.0}]}, "die.stages[0].kind", "is required"),
    ({"die__stages": [{"kind": "squeeze"}]}, "die.stages[0].kind", "one of ['compact', 'hold', 'unload']"),
    ({"die__stages": [{"kind": "compact", "until_density": 0.6}]}, "die.stages[0].velocity", "is required"),
    ({"die__stages": [{"kind": "compact", "velocity": -1.0, "until_density": 0.6}]},
     "die.stages[0].velocity", "> 0"),
    ({"die__stages": [{"kind": "compact", "velocity": 1.0}]}, "die.stages[0].until_density",
     "needs until_density"),
    ({"die__stages": [{"kind": "compact", "velocity": 1.0, "until_density": 1.2}]},
     "die.stages[0].until_density", "< 1"),
    ({"die__stages": [{"kind": "compact", "velocity": 1.0, "until_force": 0.0}]},
     "die.stages[0].until_force", "> 0"),
    ({"die__stages": [{"kind": "compact", "velocity": 1.0, "until_force": 1.0, "steps": 3}]},
     "die.stages[0].steps", "unknown key"),
    ({"die__stages": [{"kind": "compact", "velocity": 1.0, "until_force": 1.0, "max_steps": 0}]},
     "die.stages[0].max_steps", ">= 1"),
    ({"die__stages": [{"kind": "hold"}]}, "die.stages[0].steps", "exactly one of steps"),
    ({"die__stages": [{"kind": "hold", "steps": 3, "duration": 1.0}]}, "die.stages[0].steps",
     "exactly one of steps"),
    ({"die__stages": [{"kind": "hold", "duration": -1.0}]}, "die.stages[0].duration", "> 0"),
    ({"die__stages": [{"kind": "unload"}]}, "die.stages[0].velocity", "no compact stage comes before"),
    ({"die__stages__1": {"kind": "unload", "force_fraction": 1.0}}, "die.stages[1].force_fraction", "< 1"),
    ({"die__stages__1": {"kind": "unload", "background": "fluid"}}, "die.stages[1].background",
     "one of ['none', 'die']"),
    ({"die__stages__1": {"kind": "unload", "settle_steps": 0}}, "die.stages[1].settle_steps", ">= 1"),
    ({"die__stages__1": {"kind": "compact", "name": "compact", "velocity": 1.0, "until_force": 2.0}},
     "die.stages[1].name", "used twice"),
    ({"integrator__name": "leapfrog"}, "integrator.name", "no integrator named 'leapfrog'"),
    ({"integrator__mass": 1.0}, "integrator.mass", "unknown parameter of integrator 'overdamped_euler'"),
    ({"integrator__dt": -1.0}, "integrator.dt", "must be finite and > 0"),
    ({"integrator__background": "fluid"}, "integrator.background", "'none' or 'die'"),
    ({"integrator__kappa": 2.0}, "integrator.kappa", "> 0 and < 2"),
    ({"integrator__lambda": 0}, "integrator.lambda", "> 0"),
    ({"integrator__background": "die", "die__stages": [{"kind": "hold", "steps": 3}]},
     "integrator.background", "needs a compact stage"),
    ({"broad_phase__name": "octree"}, "broad_phase.name", "no broad_phase named 'octree'"),
    ({"broad_phase": {"name": "nsquared", "cell": 1.0}}, "broad_phase.cell", "unknown parameter"),
    ({"broad_phase": {"name": "cell_list", "skin": -1.0}}, "broad_phase.skin", ">= 0"),
    ({"constraint__name": "glue"}, "constraint.name", "no constraint named 'glue'"),
    ({"constraint": {"name": "none", "strength": 1.0}}, "constraint.strength", "unknown parameter"),
    ({"output__frame_period": 0}, "output.frame_period", ">= 1"),
    ({"output__history_period": 1.5}, "output.history_period", "an integer"),
    ({"output__progress_period": 0}, "output.progress_period", ">= 1"),
    ({"output__dir": 3}, "output.dir", "must be a string"),
    ({"output__formats": "vtk"}, "output.formats", "list of strings"),
    ({"output__formats": ["vtk", "png"]}, "output.formats[1]",
     "one of ['checkpoint', 'figures', 'history', 'vtk']"),
    ({"output__formats": ["figures"]}, "output.formats", "add 'history'"),
    ({"output__colour": 1}, "output.colour", "unknown key"),
]


@pytest.mark.parametrize(("changes", "key", "allowed"), ERRORS,
                         ids=[f"{k}-{i}" for i, (_, k, _a) in enumerate(ERRORS)])
def test_every_error_names_its_key(changes: dict[str, Any], key: str, allowed: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(cfg_with(**changes))
    assert info.value.field == key
    assert str(info.value).startswith(f"{key}: ")
    assert allowed in str(info.value)


def test_load_config_errors_name_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "missing.toml"
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("[particles\ncount = 3\n")
    with pytest.raises(ConfigError, match="is not valid TOML") as info:
        load_config(bad)
    assert info.value.field == str(bad)


def test_load_config_reads_toml(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("""
[particles]
count = 3
packing_fraction = 0.2
[material]
E = 10.0
yield_stress = 1.0
[die]
width = 5.0
[[die.stages]]
kind = "compact"
velocity = 0.1
until_force = 2.0
""")
    cfg = load_config(path)
    assert cfg.source == str(path)
    assert cfg.materials[0].law == "prandtl"
    assert cfg.die.stages[0].until_force == 2.0


def test_shipped_examples_are_valid() -> None:
    root = Path(__file__).resolve().parents[1] / "examples"
    for name in ("paper_poc.toml", "die_1000.toml"):
        cfg = load_config(root / name)
        assert cfg.die.stages[0].kind == "compact"


def test_vtk_compression_key_and_small_n_broad_phase(tmp_path) -> None:
    from hedgehog.config import load_config

    text = (Path(__file__).resolve().parents[1] / "examples" / "paper_poc.toml").read_text()
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text(text.replace("[output]", '[output]\nvtk_compression = "zlib"'))
    cfg = load_config(cfg_file)
    assert cfg.output.vtk_compression == "zlib"
    assert cfg.broad_phase.name == "nsquared"  # 15 particles: the fused all-pairs path
    cfg_file.write_text(text.replace("[output]", '[output]\nvtk_compression = "gzip"'))
    with pytest.raises(ConfigError, match=r"output\.vtk_compression.*'none', 'zlib', 'lzma'"):
        load_config(cfg_file)
