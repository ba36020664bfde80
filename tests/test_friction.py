"""Coulomb friction at spike contacts (docs/model.md §7): the slider's closed form, exact balance,
invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog.friction import Friction
from hedgehog.state import Configuration
from hedgehog.step import Increment
from tests.scenes import box_around, build, random_particles, transformed, transformed_wall

E, SY = 100.0, 50.0  # yield far away: the spike stays elastic, N stays fixed
MU, RATIO = 0.3, 0.5


def _drive(sim: hh.Simulation, shift: np.ndarray) -> hh.Evaluation:
    """Move particle 0 by ``shift`` (m) and commit the evaluation there (kinematic driving)."""
    cfg = sim.configuration
    center = cfg.center.copy()
    center[0] += shift
    ev = sim.evaluate(Configuration(center, cfg.rotation, cfg.length, cfg.wall_p0, cfg.wall_p1), 1.0)
    sim.commit(Increment(evaluation=ev, center=center, rotation=cfg.rotation, wall_p0=cfg.wall_p0,
                         wall_p1=cfg.wall_p1, dt=1.0))
    return ev


def _slider_case() -> tuple[hh.Simulation, int, float, float]:
    """A square particle whose spike 3 points straight down into the bottom wall, indented by 0.01 m."""
    law = hh.Prandtl(E=E, yield_stress=SY)
    p = hh.Particle.regular(4, 1.0, (0.0, 0.99), law)
    b = hh.SimulationBuilder().add_particle(p).allow_overlaps()
    b.add_wall(hh.Wall((-5.0, 0.0), (5.0, 0.0), name="bottom"))
    sim = b.integrator("overdamped_euler", dt=1.0, translational_resistance=1.0, rotational_resistance=1.0) \
        .friction(wall=MU, stiffness_ratio=RATIO).build()
    area = 2 * math.pi / 4
    n = E * area * 0.01            # axial force of the spike (N/m), all of it normal to the wall
    k_t = RATIO * E * area / 1.0   # k_t = ratio E A / L
    return sim, 3, n, k_t


def test_slider_sticks_with_k_t_xi_then_slips_with_mu_n_and_reverses_elastically_first() -> None:
    """Dragged along the wall in steps: ``F_t = -k_t xi`` while ``k_t |xi| <= mu N``, then ``-mu N``;
    the drag reversed unloads the spring first (``F_t`` changes by ``k_t ds``) before slipping back."""
    sim, i, n, k_t = _slider_case()
    _drive(sim, np.zeros(2))  # bind the contact (xi starts at 0)
    step = 0.0017  # not a divisor of mu N / k_t = 0.006: no step ends exactly on the slip limit
    path = [step] * 40 + [-step] * 80
    xi_closed = 0.0
    slipped = {"forward": 0, "back": 0}
    for k, ds in enumerate(path):
        ev = _drive(sim, np.array([ds, 0.0]))
        fr = ev.friction
        assert ev.spikes.force[i] == pytest.approx(n, rel=1e-12)
        trial = xi_closed + ds
        xi_closed = float(np.clip(trial, -MU * n / k_t, MU * n / k_t))
        slipping = abs(trial) * k_t > MU * n
        assert bool(fr.slip[i]) == slipping
        assert fr.xi[i] == pytest.approx(xi_closed, rel=1e-12, abs=1e-15)
        assert fr.force[i] == pytest.approx(-k_t * xi_closed, rel=1e-12, abs=1e-15)
        if slipping:
            assert abs(fr.force[i]) == pytest.approx(MU * n, rel=1e-12)
            slipped["forward" if ds > 0 else "back"] += 1
        np.testing.assert_allclose(fr.tangent[i], [1.0, 0.0], atol=1e-15)
        # the wall feels -F_t t: its horizontal force is the friction, its vertical one the normal force
        assert ev.wall_force[0, 0] == pytest.approx(-fr.force[i], rel=1e-12, abs=1e-15)
        if k == 40:  # the first reversed step: back to sticking, the spring unloads by k_t ds
            assert not fr.slip[i] and fr.force[i] == pytest.approx(-MU * n + k_t * step, rel=1e-12)
    assert slipped["forward"] > 20 and slipped["back"] > 20
    work = MU * n * (step * 40 - MU * n / k_t) + MU * n * (step * 80 - 2 * MU * n / k_t)
    assert sim.state.friction_work == pytest.approx(work, rel=1e-9)


def test_friction_between_particles_acts_at_the_crossing_and_balances() -> None:
    """Two particles, one spike of 0 indenting an edge of 1, sheared: equal and opposite tangential
    forces at the crossing point, so forces and moments about any point sum to zero."""
    law = hh.Prandtl(E=E, yield_stress=SY)
    p0 = hh.Particle.regular(4, 1.0, (0.0, 0.0), law)
    p1 = hh.Particle.regular(4, 1.0, (1.6, 0.2), law, rotation=math.pi / 4)
    sim = (hh.SimulationBuilder().add_particles([p0, p1]).allow_overlaps()
           .integrator("overdamped_euler", dt=1.0, translational_resistance=1.0, rotational_resistance=1.0)
           .friction(particle=MU).build())
    _drive(sim, np.zeros(2))
    for _ in range(5):
        ev = _drive(sim, np.array([0.0, 0.003]))
        fr = ev.friction
        i = int(np.flatnonzero(ev.spikes.force > 0)[0])
        assert fr.force[i] != 0.0
        on_owner = -ev.spikes.force[:, None] * ev.geometry.direction + fr.force[:, None] * fr.tangent
        np.testing.assert_allclose(ev.particle_force.sum(axis=0), 0.0, atol=1e-14)
        c = ev.geometry.center
        total = np.sum(c[:, 0] * ev.particle_force[:, 1] - c[:, 1] * ev.particle_force[:,
                                                                                       0]) + ev.moment.sum()
        assert abs(total) <= 1e-13
        x = ev.crossings.point[i]
        arm = x - c[0]
        assert ev.moment[0] == pytest.approx(arm[0] * fr.force[i] * fr.tangent[i, 1]
                                             - arm[1] * fr.force[i] * fr.tangent[i, 0], rel=1e-12)
        np.testing.assert_allclose(ev.particle_force[0], on_owner[i], atol=1e-14)


SETTINGS = settings(max_examples=20, deadline=None)
seeds = st.integers(0, 2**31 - 1)
sizes = st.integers(2, 10)
FRICTION = Friction(particle=0.4, wall=0.25, stiffness_ratio=0.7)


def _wall_moment(ev: hh.Evaluation) -> float:
    """Moment about the origin of every force the particles exert on the walls (axial and friction)."""
    on = ev.forces.wall >= 0
    f = ev.force[on, None] * ev.geometry.direction[on]
    if ev.friction is not None:
        f = f - ev.friction.force[on, None] * ev.friction.tangent[on]
    x = ev.crossings.point[on]
    return float(np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]))


@SETTINGS
@given(seed=seeds, n=sizes)
def test_newton_and_moment_balance_with_friction_at_every_step(seed: int, n: int) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    sim = build(parts, box_around(parts), friction=FRICTION)
    slipping = 0
    for _ in range(8):
        ev = sim.step()
        F, m = ev.particle_force, ev.moment
        c = ev.geometry.center
        scale = max(1.0, float(np.abs(ev.force).sum()))
        np.testing.assert_allclose(F.sum(axis=0) + ev.wall_force.sum(axis=0), 0.0, atol=1e-12 * scale)
        moment = float(np.sum(c[:, 0] * F[:, 1] - c[:, 1] * F[:, 0]) + m.sum()) + _wall_moment(ev)
        assert abs(moment) <= 1e-10 * scale
        fr = ev.friction
        assert np.all(np.abs(fr.force) <= 0.4 * ev.force * (1 + 1e-12))  # |F_t| <= mu N <= mu f
        slipping += int(fr.slip.sum())
    assert np.count_nonzero(sim.state.xi) > 0 and slipping >= 0


@SETTINGS
@given(seed=seeds, n=sizes, dx=st.floats(-50, 50), dy=st.floats(-50, 50), angle=st.floats(0.0, 2 * np.pi))
def test_translation_and_rotation_invariance_with_friction(seed: int, n: int, dx: float, dy: float,
                                                          angle: float) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    walls = box_around(parts)
    shift = np.array([dx, dy])
    ref = build(parts, walls, friction=FRICTION)
    moved = build([transformed(p, shift, angle) for p in parts],
                  [transformed_wall(w, shift, angle) for w in walls], friction=FRICTION)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    for _ in range(5):
        ref.step()
        moved.step()
        scale = 1.0 + float(ref.spike_force.max(initial=0.0))
        np.testing.assert_allclose(moved.state.xi, ref.state.xi, atol=1e-9)
        np.testing.assert_allclose(moved.centers, ref.centers @ rot.T + shift, atol=1e-9)
        np.testing.assert_allclose(moved.rotations, ref.rotations + angle, atol=1e-9)
        np.testing.assert_allclose(moved.wall_force, ref.wall_force @ rot.T, atol=1e-8 * scale)


@SETTINGS
@given(seed=seeds, n=sizes, perm_seed=seeds)
def test_permutation_invariance_with_friction(seed: int, n: int, perm_seed: int) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    walls = box_around(parts)
    perm = np.random.default_rng(perm_seed).permutation(n)
    ref = build(parts, walls, friction=FRICTION)
    other = build([parts[i] for i in perm], walls, friction=FRICTION)
    for _ in range(5):
        ref.step()
        other.step()
        np.testing.assert_allclose(other.centers, ref.centers[perm], atol=1e-12)
        np.testing.assert_allclose(other.wall_force, ref.wall_force, atol=1e-10)
        for k in range(n):
            mine, theirs = other.spike_slice(k), ref.spike_slice(int(perm[k]))
            np.testing.assert_allclose(other.state.xi[mine], ref.state.xi[theirs], atol=1e-12)


@settings(max_examples=10, deadline=None)
@given(seed=seeds, n=sizes)
def test_zero_coefficients_are_the_frictionless_model_bit_for_bit(seed: int, n: int) -> None:
    parts = random_particles(seed, n, spacing=1.5)
    walls = box_around(parts)
    a = build(parts, walls)
    b = build(parts, walls, friction=Friction(particle=0.0, wall=0.0, walls={"w0": 0.0}))
    assert b.friction is None
    for _ in range(6):
        a.step()
        b.step()
        np.testing.assert_array_equal(a.centers, b.centers)
        np.testing.assert_array_equal(a.rotations, b.rotations)
        np.testing.assert_array_equal(a.spike_force, b.spike_force)
        np.testing.assert_array_equal(a.wall_force, b.wall_force)


def test_bad_friction_parameters_name_the_field() -> None:
    for kw, field in (({"particle": -0.1}, "friction.particle"), ({"wall": "0.2"}, "friction.wall"),
                      ({"particle": [[0.1, 0.2], [0.3, 0.1]]}, r"friction.particle\[0\]\[1\]"),
                      ({"stiffness_ratio": 0.0}, "friction.stiffness_ratio"),
                      ({"walls": {"left": float("nan")}}, "friction.walls.left")):
        with pytest.raises(hh.ValidationError, match=field):
            Friction(**kw)  # type: ignore[arg-type]


def test_love_weber_stresses_add_up_to_the_boundary_with_friction() -> None:
    """``sum_p A_p sigma_p + sum_p c_p (x) F_p = - sum_walls X (x) F_wall`` with tangential forces too."""
    from hedgehog import stress

    parts = random_particles(11, 8, spacing=1.5)
    sim = build(parts, box_around(parts), friction=FRICTION)
    checked = 0
    for _ in range(6):
        sim.step()
        c = stress.contacts(sim)
        center = sim.last.geometry.center
        lhs = stress.first_moment(c, center).sum(axis=0) + np.einsum(
            "pi,pj->ij", center, stress.contact_force(c, sim.n_particles))
        rhs = stress.boundary_moment(c)
        scale = max(1e-300, float(np.abs(rhs).max()))
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * scale)
        checked += int(np.any(sim.last.friction.force != 0.0) and np.any(c.wall >= 0))
    assert checked >= 3
