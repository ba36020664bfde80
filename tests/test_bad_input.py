"""Bad input never crashes: a corpus of bad configs (``tests/bad_configs/``, the expected message on
each file's first line), bad API calls, and a hypothesis fuzz over configs that must either run a
few steps or raise :class:`~hedgehog.errors.HedgehogError`, never an exception from deep inside numpy."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hedgehog import Particle, SimulationBuilder
from hedgehog.cli import main
from hedgehog.config import TOP_LEVEL, load_config, parse_config
from hedgehog.errors import CheckpointError, ConfigError, HedgehogError, PluginError, ValidationError
from hedgehog.guards import Guard
from hedgehog.laws.prandtl import Prandtl
from hedgehog.runner import build_simulation, resume
from hedgehog.stages import StageController
from hedgehog.walls import Die
from tests.configs import die_config

CORPUS = Path(__file__).parent / "bad_configs"
CASES = sorted(CORPUS.glob("*.toml"))


def expected(path: Path) -> str:
    """The expected message part: ``<name>.expect`` beside the file, else its first line ``# expect: ...``."""
    sidecar = path.with_suffix(".expect")
    if sidecar.exists():
        return sidecar.read_text().strip()
    first = path.read_bytes().split(b"\n", 1)[0].decode("latin-1")
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: <message part>'"
    return first[len("# expect: "):].strip()


def assert_one_line(err: str, want: str = "") -> list[str]:
    """stderr of a refused command: one error line (containing ``want``), at most one suggestion line."""
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 2, lines
    assert lines[0].startswith("hedgehog: error: ") and want in lines[0], lines
    assert len(lines) == 1 or lines[1].startswith("hedgehog: suggestion: "), lines
    assert "Traceback" not in err
    return lines


