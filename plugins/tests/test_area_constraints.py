"""Area constraints (issue 6): exact projection, carried deficit, pressure, balance laws, squeeze tests."""

from __future__ import annotations

import numpy as np
import pytest
from hedgehog_plugins.constraints import PlasticAreaConstraint, PressureAreaConstraint
from hedgehog_plugins.constraints.area import restore_area
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog import registry
from hedgehog.errors import ValidationError
from hedgehog.testing.constraints import check_constraint

E, SIGMA_Y = 1e9, 1e7


def topology(particles: list[hh.Particle]) -> tuple[hh.Topology, np.ndarray]:
    """The topology and the stress-free lengths (m) of ``particles``, without a simulation."""
    counts = np.array([p.n_spikes for p in particles])
    first = np.concatenate([[0], np.cumsum(counts)])
    ref = np.concatenate([p.ref_lengths for p in particles])
    topo = hh.Topology.of(first, np.concatenate([p.angles for p in particles]), ref,
                          np.concatenate([p.cross_sections for p in particles]))
    return topo, ref


def law() -> hh.Prandtl:
    return hh.Prandtl(E=E, yield_stress=SIGMA_Y)


# -- the projection itself ---------------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4), st.floats(0.0, 0.9), st.floats(0.0, 0.6),
       st.floats(0.05, 0.6), st.floats(0.1, 1.0))
def test_projection_restores_exactly_and_minimally(seed: int, n_particles: int, angle_jitter: float,
                                                   length_jitter: float, squeeze: float,
                                                   free_fraction: float) -> None:
    rng = np.random.default_rng(seed)
    ps = [hh.Particle.random_star(int(rng.integers(3, 25)), 1.0, (0.0, 0.0), law(), seed=rng,
                                  angle_jitter=angle_jitter, length_jitter=length_jitter)
          for _ in range(n_particles)]
    topo, l0 = topology(ps)
    target = topo.polygon_areas(l0)
    movable = rng.random(len(l0)) < free_fraction
    # indent the fixed spikes, and shorten some movable ones as well: a deficit to restore
    length = l0 * np.where(rng.random(len(l0)) < 0.5, 1.0 - squeeze * rng.random(len(l0)), 1.0)
    deficit = target - topo.polygon_areas(length)
    new, left = restore_area(topo, length, movable, deficit)
    has_free = np.bincount(topo.owner, weights=movable, minlength=topo.n_particles) > 0
    got = topo.polygon_areas(new)
    fixed = has_free & (deficit > 0)
    assert np.allclose(got[fixed], target[fixed], rtol=1e-12, atol=0.0)
    # never more than needed: restored to rounding, not beyond
    assert np.all(got[fixed] <= target[fixed] * (1.0 + 1e-12))
    assert np.array_equal(new[~movable], length[~movable])
    assert np.all((new >= length)[(deficit > 0)[topo.owner]])
    # along the gradient: the change of every particle is one multiple of dA/dl
    grad = topo.area_gradient(length)
    step = (new - length) / np.where(movable, grad, 1.0)
    for p in np.flatnonzero(fixed):
        sel = movable & (topo.owner == p)
        assert np.allclose(step[sel], step[sel][0], rtol=1e-9)
    assert np.array_equal(left[fixed], np.zeros(fixed.sum()))
    carried = ~has_free & (deficit > 0)
    assert np.array_equal(left[carried], deficit[carried])
    untouched = deficit == 0
    assert np.array_equal(new[untouched[topo.owner]], length[untouched[topo.owner]])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.9), st.floats(1e-6, 0.05), st.floats(0.1, 1.0))
