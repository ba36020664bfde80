"""The Python API refuses bad arguments with a HedgehogError naming the argument (issue 17).

Every case of the issue and more: numbers given as strings, booleans or None, shapes that do
not fit, objects of the wrong type where a particle, a law, a die or a callback is meant, and
out-of-range counts and periods. Each must raise a :class:`~hedgehog.errors.HedgehogError`
(a ``ValueError`` too where it is a :class:`~hedgehog.errors.ValidationError`), never an
exception from deep inside numpy or attrs, and the message must name what was wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hedgehog as hh
from hedgehog.config import load_config, parse_config
from hedgehog.errors import HedgehogError, ValidationError
from hedgehog.guards import Guard
from hedgehog.integrators.quasistatic import QuasiStatic
from hedgehog.runner import resume, run
from tests.configs import die_config

LAW = hh.Prandtl(E=100.0, yield_stress=5.0)


def star(**kw: Any) -> hh.Particle:
    return hh.Particle.regular(6, 1.0, kw.pop("center", (0.0, 0.0)), LAW, **kw)


def builder() -> hh.SimulationBuilder:
    return hh.SimulationBuilder().add_particle(star())


def built() -> hh.Simulation:
    return (
        builder()
        .integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0)
        .build()
    )


def _cfg() -> Any:
    import tomllib

    return parse_config(tomllib.loads(die_config()))


class _BadPeriod:
    period = "1"

    def __call__(self, sim: Any) -> None: ...


CASES: list[tuple[str, Callable[[], Any], str]] = [
    # particles
    ("regular_zero_spikes", lambda: hh.Particle.regular(0, 1.0, (0, 0), LAW), "n: must be an integer >= 3"),
    ("regular_two_spikes", lambda: hh.Particle.regular(2, 1.0, (0, 0), LAW), "n: must be an integer >= 3"),
    ("regular_float_spikes", lambda: hh.Particle.regular(6.5, 1.0, (0, 0), LAW), "n: must be an integer"),
    ("regular_bool_spikes", lambda: hh.Particle.regular(True, 1.0, (0, 0), LAW), "n: must be an integer"),
    ("regular_string_spikes", lambda: hh.Particle.regular("6", 1.0, (0, 0), LAW), "n: must be an integer"),
    (
        "regular_negative_radius",
        lambda: hh.Particle.regular(6, -1.0, (0, 0), LAW),
        "radius: must be a finite",
    ),
    ("regular_nan_radius", lambda: hh.Particle.regular(6, np.nan, (0, 0), LAW), "radius: must be a finite"),
    ("regular_string_radius", lambda: hh.Particle.regular(6, "1", (0, 0), LAW), "radius: must be a number"),
    ("regular_string_center", lambda: hh.Particle.regular(6, 1.0, ("a", "b"), LAW), "particle.center"),
    ("regular_none_center", lambda: hh.Particle.regular(6, 1.0, None, LAW), "particle.center"),
    (
        "regular_law_name",
        lambda: hh.Particle.regular(6, 1.0, (0, 0), "prandtl"),
        "particle.law: must be a SpikeLaw",
    ),
    ("regular_law_class", lambda: hh.Particle.regular(6, 1.0, (0, 0), hh.Prandtl), "particle.law"),
    (
        "regular_string_rotation",
        lambda: hh.Particle.regular(6, 1.0, (0, 0), LAW, rotation="0"),
        "particle.rotation",
    ),
    (
        "regular_zero_cross_section",
        lambda: hh.Particle.regular(6, 1.0, (0, 0), LAW, cross_section=0.0),
        "cross_section",
    ),
    (
        "particle_string_angles",
        lambda: hh.Particle(
            center=(0, 0), angles="abc", ref_lengths=[1] * 3, cross_sections=[1] * 3, law=LAW
        ),
        "particle.angles",
    ),
    (
        "particle_bool_lengths",
        lambda: hh.Particle(
            center=(0, 0), angles=[0, 2, 4], ref_lengths=True, cross_sections=[1] * 3, law=LAW
        ),
        "particle.ref_lengths",
    ),
    (
        "particle_huge_int",
        lambda: hh.Particle(
            center=(10**400, 0), angles=[0, 2, 4], ref_lengths=[1] * 3, cross_sections=[1] * 3, law=LAW
        ),
        "particle.center",
    ),
    ("random_star_negative_seed", lambda: hh.Particle.random_star(6, 1.0, (0, 0), LAW, seed=-1), "seed"),
    ("random_star_float_seed", lambda: hh.Particle.random_star(6, 1.0, (0, 0), LAW, seed=1.5), "seed"),
    ("random_star_string_seed", lambda: hh.Particle.random_star(6, 1.0, (0, 0), LAW, seed="1"), "seed"),
    (
        "random_star_string_jitter",
        lambda: hh.Particle.random_star(6, 1.0, (0, 0), LAW, angle_jitter="0.1"),
        "angle_jitter: must be a number",
    ),
    (
        "random_star_jitter_one",
        lambda: hh.Particle.random_star(6, 1.0, (0, 0), LAW, length_jitter=1.0),
        "length_jitter: must be in [0, 1)",
    ),
    ("random_star_string_spikes", lambda: hh.Particle.random_star("6", 1.0, (0, 0), LAW), "n_spikes"),
    ("random_star_zero_radius", lambda: hh.Particle.random_star(6, 0.0, (0, 0), LAW), "radius"),
    # laws
    ("law_string_modulus", lambda: hh.Prandtl(E="100", yield_stress=5.0), "Prandtl.E: must be a number"),
    ("law_bool_modulus", lambda: hh.Prandtl(E=True, yield_stress=5.0), "Prandtl.E: must be a number"),
    ("law_none_yield", lambda: hh.Prandtl(E=100.0, yield_stress=None), "Prandtl.yield_stress"),
    ("law_string_array", lambda: hh.Prandtl(E=["1", "2"], yield_stress=5.0), "Prandtl.E"),
    ("law_huge_int", lambda: hh.Prandtl(E=10**400, yield_stress=5.0), "Prandtl.E"),
    ("law_dict", lambda: hh.Prandtl(E={"a": 1}, yield_stress=5.0), "Prandtl.E"),
    # walls and dies
    ("die_strings", lambda: hh.Die("5", "5"), "die.width: must be a number"),
    ("die_string_velocity", lambda: hh.Die(5.0, 5.0, punch_velocity="1"), "die.punch_velocity"),
    ("die_string_origin", lambda: hh.Die(5.0, 5.0, origin=("a", 0)), "die.origin"),
    ("die_negative_overhang", lambda: hh.Die(5.0, 5.0, overhang=-1.0).walls(), "die.overhang"),
    ("die_zero_height", lambda: hh.Die(5.0, 0.0).walls(), "die.height"),
    ("wall_string_point", lambda: hh.Wall("ab", (1.0, 1.0)), "wall.p0"),
    ("wall_three_numbers", lambda: hh.Wall((0.0, 0.0), (1.0, 2.0, 3.0)), "wall.p1: must be 2 numbers"),
    ("wall_name_number", lambda: hh.Wall((0.0, 0.0), (1.0, 1.0), name=3), "wall.name"),
    # builder
    ("add_die_string", lambda: hh.SimulationBuilder().add_die("die"), "die: must be a hedgehog.Die"),
    (
        "add_particles_none",
        lambda: hh.SimulationBuilder().add_particles(None),
        "particles: must be an iterable",
    ),
    (
        "add_particles_number",
        lambda: hh.SimulationBuilder().add_particles(42),
        "particles: must be an iterable",
    ),
    ("add_particles_strings", lambda: hh.SimulationBuilder().add_particles(["p"]), "particle[0]: must be"),
    ("add_particle_dict", lambda: hh.SimulationBuilder().add_particle({}), "particle[0]: must be"),
    ("add_wall_tuple", lambda: hh.SimulationBuilder().add_wall((0, 0)), "wall[0]: must be a hedgehog.Wall"),
    (
        "external_force_three",
        lambda: builder().external_force([1.0, 2.0, 3.0]),
        "external_force: must have shape",
    ),
    ("external_force_strings", lambda: builder().external_force(["a", "b"]), "external_force"),
    (
        "external_force_rows",
        lambda: (
            builder()
            .external_force(np.zeros((3, 2)))
            .integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0)
            .build()
        ),
        "external_force: has 3 rows for 1 particles",
    ),
    ("allow_overlaps_string", lambda: builder().allow_overlaps("yes"), "allow_overlaps"),
    ("sector_pruning_int", lambda: builder().sector_pruning(1), "sector_pruning"),
    ("integrator_number", lambda: builder().integrator(42), "integrator: must be a Integrator instance"),
    (
        "integrator_string_dt",
        lambda: builder().integrator(
            "overdamped_euler", dt="0.1", translational_resistance=1.0, rotational_resistance=1.0
        ),
        "integrator.dt: must be a number",
    ),
    (
        "direct_integrator_string_dt",
        lambda: hh.OverdampedEuler(dt="0.1", translational_resistance=1.0, rotational_resistance=1.0),
        "integrator.dt: must be a number",
    ),
    ("direct_quasi_static_string_tolerance", lambda: QuasiStatic(dt=1.0, tolerance="1e-6"),
     "integrator.tolerance: must be a number"),
    ("guard_string_indentation", lambda: Guard(max_indentation="0.1"),
     "guards.max_indentation: must be a number"),
    (
        "integrator_none_resistance",
        lambda: builder().integrator(
            "overdamped_euler", dt=0.1, translational_resistance=None, rotational_resistance=1.0
        ),
        "integrator.translational_resistance",
    ),
    ("integrator_unknown", lambda: builder().integrator("leapfrog"), "leapfrog"),
    ("broad_phase_none", lambda: builder().broad_phase(None), "broad_phase: must be"),
    ("broad_phase_string_block", lambda: builder().broad_phase("nsquared", block="8"), "broad_phase.block"),
    ("constraint_number", lambda: builder().constraint(3.0), "constraint: must be"),
    (
        "spike_law_string_modulus",
        lambda: builder().spike_law("prandtl", E="1", yield_stress=1.0),
        "spike_law.E",
    ),
    ("spike_law_number", lambda: builder().spike_law(7), "spike_law: must be"),
    # run and callbacks
    ("run_negative", lambda: built().run(-5), "n_steps: must be an integer >= 0"),
    ("run_string", lambda: built().run("10"), "n_steps: must be an integer"),
    ("run_float", lambda: built().run(2.5), "n_steps: must be an integer"),
    ("run_bool", lambda: built().run(True), "n_steps: must be an integer"),
    ("run_callback_number", lambda: built().run(1, [42]), "callbacks[0]: must be callable"),
    ("run_callbacks_number", lambda: built().run(1, 42), "callbacks: must be an iterable"),
    ("run_callback_string", lambda: built().run(1, ["print"]), "callbacks[0]: must be callable"),
    ("run_callback_bad_period", lambda: built().run(1, [_BadPeriod()]), "callbacks[0].period"),
    ("every_zero", lambda: hh.Every(0, print), "Every.period: must be an integer >= 1"),
    ("every_string", lambda: hh.Every("2", print), "Every.period"),
    ("every_not_callable", lambda: hh.Every(2, 42), "Every.fn: must be callable"),
    # configs and runs
    ("load_config_none", lambda: load_config(None), "path: must be the path of a TOML file"),
    ("load_config_number", lambda: load_config(3), "path: must be the path"),
    ("load_config_bytes", lambda: load_config(b"x.toml"), "path: must be the path"),
    ("load_config_missing", lambda: load_config("/nonexistent/x.toml"), "cannot be read"),
    ("load_config_directory", lambda: load_config("/"), "is a directory"),
    ("parse_config_list", lambda: parse_config([]), "config: must be a table"),
    ("parse_config_none", lambda: parse_config(None), "config: must be a table"),
    ("run_not_a_config", lambda: run("cfg.toml", "/tmp/nowhere", progress=False), "cfg: must be a hedgehog"),
    (
        "run_overwrite_string",
        lambda: run(_cfg(), "/tmp/nowhere", overwrite="yes", progress=False),
        "overwrite",
    ),
    ("run_force_int", lambda: run(_cfg(), "/tmp/nowhere", force=1, progress=False), "force"),
    ("run_out_number", lambda: run(_cfg(), 3, progress=False), "out_dir: must be a folder path"),
    ("resume_none", lambda: resume(None), "DIR: must be a run folder path"),
    ("resume_previous_string", lambda: resume("/", previous="yes"), "previous"),
]


def test_the_corpus_covers_the_issue() -> None:
    names = {c[0] for c in CASES}
    for case in (
        "regular_zero_spikes",
        "regular_string_center",
        "regular_law_name",
        "add_die_string",
        "random_star_negative_seed",
        "add_particles_none",
        "external_force_three",
        "run_callback_number",
        "every_zero",
        "load_config_none",
        "run_negative",
        "run_string",
        "law_string_modulus",
        "die_strings",
        "integrator_string_dt",
    ):
        assert case in names
    assert len(CASES) >= 80


@pytest.mark.parametrize(("name", "make", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_argument_raises_a_hedgehog_error(
    name: str, make: Callable[[], Any], message: str, tmp_path: Path
) -> None:
    with pytest.raises(HedgehogError) as info:
        make()
    assert message in str(info.value), str(info.value)
    if isinstance(info.value, ValidationError):
        assert isinstance(info.value, ValueError)
        assert str(info.value).startswith(f"{info.value.field}: ")