def test_corpus_covers_the_issue() -> None:
    names = {p.stem for p in CASES}
    for part in ("missing", "wrong_type", "nan", "inf", "negative", "zero", "spikes", "overlapping",
                 "die_smaller", "unknown_law", "law_parameter", "huge_int", "derived", "encoding", "string_",
                 "lognormal", "count_one"):
        assert any(part in n for n in names), part
    assert len(CASES) >= 110


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_bad_config_gives_a_clear_error(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`hedgehog check` exits 1 with one line naming the key; the Python API raises a ConfigError."""
    want = expected(path)
    with pytest.raises(ConfigError) as exc:
        build_simulation(load_config(path))
    assert want in str(exc.value)
    field = exc.value.field
    assert str(exc.value).startswith(f"{field}: ")
    assert field in (str(path), "colour") or field.split("[")[0].split(".")[0] in TOP_LEVEL, field
    assert main(["check", str(path)]) == 1
    assert_one_line(capsys.readouterr().err, want)


# -- bad API calls -------------------------------------------------------------------------------------
LAW = Prandtl(E=100.0, yield_stress=5.0)


def builder(*particles: Particle) -> SimulationBuilder:
    return (SimulationBuilder().add_particles(particles)
            .integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0))


def star(**changes: Any) -> Particle:
    import attrs

    return attrs.evolve(Particle.regular(6, 1.0, (0.0, 0.0), LAW), **changes)


@pytest.mark.parametrize(("make", "error", "message"), [
    (lambda: SimulationBuilder().build(), ValidationError, "particles: at least one particle"),
    (lambda: SimulationBuilder().add_particle(star()).build(), ValidationError, "integrator: no integrator"),
    (lambda: builder(star(angles=[0.0, 0.1, 0.2], ref_lengths=[1.0] * 3, cross_sections=[1.0] * 3)).build(),
     ValidationError, "particle[0].spike[2].angles: gap to the next spike is"),
    (lambda: builder(star(angles=[0.0, 1.0, 2.0, 2.5], ref_lengths=[1.0] * 4, cross_sections=[1.0] * 4))
     .build(), ValidationError, "not star-shaped"),
    (lambda: builder(star(angles=[0.0, 2.0], ref_lengths=[1.0] * 2, cross_sections=[1.0] * 2)).build(),
     ValidationError, "particle[0].angles: needs at least 3 spikes, got 2"),
    (lambda: builder(star(angles=[], ref_lengths=[], cross_sections=[])).build(),
     ValidationError, "needs at least 3 spikes, got 0"),
    (lambda: builder(star(center=[np.nan, 0.0])).build(), ValidationError, "particle[0].center"),
    (lambda: builder(star(ref_lengths=[1.0, 1.0, -1.0, 1.0, 1.0, 1.0])).build(), ValidationError,
     "particle[0].spike[2].ref_lengths: must be finite and > 0"),
    (lambda: builder(star(cross_sections=[1.0] * 5)).build(), ValidationError,
     "particle[0].cross_sections: has 5 values for 6 spikes"),
    (lambda: builder(star(), star(center=[0.3, 0.0])).build(), ValidationError, "overlaps particle[1]"),
    (lambda: builder(star(), star()).build(), ValidationError,
     "particle[0].center: coincides with particle[1]"),
    (lambda: builder(star(center=[0.5, 0.5])).add_die(Die(1.0, 1.0)).build(), ValidationError,
     "overlaps wall"),
    (lambda: Prandtl(E=-1.0, yield_stress=5.0).validate("material"), ValidationError, "E"),
    (lambda: Prandtl(E=100.0, yield_stress=np.inf).validate("material"), ValidationError, "yield_stress"),
    (lambda: Die(-1.0, 1.0).walls(), ValidationError, "die.width"),
    (lambda: Die(1.0, np.nan).walls(), ValidationError, "die.height"),
    (lambda: SimulationBuilder().spike_law("no_such_law"), PluginError, "no_such_law"),
    (lambda: builder(star()).broad_phase("octree").build(), PluginError, "octree"),
    (lambda: builder(star()).narrow_phase("gpu"), ValidationError, "narrow_phase"),
    (lambda: StageController([]), ValidationError, "die.stages"),
    (lambda: Guard(0.0), ValidationError, "guards.max_indentation"),
    (lambda: parse_config({"particles": 3}), ConfigError, "material: is required"),
    (lambda: parse_config("particles"), ConfigError, "config: must be a table"),
    (lambda: parse_config({"particles": 3, "material": {"E": 1.0, "yield_stress": 1.0}}), ConfigError,
     "particles: must be a table"),
])
def test_bad_api_call_gives_a_clear_error(make: Any, error: type, message: str) -> None:
    with pytest.raises(error) as exc:
        make()
    assert message in str(exc.value)


def test_bad_run_calls(tmp_path: Path) -> None:
    from hedgehog.runner import run

    cfg = parse_config(BASE)
    for bad in (-1, 2.5, True, "10"):
        with pytest.raises(ValidationError, match="max_steps"):
            run(cfg, tmp_path, progress=False, max_steps=bad)
    assert main(["run", "nowhere.toml", "--steps", "-3"]) == 1


def test_bad_resume_calls(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="DIR"):
        resume(tmp_path / "nowhere")
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        resume(tmp_path)
    with pytest.raises(ValidationError, match="steps"):
        resume(tmp_path, steps=-1)
    assert main(["resume", str(tmp_path)]) == 1


# -- fuzzing -------------------------------------------------------------------------------------------
VALID = die_config(count=3, spikes=8, seed=1, until_density=0.4, hold_steps=None,
                   integrator="kappa = 0.5", output="history_period = 2")
BASE = tomllib.loads(VALID)
LISTED = copy.deepcopy(BASE)
LISTED["particles"] = {"spikes": 8, "radius": 0.8, "list": [{"center": [1.2, 1.2]}, {"center": [3.5, 1.5],
                                                                                   "radius": 1.0}]}
LISTED["die"]["height"] = 4.0
LISTED["material"] = {"mixture": [{"fraction": 0.5, "law": "prandtl", "E": 100.0, "yield_stress": 5.0},
                                  {"fraction": 0.5, "law": "prandtl", "E": 50.0, "yield_stress": 2.0}]}
LISTED["die"]["stages"].insert(1, {"kind": "hold", "steps": 2})
BASES = (BASE, LISTED)


def _paths(d: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into the nested tables and arrays of ``d``."""
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append((*prefix, k))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.append((*prefix, i))
            out.extend(_paths(v, (*prefix, i)))
    return out


NAMES = ["count", "spikes", "radius", "E", "yield_stress", "width", "height", "velocity", "dt", "kind",
         "law", "name", "list", "center", "stages", "mixture", "fraction", "until_force", "background",
         "bulk_modulus", "translational_resistance", "steps", "duration", "bogus"]
VALUES = st.one_of(
    st.sampled_from([0, -1, 1, 2, 3, 7, 10**9, -10**9, 0.0, -0.0, 1e-300, 1e300, -1e300, math.nan, math.inf,
                     -math.inf, 0.5, 1.0, 1.5, 2.0, 100.0, True, False, "", "prandtl", "compact", "die",
                     "none", "cell_list", "viscoplastic", "x" * 3, [], [1.0, 2.0], [math.nan, 1.0],
                     [[1.0]], {}, {"a": 1}, {"distribution": "uniform", "min": 0.5, "max": 1.5},
                     [{"center": [1.0, 1.0]}], [{"kind": "hold", "steps": 1}]]),
    st.integers(-5, 40), st.floats(-1e3, 1e3, allow_nan=False), st.text(max_size=4),
)


FACTORS = [0.0, -1.0, 1e-300, 1e300, math.nan, math.inf, -math.inf, 1e-9, 0.5, 0.999, 2.0, 10.0, 1e9]


@st.composite
def mutated(draw: st.DrawFn) -> dict:
    """A valid config with 1-3 random changes: a value replaced, scaled, a key removed or added."""
    data = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(data) or [("particles",)]
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        op = draw(st.sampled_from(["set", "set", "scale", "scale", "delete", "add"]))
        last = path[-1]
        value = parent[last]
        if op == "delete" and isinstance(parent, dict):
            del parent[last]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(NAMES))] = copy.deepcopy(draw(VALUES))
        elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
            scaled = value * draw(st.sampled_from(FACTORS))
            parent[last] = int(scaled) if isinstance(value, int) and math.isfinite(scaled) else scaled
        else:
            parent[last] = copy.deepcopy(draw(VALUES))
    return data