def test_projection_removes_a_surplus_exactly(seed: int, angle_jitter: float, excess: float,
                                              free_fraction: float) -> None:
    rng = np.random.default_rng(seed)
    ps = [hh.Particle.random_star(int(rng.integers(3, 25)), 1.0, (0.0, 0.0), law(), seed=rng,
                                  angle_jitter=angle_jitter, length_jitter=0.4) for _ in range(3)]
    topo, l0 = topology(ps)
    target = topo.polygon_areas(l0)
    movable = rng.random(len(l0)) < free_fraction
    length = l0 * (1.0 + excess * rng.random(len(l0)))
    deficit = target - topo.polygon_areas(length)
    new, left = restore_area(topo, length, movable, deficit)
    has_free = np.bincount(topo.owner, weights=movable, minlength=topo.n_particles) > 0
    assert np.allclose(topo.polygon_areas(new)[has_free], target[has_free], rtol=1e-12, atol=0.0)
    assert np.all(new <= length) and np.all(new > 0)
    assert np.array_equal(new[~movable], length[~movable])
    assert np.array_equal(left[~has_free], deficit[~has_free])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.05), st.floats(0.05, 0.5))
def test_bounded_projection_respects_bounds_and_carries_the_rest(seed: int, room: float,
                                                                  squeeze: float) -> None:
    rng = np.random.default_rng(seed)
    ps = [hh.Particle.random_star(int(rng.integers(3, 20)), 1.0, (0.0, 0.0), law(), seed=rng,
                                  angle_jitter=0.8, length_jitter=0.5) for _ in range(3)]
    topo, l0 = topology(ps)
    target = topo.polygon_areas(l0)
    movable = rng.random(len(l0)) < 0.4
    length = np.where(movable, l0, l0 * (1.0 - squeeze))
    upper = length * (1.0 + room * rng.random(len(l0)))
    deficit = target - topo.polygon_areas(length)
    new, left = restore_area(topo, length, movable, deficit, upper)
    assert np.all(new[movable] <= upper[movable])
    assert np.all(new >= length)
    got = topo.polygon_areas(new)
    assert np.allclose(got + left, np.maximum(target, topo.polygon_areas(length)), rtol=1e-12)
    short = left > 0
    at_bound = np.isclose(new, upper, rtol=1e-14, atol=0.0) | ~movable
    for p in np.flatnonzero(short):
        assert np.all(at_bound[topo.owner == p])


# -- the conformance kit -----------------------------------------------------------------------

@pytest.mark.parametrize("factory", [
    lambda: PlasticAreaConstraint(),
    lambda: PlasticAreaConstraint(measure="current", max_growth=float("inf")),
    lambda: PressureAreaConstraint(bulk_modulus=50.0),
    lambda: PressureAreaConstraint(bulk_modulus=50.0, relaxation=0.0),
], ids=["plastic", "plastic-current", "pressure", "pressure-only"])
def test_conformance_kit(factory) -> None:
    check_constraint(factory, max_examples=4)


def test_registered_by_name() -> None:
    assert registry.load_class("constraint", "area_plastic") is PlasticAreaConstraint
    assert registry.load_class("constraint", "area_pressure") is PressureAreaConstraint


@pytest.mark.parametrize("cls, params, field", [
    (PlasticAreaConstraint, {"measure": "volume"}, "constraint.measure"),
    (PlasticAreaConstraint, {"tolerance": -1.0}, "constraint.tolerance"),
    (PlasticAreaConstraint, {"max_growth": -0.1}, "constraint.max_growth"),
    (PressureAreaConstraint, {"bulk_modulus": 0.0}, "constraint.bulk_modulus"),
    (PressureAreaConstraint, {"bulk_modulus": 1.0, "relaxation": 1.5}, "constraint.relaxation"),
])
def test_bad_parameters_name_the_field(cls, params, field) -> None:
    with pytest.raises(ValidationError, match=field):
        cls(**params)


# -- simulations -------------------------------------------------------------------------------

def integrator(n: int, radius: float = 1.0, dt: float = 1e-3, kappa: float = 0.5) -> tuple[str, dict]:
    r_t = n * E * (2 * np.pi * radius / n) * dt / (kappa * radius)
    return "overdamped_euler", {"dt": dt, "translational_resistance": r_t, "rotational_resistance": r_t}