def _bounded(data: Any) -> bool:
    """Skip inputs that are valid but merely large (a million particles is not a bug, just slow)."""
    try:
        p = data["particles"]
        return not ((isinstance(p.get("count"), int) and p["count"] > 50)
                    or (isinstance(p.get("spikes"), int) and p["spikes"] > 200)
                    or (isinstance(p.get("shake_sweeps"), int) and p["shake_sweeps"] > 100))
    except (TypeError, KeyError, AttributeError):
        return True


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_fuzzed_configs_run_or_raise_hedgehog_errors(data: dict) -> None:
    if not _bounded(data):
        return
    try:
        cfg = parse_config(data)
        sim = build_simulation(cfg)
        controller = StageController(cfg.die.stages)
        controller.start(sim)
        sim.run(3, [Guard(cfg.guards.max_indentation), controller])
    except HedgehogError:
        return
    assert sim.timestep >= 1 or controller.finished


# -- bad command lines ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("argv", "want"), [
    (["run"], "the following arguments are required: CONFIG"),
    (["bogus"], "invalid choice: 'bogus'"),
    (["run", "x.toml", "--steps", "abc"], "argument --steps: must be an integer >= 0, got 'abc'"),
    (["run", "x.toml", "--steps", "-3"], "argument --steps: must be an integer >= 0, got -3"),
    (["run", "x.toml", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["resume"], "the following arguments are required: DIR"),
    (["resume", "/nonexistent/folder"], "DIR: /nonexistent/folder is not a directory"),
    (["resume", "/", "--steps", "1e3"], "argument --steps"),
    (["check", "/nonexistent.toml"], "/nonexistent.toml: cannot be read"),
    (["check", "/"], "/: is a directory, not a TOML config file"),
    (["plot", "/nonexistent"], "DIR: /nonexistent is not a directory"),
    (["run", "/dev/null"], "material: is required"),
])
def test_bad_command_line_is_one_line(argv: list[str], want: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 1
    assert_one_line(capsys.readouterr().err, want)


def test_no_command_prints_the_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 1
    assert "usage: hedgehog" in capsys.readouterr().err