def test_particle_without_deficit_is_left_exactly_unchanged() -> None:
    p = hh.Particle.random_star(17, 1.0, (0.0, 0.0), law(), seed=3, angle_jitter=0.9, length_jitter=0.6)
    sims = []
    for name, params in [("none", {}), ("area_plastic", {}), ("area_pressure", {"bulk_modulus": 1e8})]:
        iname, ip = integrator(17)
        b = hh.SimulationBuilder().add_particle(p).constraint(name, **params).integrator(iname, **ip)
        b.add_wall(hh.Wall((-5.0, -3.0), (5.0, -3.0), name="bottom"))
        sim = b.build()
        for _ in range(5):
            sim.step()
        sims.append(sim)
    ref = sims[0].state
    for sim in sims[1:]:
        s = sim.state
        for attr in ("length", "plastic_strain", "center", "rotation", "force"):
            assert np.array_equal(getattr(s, attr), getattr(ref, attr)), attr
        assert np.array_equal(sim.constraint.deficit, np.zeros(1))


def squeeze(constraint: str, params: dict, n: int = 32, steps: int = 2000,
            particle: hh.Particle | None = None) -> dict[str, np.ndarray]:
    """A particle of radius 1 m flattened between two walls; history of area, width and wall forces."""
    cross = 2 * np.pi / n
    name, ip = integrator(n)
    v = SIGMA_Y * cross / ip["translational_resistance"]   # Lambda = 1
    p = particle if particle is not None else hh.Particle.regular(n, 1.0, (0.0, 0.0), law())
    b = hh.SimulationBuilder().add_particle(p).integrator(name, **ip).constraint(constraint, **params)
    b.allow_overlaps()
    b.add_wall(hh.Wall((-5.0, -1.0), (5.0, -1.0), name="bottom"))
    b.add_wall(hh.Wall((5.0, 1.0), (-5.0, 1.0), velocity=(0.0, -v), name="top"))
    sim = b.build()
    out: dict[str, list] = {k: [] for k in ("area", "free_area", "width", "force", "has_free", "deficit")}
    for _ in range(steps):
        data = sim.step()
        tips = sim.state.tips
        out["area"].append(sim.area[0] / sim.initial_area[0])
        out["free_area"].append(sim.free_area[0] / sim.initial_area[0])
        out["width"].append(np.ptp(tips[:, 0]))
        out["force"].append(0.5 * (sim.wall_force[1, 1] - sim.wall_force[0, 1]))
        out["has_free"].append(bool((~data.active).any()))
        out["deficit"].append(float(getattr(sim.constraint, "deficit", np.zeros(1))[0]))
    return {k: np.array(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def squeezed_runs() -> dict[str, dict[str, np.ndarray]]:
    return {"none": squeeze("none", {}), "plastic": squeeze("area_plastic", {}),
            "pressure": squeeze("area_pressure", {"bulk_modulus": 1e8})}


def test_squeezed_particle_widens_and_keeps_its_area(squeezed_runs) -> None:
    none, plastic, pressure = squeezed_runs["none"], squeezed_runs["plastic"], squeezed_runs["pressure"]
    assert plastic["has_free"].all()
    assert none["free_area"][-1] < 0.95          # the paper's model loses area
    assert np.allclose(plastic["free_area"], 1.0, rtol=1e-12, atol=0.0)
    assert np.allclose(pressure["area"], 1.0, rtol=1e-12, atol=0.0)
    assert np.allclose(none["width"], 2.0)
    for run in (plastic, pressure):
        assert run["width"][-1] > 2.1
        assert np.all(np.diff(run["width"]) >= -1e-12)   # widens monotonically as it flattens


def test_squeezed_particle_pushes_harder_with_the_constraint(squeezed_runs) -> None:
    late = slice(-500, None)
    base = squeezed_runs["none"]["force"][late].mean()
    for name in ("plastic", "pressure"):
        assert squeezed_runs[name]["force"][late].mean() > 1.05 * base, name


def test_non_convex_particle_keeps_its_area() -> None:
    p = hh.Particle.random_star(28, 1.0, (0.0, 0.0), law(), seed=11, angle_jitter=0.95, length_jitter=0.6)
    tips = p.ref_lengths[:, None] * np.stack([np.cos(p.angles), np.sin(p.angles)], axis=1)
    e = np.roll(tips, -1, axis=0) - tips
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    assert np.any(turn < 0)                       # a reflex vertex: the particle is not convex
    out = squeeze("area_plastic", {"max_growth": float("inf")}, n=28, steps=800, particle=p)
    assert out["has_free"].all()
    assert np.allclose(out["free_area"], 1.0, rtol=1e-12, atol=0.0)
    assert np.array_equal(out["deficit"], np.zeros(800))
    assert out["width"][-1] > out["width"][0]


def diamond_in_box(constraint: str, params: dict, half: float, v_out: float = 0.0, steps: int = 1
                   ) -> hh.Simulation:
    """A 4-spike diamond of radius 1 m in a square box of half-width ``half`` < 1: every spike indented."""
    p = hh.Particle(center=(0.0, 0.0), angles=np.pi / 2 * np.arange(4), ref_lengths=np.ones(4),
                    cross_sections=np.full(4, 0.5), law=law())
    h = half
    b = hh.SimulationBuilder().add_particle(p).allow_overlaps().constraint(constraint, **params)
    b.add_wall(hh.Wall((-3, -h), (3, -h), velocity=(0, -v_out), name="bottom"))
    b.add_wall(hh.Wall((h, -3), (h, 3), velocity=(v_out, 0), name="right"))
    b.add_wall(hh.Wall((3, h), (-3, h), velocity=(0, v_out), name="top"))
    b.add_wall(hh.Wall((-h, 3), (-h, -3), velocity=(-v_out, 0), name="left"))
    sim = b.integrator("overdamped_euler", dt=1e-3, translational_resistance=1e9,
                       rotational_resistance=1e9).build()
    for _ in range(steps):
        sim.step()
    return sim


def test_fully_confined_particle_carries_its_deficit_until_spikes_free_up() -> None:
    sim = diamond_in_box("area_plastic", {"max_growth": float("inf")}, half=0.9, v_out=20.0)
    c = sim.constraint
    l_free = 1.0 - sim.plastic_strain
    assert sim.last.active.all()
    assert c.confined[0]
    assert c.deficit[0] == pytest.approx(2.0 - 2.0 * l_free[0] ** 2, rel=1e-12)
    # the walls move out by 0.02 m per step: the spikes lift off, the deficit comes back
    for _ in range(10):
        sim.step()
    assert not sim.last.active.any()
    assert c.deficit[0] == 0.0
    assert sim.free_area[0] == pytest.approx(2.0, rel=1e-12)


def test_pressure_adds_the_closed_form_force_on_a_confined_particle() -> None:
    k = 3e7
    ref = diamond_in_box("none", {}, half=0.9)
    sim = diamond_in_box("area_pressure", {"bulk_modulus": k}, half=0.9)
    p = k * (2.0 - 2.0 * 0.9**2) / 2.0        # A = 2 l^2 with every spike at l = 0.9
    assert sim.constraint.pressure[0] == pytest.approx(p, rel=1e-12)
    # dA/dl_i = l for the diamond: each wall gets the law force + p * 0.9
    assert np.allclose(sim.wall_force, ref.wall_force * (1.0 + p * 0.9 / (0.5 * SIGMA_Y)), rtol=1e-12)
    assert np.allclose(sim.spike_force, ref.spike_force + p * 0.9, rtol=1e-12)


def test_confined_particle_resists_compression_with_pressure() -> None:
    k = 1e9
    ref = diamond_in_box("none", {}, half=0.99, v_out=-50.0, steps=4)
    sim = diamond_in_box("area_pressure", {"bulk_modulus": k}, half=0.99, v_out=-50.0, steps=4)
    assert sim.last.active.all()
    ratio = sim.area[0] / sim.initial_area[0]
    assert ratio == pytest.approx(ref.area[0] / ref.initial_area[0], rel=1e-12)  # rigid walls set l = d
    assert sim.constraint.pressure[0] == pytest.approx(k * (1.0 - ratio), rel=1e-9)
    assert np.abs(sim.wall_force).sum() > 1.5 * np.abs(ref.wall_force).sum()


def die(constraint: str, params: dict, n_side: int, seed: int, steps: int) -> list[tuple]:
    """A small die compacted with the affine background; per step: (data, force, moment, centres)."""
    rng = np.random.default_rng(seed)
    a = 2.6
    ps = [hh.Particle.random_star(12, 1.0, ((i + 0.5) * a + rng.uniform(-0.1, 0.1),
                                            (j + 0.5) * a + rng.uniform(-0.1, 0.1)), law(), seed=rng,
                                  angle_jitter=0.9, length_jitter=0.2)
          for j in range(n_side) for i in range(n_side)]
    name, ip = integrator(12)
    ip["background"] = "die"
    height = n_side * a
    b = hh.SimulationBuilder().add_particles(ps).integrator(name, **ip).constraint(constraint, **params)
    b.add_die(hh.Die(width=height, height=height, punch_velocity=0.45 * height / (steps * ip["dt"]),
                     overhang=0.5))
    sim = b.build()
    rows = []
    for _ in range(steps):
        data = sim.step()
        rows.append((sim, data, sim.last_force.copy(), sim.last_moment.copy(),
                     data.geometry.center.copy(), sim.state.force.copy(), sim.state.wall.copy()))
    return rows


@pytest.mark.parametrize("constraint, params", [
    ("area_plastic", {}), ("area_pressure", {"bulk_modulus": 1e9, "relaxation": 0.0})])
def test_newton_and_moment_balance_hold(constraint, params) -> None:
    rows = die(constraint, params, n_side=3, seed=5, steps=500)
    sim = rows[-1][0]
    worked = False
    for sim, data, force, moment, center, f, wall in rows[::10]:
        g = data.geometry
        on_wall = wall >= 0
        fw = f[on_wall, None] * g.direction[on_wall]
        # walls feel +f u; the particle feels -f u through its centre
        assert np.allclose(force.sum(axis=0), -fw.sum(axis=0), atol=1e-9 * max(1.0, np.abs(f).sum()))
        c_owner = center[sim.state.owner[on_wall]]
        wall_moment = np.sum(c_owner[:, 0] * -fw[:, 1] - c_owner[:, 1] * -fw[:, 0])
        total = np.sum(center[:, 0] * force[:, 1] - center[:, 1] * force[:, 0]) + moment.sum()
        scale = max(1.0, np.abs(f).sum() * 10.0)
        assert abs(total - wall_moment) <= 1e-9 * scale
        worked |= bool(np.any(f[~on_wall] > 0))
    assert worked
    c = sim.constraint
    if constraint == "area_pressure":
        assert c.pressure.max() > 0.0
    else:
        assert np.allclose(sim.free_area, c.target - c.deficit, rtol=1e-9)


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.3, 0.95), st.floats(0.2, 2.0))
def test_deficit_reported_is_exactly_what_is_missing(seed: int, angle_jitter: float, lam: float) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 30))
    p = hh.Particle.random_star(n, 1.0, (0.0, 0.0), law(), seed=rng, angle_jitter=angle_jitter,
                                length_jitter=0.3, rotation=0.0)
    lo = 0.85
    cross = 2 * np.pi / n
    name, ip = integrator(n)
    v = lam * SIGMA_Y * cross / ip["translational_resistance"]
    b = hh.SimulationBuilder().add_particle(p).integrator(name, **ip).constraint("area_plastic")
    b.allow_overlaps()
    b.add_wall(hh.Wall((-5.0, -lo), (5.0, -lo), name="bottom"))
    b.add_wall(hh.Wall((5.0, lo), (-5.0, lo), velocity=(0.0, -v), name="top"))
    sim = b.build()
    c = sim.constraint
    for _ in range(300):
        data = sim.step()
        assert np.allclose(sim.free_area + c.deficit, c.target, rtol=1e-11, atol=0.0)
        assert np.all(sim.plastic_strain[~data.active] >= -c.max_growth * (sim.timestep + 1))
