"""The quasi-static integrator (docs/model.md §6): equilibrium at every increment, its stiffness, its
failures."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
import hedgehog.integrators.quasistatic as qsmod
from hedgehog import measures, stiffness
from hedgehog.integrators.quasistatic import ConvergenceError, QuasiStatic, residuals
from hedgehog.io.history import equilibrium_row, resolved_force
from hedgehog.state import Configuration
from hedgehog.stiffness import jacobian

E, SY = 100.0, 1.0


def _qs(dt: float = 1.0, **kw: object) -> QuasiStatic:
    return QuasiStatic(dt=dt, **kw)  # type: ignore[arg-type]


def _squeeze(speed_top: float, speed_bottom: float, n: int = 6, increments: int = 40, dt: float = 0.05,
             newton_step: str = "shifted"):
    """A regular particle (spikes 0 and n/2 vertical) between two walls moving towards it.

    Newton's shifted step by default: with both vertical spikes at yield the equilibrium is not
    unique, and that step keeps the plastic flow in the spike loaded first (the closed form of
    the tests); Levenberg-Marquardt's splits it (see the test of ``newton_step = "lm"``).
    """
    law = hh.Prandtl(E=E, yield_stress=SY)
    p = hh.Particle.regular(n, 1.0, (0.0, 0.0), law, rotation=np.pi / 2)
    b = hh.SimulationBuilder().add_particle(p)
    b.add_wall(hh.Wall((-2, -1.001), (2, -1.001), velocity=(0, speed_bottom), name="bottom"))
    b.add_wall(hh.Wall((2, 1.001), (-2, 1.001), velocity=(0, -speed_top), name="top"))
    sim = b.integrator(_qs(dt, newton_step=newton_step)).build()
    rows = []
    for _ in range(increments):
        sim.step()
        rows.append((sim.walls.p0[0, 1], sim.walls.p0[1, 1], sim.wall_force[0, 1], sim.wall_force[1, 1],
                     sim.centers[0, 1]))
    return sim, np.array(rows)


def test_one_wall_moving_particle_finds_the_middle_and_the_closed_form_force() -> None:
    """Only the top wall moves: at equilibrium both vertical spikes carry the same force.

    While elastic the particle sits midway, each spike at ``d = gap / 2`` with ``f = E A eps``,
    ``eps = 1 - gap / 2`` (L = 1); once yielding, the force stays ``sigma_y A`` and the plastic
    flow goes into the top spike, the one loaded first (the trial starts from the committed state),
    while the bottom spike stays at its elastic limit ``eps_y``. To the tolerance: what the drag of
    the explicit scheme never gives.
    """
    sim, h = _squeeze(speed_top=0.4, speed_bottom=0.0, increments=24)  # the inclined spikes stay clear
    area = 2 * np.pi / 6
    y_bottom, y_top, f_bottom, f_top, y_c = h.T
    gap = y_top - y_bottom
    eps = np.clip(1.0 - gap / 2.0, 0.0, None)
    expected = area * np.minimum(E * eps, SY)
    f_ref = SY * area
    loaded = expected > 0
    assert loaded.sum() > 20
    np.testing.assert_allclose(f_top, expected, rtol=0, atol=1e-6 * f_ref)
    np.testing.assert_allclose(-f_bottom, expected, rtol=0, atol=1e-6 * f_ref)
    elastic = loaded & (E * eps < SY)
    plastic = E * eps > SY
    assert elastic.sum() >= 1 and plastic.sum() > 15
    np.testing.assert_allclose(y_c[elastic], 0.5 * (y_top + y_bottom)[elastic], atol=1e-6)
    np.testing.assert_allclose(y_c[plastic], y_bottom[plastic] + 1.0 - SY / E, atol=1e-6)
    assert abs(sim.plastic_strain[3]) < 1e-6 < 0.1 < sim.plastic_strain[0]
    assert np.all(sim.last_increment.residual <= 1e-6)


def _die(n_side: int = 3, integrator: hh.Integrator | None = None, seed: int = 3, speed: float = 0.05,
         law: hh.SpikeLaw | None = None, friction: dict[str, float] | None = None) -> hh.Simulation:
    rng = np.random.default_rng(seed)
    a = 2.5
    law = law or hh.Prandtl(E=E, yield_stress=SY)
    ps = [hh.Particle.random_star(16, 1.0, ((i + 0.5) * a + rng.uniform(-0.05, 0.05),
                                            (j + 0.5) * a + rng.uniform(-0.05, 0.05)), law, seed=rng,
                                  angle_jitter=0.5, length_jitter=0.15)
          for j in range(n_side) for i in range(n_side)]
    b = hh.SimulationBuilder().add_particles(ps).add_die(hh.Die(n_side * a, n_side * a,
                                                                punch_velocity=speed, overhang=0.5))
    if friction:
        b.friction(**friction)
    return b.integrator(integrator or _qs(1.0)).build()


def test_small_die_every_increment_in_equilibrium() -> None:
    """Every particle's residual within tol at every increment; the wall forces sum to zero (§6.6)."""
    sim = _die(speed=0.1)
    f_ref = sim.problem.reference_force
    loaded = unresolved = 0
    for _ in range(34):
        sim.step()
        inc = sim.last_increment
        assert inc.residual <= 1e-6
        assert np.all(residuals(sim.last, f_ref) <= 1e-6)
        total = sim.wall_force.sum(axis=0)
        assert np.all(np.abs(total) <= sim.n_particles * 1e-6 * f_ref.max() * 1.01)
        loaded += sim.wall_force[2, 1] > 0.05 * f_ref.max()
        ratio = float(equilibrium_row(sim)[-1])
        resolved = sim.wall_force[2, 1] > resolved_force(sim)
        assert np.isfinite(ratio) == resolved, "F_bottom_over_F_top is NaN exactly below N tol f_ref"
        unresolved += not resolved
    assert loaded > 5 and unresolved > 0


def _random_trial(seed: int) -> tuple[hh.Simulation, Configuration]:
    sim = _die(n_side=2, seed=seed, integrator=hh.OverdampedEuler(dt=0.05, translational_resistance=1.0,
                                                                   rotational_resistance=1.0))
    rng = np.random.default_rng(seed)
    cfg = sim.configuration
    c = cfg.center + rng.normal(0.0, 0.35, cfg.center.shape)
    c = (c - c.mean(axis=0)) * 0.62 + c.mean(axis=0)  # pulled together: in contact
    phi = cfg.rotation + rng.normal(0.0, 0.5, cfg.rotation.shape)
    length = cfg.length * (1.0 - rng.uniform(0.0, 0.08, cfg.length.shape))
    return sim, Configuration(c, phi, length, cfg.wall_p0, cfg.wall_p1)


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000))
def test_stiffness_is_the_derivative_of_the_residual(seed: int) -> None:
    """:func:`hedgehog.stiffness.jacobian` equals central differences of ``R(q, l)`` where ``R`` is smooth.

    Columns where the one-sided differences disagree straddle a kink (a contact opening,
    a spike yielding) and are skipped; most columns are not.
    """
    sim, cfg = _random_trial(seed)
    ev = sim.evaluate(cfg, 0.05)
    n, nq = sim.n_particles, 3 * sim.n_particles
    jac = jacobian(sim.topology, ev, sim.tangent(ev, 0.05)).toarray()

    def residual(x: np.ndarray) -> np.ndarray:
        q = x[:nq].reshape(n, 3)
        e = sim.evaluate(Configuration(q[:, :2].copy(), q[:, 2].copy(), x[nq:], cfg.wall_p0, cfg.wall_p1),
                         0.05)
        out = np.concatenate([np.column_stack([e.particle_force, e.moment]).ravel(), e.length - x[nq:]])
        return out

    x0 = np.concatenate([np.column_stack([cfg.center, cfg.rotation]).ravel(), cfg.length])
    r0 = residual(x0)
    active = np.flatnonzero(ev.active)
    assert len(active) >= 2
    columns = [*range(nq), *(nq + active)]
    h = 1e-7
    checked = 0
    for j in columns:
        dx = np.zeros_like(x0)
        dx[j] = h
        fwd = (residual(x0 + dx) - r0) / h
        bwd = (r0 - residual(x0 - dx)) / h
        scale = max(1.0, float(np.max(np.abs(jac))))
        if np.max(np.abs(fwd - bwd)) > 1e-4 * scale:
            continue
        np.testing.assert_allclose(jac[:, j], 0.5 * (fwd + bwd), rtol=0, atol=2e-5 * scale)
        checked += 1
    assert checked >= 0.8 * len(columns)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000))
def test_the_energy_drive_is_the_gradient_of_the_spikes_trial_energy(seed: int) -> None:
    """:func:`hedgehog.stiffness.energy_drive` (``relaxation = "energy"``) is ``-dU/dq`` of the sum of the
    spikes' trial energies ``A L psi(eps)`` (Prandtl from a virgin state: ``psi = E eps^2 / 2``, then
    linear in ``eps`` past yield), lengths held, by central differences where ``U`` is smooth (a spike
    meeting a vertex is a kink); the model's forces differ from it."""
    sim, cfg = _random_trial(seed)
    t = sim.topology
    eps_y = SY / E

    def energy(c: np.ndarray, phi: np.ndarray) -> float:
        ev = sim.evaluate(Configuration(c, phi, cfg.length, cfg.wall_p0, cfg.wall_p1), 0.05)
        eps = np.where(ev.active, ev.strain, 0.0)
        psi = np.where(eps <= eps_y, 0.5 * E * eps ** 2, SY * (eps - 0.5 * eps_y))
        return float(np.sum(t.cross_section * t.ref_length * psi))

    ev = sim.evaluate(cfg, 0.05)
    assert np.count_nonzero(ev.active) >= 2
    assert sim.trial_energy(ev, 0.05) == pytest.approx(energy(cfg.center, cfg.rotation), rel=1e-12)
    force, moment, _ = stiffness.energy_drive(t, ev, sim.problem.spike_stiffness)
    drive = np.column_stack([force, moment])
    model = np.column_stack([ev.particle_force, ev.moment])
    h = 1e-7
    scale = max(float(np.max(np.abs(drive))), 1e-3)
    checked = columns = 0
    for p in range(sim.n_particles):
        for comp in range(3):
            if not np.any(ev.active[t.owner == p]) and not np.any(ev.crossings.partner[ev.active] == p):
                continue
            columns += 1
            c, phi = cfg.center.copy(), cfg.rotation.copy()
            plus = minus = 0.0
            for sign in (1.0, -1.0):
                cc, pp = c.copy(), phi.copy()
                if comp < 2:
                    cc[p, comp] += sign * h
                else:
                    pp[p] += sign * h
                if sign > 0:
                    plus = energy(cc, pp)
                else:
                    minus = energy(cc, pp)
            u0 = energy(c, phi)
            fwd, bwd = (plus - u0) / h, (u0 - minus) / h
            if abs(fwd - bwd) > 1e-4 * scale:
                continue
            np.testing.assert_allclose(drive[p, comp], -0.5 * (fwd + bwd), rtol=0, atol=2e-5 * scale)
            checked += 1
    assert columns > 0 and checked >= 0.8 * columns
    assert np.max(np.abs(drive - model)) > 1e-3 * scale


def test_a_hopeless_increment_names_increment_particle_and_residual() -> None:
    sim = _die(integrator=_qs(1.0, max_iterations=1, max_cuts=1, newton_iterations=1))
    with pytest.raises(ConvergenceError) as info:
        for _ in range(40):
            sim.step()
    err = info.value
    assert err.increment >= 1 and 0 <= err.particle < sim.n_particles and err.residual > 1e-6
    assert f"load increment {err.increment}" in str(err) and f"particle {err.particle}" in str(err)


def test_parameters_are_validated() -> None:
    for kw, field in (({"dt": 0.0}, "dt"), ({"tolerance": 1.5}, "tolerance"), ({"max_cuts": -1}, "max_cuts"),
                      ({"momentum": 1.0}, "momentum"), ({"background": "up"}, "background"),
                      ({"grow_after": -1}, "grow_after"), ({"newton_step": "exact"}, "newton_step")):
        with pytest.raises(hh.ValidationError, match=f"integrator.{field}"):
            QuasiStatic(**{"dt": 1.0, **kw})  # type: ignore[arg-type]
    assert math.isclose(QuasiStatic(dt=2.0).tolerance, 1e-6)


@pytest.mark.parametrize("case", ["linear_hardening", "viscoplastic", "cell_list", "area_plastic",
                                  "area_pressure", "friction"])
def test_every_first_party_operation_reaches_equilibrium(case: str) -> None:
    """A few increments of a small die with each first-party law, the cell list, the area
    constraints and friction: every increment converges (docs/model.md §6.4)."""
    from hedgehog import registry

    law: hh.SpikeLaw = hh.Prandtl(E=E, yield_stress=SY)
    if case in ("linear_hardening", "viscoplastic"):
        cls = registry.load_class("spike_law", case)
        law = cls(E=E, yield_stress=SY, **({"isotropic_modulus": 30.0} if case == "linear_hardening"
                                           else {"viscosity": 50.0}))
    sim = _die(n_side=2, speed=0.1, law=law, integrator=_qs(1.0, max_iterations=40_000))
    b = hh.SimulationBuilder().add_particles(
        [hh.Particle(center=c, angles=sim.state.angle[sim.spike_slice(p)],
                     ref_lengths=sim.state.ref_length[sim.spike_slice(p)],
                     cross_sections=sim.state.cross_section[sim.spike_slice(p)], law=law,
                     rotation=float(sim.rotations[p]))
         for p, c in enumerate(sim.centers)])
    b.add_die(hh.Die(5.0, 5.0, punch_velocity=0.1, overhang=0.5)).integrator(_qs(1.0, max_iterations=40_000))
    if case == "cell_list":
        b.broad_phase("cell_list")
    if case.startswith("area"):
        b.constraint(case, **({"bulk_modulus": 200.0} if case == "area_pressure" else {}))
    if case == "friction":
        b.friction(particle=0.3, wall=0.2)
    sim = b.build()
    loaded = 0
    for _ in range(14):
        sim.step()
        assert sim.last_increment.residual <= 1e-6
        loaded += sim.wall_force[2, 1] > 0.05 * SY * 2 * math.pi / 16
    assert loaded >= 2
    if case == "viscoplastic":  # the rate-dependent law saw the increment: over-stress above yield
        assert np.max(sim.state.force) > SY * 2 * math.pi / 16 * (1 + 1e-9)


@pytest.fixture(scope="module")
def loaded_die() -> hh.Simulation:
    """The small die of these tests after 16 increments at 0.1 m/s: near jamming, where the
    increments start to cost 10^2-10^3 evaluations, the particles in contact."""
    sim = _die(speed=0.1, integrator=_qs(1.0))
    for _ in range(16):
        sim.step()
    assert int(np.count_nonzero(sim.last.spikes.active)) >= 5
    return sim


@pytest.mark.parametrize("newton_step", ["shifted", "lm"])
def test_every_newton_step_reaches_equilibrium(newton_step: str, loaded_die: hh.Simulation) -> None:
    """Four loaded increments of the small die with each of Newton's damped steps: every increment
    within tol, the wall forces balanced (docs/model.md §6.4, §6.6)."""
    from hedgehog.io import checkpoint

    sim = _die(speed=0.1, integrator=_qs(1.0, newton_step=newton_step))
    arrays, meta = checkpoint.capture(loaded_die)
    meta["integrator"]["params"]["newton_step"] = newton_step
    checkpoint.restore_snapshot((arrays, meta), sim)
    f_ref = sim.problem.reference_force
    for _ in range(4):
        sim.step()
        assert sim.last_increment.residual <= 1e-6
        assert np.all(residuals(sim.last, f_ref) <= 1e-6)
        assert np.all(np.abs(sim.wall_force.sum(axis=0)) <= sim.n_particles * 1e-6 * f_ref.max() * 1.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_levenberg_marquardt_step_descends_for_a_large_damping(seed: int, loaded_die: hh.Simulation) -> None:
    """Away from equilibrium (the loaded die perturbed, contacts opening and closing), the
    Levenberg-Marquardt step with a large damping lowers the merit: a short step down its
    gradient, whatever the symmetry of the stiffness."""
    inc = qsmod._Increment(loaded_die.integrator, loaded_die.problem, 1.0, 0.5)
    st = loaded_die.problem.configuration
    rng = np.random.default_rng(seed)
    tr = inc.trial(st.center + 2e-3 * rng.standard_normal(st.center.shape), st.rotation.copy(),
                   st.length.copy())
    assert tr.worst > 1e-3
    big = inc.damped_step(tr, inc.linearise(tr), 1e4, lm=True)
    assert big is not None and big.merit < tr.merit


def test_levenberg_marquardt_solve_equals_a_dense_solve_for_every_damping(loaded_die: hh.Simulation) -> None:
    """The damped least-squares step by LDL^T of the augmented system, analysed at the first damping and
    refactorised on the same pattern for the next ones (rising, then falling, as Newton's damping
    moves), equals a dense solve of the normal equations ``(A^T A + mu D) x = -A^T b`` to rounding at
    every damping."""
    inc = qsmod._Increment(loaded_die.integrator, loaded_die.problem, 1.0, 0.5)
    st = loaded_die.problem.configuration
    rng = np.random.default_rng(4)
    tr = inc.trial(st.center + 1e-3 * rng.standard_normal(st.center.shape), st.rotation.copy(),
                   st.length.copy())
    lin = inc.linearise(tr)
    full = jacobian(loaded_die.topology, tr.ev, loaded_die.tangent(tr.ev, 1.0))[lin.keep]
    np.testing.assert_array_equal(lin.j_kk.toarray(), full[:, lin.keep].toarray())
    np.testing.assert_array_equal(lin.j_kd.toarray(), full[:, lin.drop].toarray())
    assert len(lin.drop) > 0 and lin.j_kd.nnz > 0
    a = lin.scaled().toarray()
    np.testing.assert_allclose(a, lin.weight[:, None] * lin.j_kk.toarray(), rtol=1e-15, atol=0)
    normal = a.T @ a
    np.testing.assert_allclose(lin.column_norms(), np.diag(normal), rtol=1e-12, atol=0)
    d = np.maximum(np.diag(normal), (lin.weight * lin.k[lin.keep]) ** 2)
    b = rng.standard_normal(len(d))
    assert len(d) > 30
    for mu in (1e-4, 1e-3, 1e-2, 1e2, 1e-6, 1.0):
        exact = np.linalg.solve(normal + np.diag(mu * d), -a.T @ b)
        got = lin.least_squares(mu, d, b)
        assert np.max(np.abs(got - exact)) <= 1e-8 * np.max(np.abs(exact))


def test_levenberg_marquardt_keeps_the_closed_form_force_of_a_squeezed_particle() -> None:
    """With ``newton_step = "lm"`` the squeezed particle of the first test carries the same closed-form
    force (a Prandtl spike's ``sigma_y A`` once yielding) and the same total plastic strain; with
    both vertical spikes at yield its equilibrium is not unique (any split of the plastic flow
    balances), and the least-squares step lets both spikes flow where the shifted step leaves the
    bottom one at its elastic limit."""
    results = {}
    for step in ("shifted", "lm"):
        sim, h = _squeeze(speed_top=0.4, speed_bottom=0.0, increments=24, newton_step=step)
        assert sim.last_increment.residual <= 1e-6
        results[step] = (h[:, 3], sim.plastic_strain.copy())
    area = 2 * np.pi / 6
    np.testing.assert_allclose(results["lm"][0], results["shifted"][0], rtol=0, atol=1e-6 * SY * area)
    lm, shifted = results["lm"][1], results["shifted"][1]
    assert lm[0] + lm[3] == pytest.approx(shifted[0] + shifted[3], abs=1e-6)
    assert lm[3] > 1e-3 > abs(shifted[3])


def _load_unload_reload(law: hh.SpikeLaw) -> list[tuple[str, float, float, float]]:
    """Two columns of two regular 16-spike particles in a die 4.1 m wide: compaction to 0.80,
    unload until the punch is free, reload to 0.81 (stage, D, stress, eps_p per increment).

    Regular particles on a lattice, so that the equilibrium path has no branch to choose: a
    random 2 x 2 packing rearranges (slips) during unloading at some increments and not at
    others, depending on the solver's path (its plastic strain changed by 0.5-5.7 % on unloading
    between dt = 0.25 and 1 s and between two solver variants), which is not what is tested here.
    """
    from hedgehog.config.schema import StageConfig
    from hedgehog.stages import StageController

    a = 2.05
    ps = [hh.Particle.regular(16, 1.0, ((i + 0.5) * a, (j + 0.5) * a), law)
          for j in range(2) for i in range(2)]
    sim = (hh.SimulationBuilder().add_particles(ps)
           .add_die(hh.Die(2 * a, 2 * a, punch_velocity=0.1, overhang=0.5))
           .integrator(_qs(1.0, background="die")).build())
    ctl = StageController([StageConfig("compact", "c", velocity=0.1, until_density=0.80),
                           StageConfig("unload", "u", velocity=0.1, settle_steps=3),
                           StageConfig("compact", "r", velocity=0.1, until_density=0.81)])
    ctl.start(sim)
    rows = []
    for _ in range(200):
        sim.step()
        assert sim.last_increment.residual <= 1e-6
        done = ctl(sim)
        rows.append((str(sim.metadata["stage"]), measures.relative_density(sim), measures.axial_stress(sim),
                     float(sim.plastic_strain.sum())))
        if done:
            break
    return rows


def test_path_dependence_spring_back_and_a_stiffer_reload_with_hardening() -> None:
    """Loaded to 0.80 and unloaded, the compact springs back elastically (the plastic strain stays
    exactly); reloaded, it retraces the unloading line, stiffer than the virgin curve at the same
    stresses (measured: from D = 0.8058 at 2.38 Pa the punch is free at D = 0.7602, a spring-back of
    0.046; the reload secant between 0.1 and 2 Pa is 197 Pa against the virgin 26.7, 7.4x)."""
    from hedgehog_plugins.laws.hardening import LinearHardening

    rows = _load_unload_reload(LinearHardening(E=E, yield_stress=SY, isotropic_modulus=50.0))
    stage = np.array([r[0] for r in rows])
    d, s, eps = (np.array([r[k] for r in rows]) for k in (1, 2, 3))
    load, unload, reload = stage == "c", stage == "u", stage == "r"
    peak = int(np.flatnonzero(load)[-1]) + 1          # the first unload increment starts from the peak
    free = np.flatnonzero(unload & (s == 0.0))[0]
    assert d[peak] - d[free] > 0.04                       # spring-back in relative density
    assert eps[peak] > 0.5                                # the compaction was plastic ...
    assert abs(eps[free] - eps[peak]) <= 1e-9 * eps[peak]  # ... the unloading elastic: eps_p stays

    def secant(mask: np.ndarray, lo: float, hi: float) -> float:
        """d(stress)/dD between the first increments of ``mask`` above ``lo`` and above ``hi`` (Pa)."""
        k = np.flatnonzero(mask)
        a, b = k[np.argmax(s[k] > lo)], k[np.argmax(s[k] > hi)]
        return (s[b] - s[a]) / (d[b] - d[a])

    virgin, again = secant(load, 0.1, 2.0), secant(reload, 0.1, 2.0)
    assert again > 1.3 * virgin > 0.0
    elastic = reload & (s > 0.0) & (s < 0.7 * s[peak])
    back = np.interp(d[elastic], d[unload][::-1], s[unload][::-1])
    np.testing.assert_allclose(s[elastic], back, rtol=0.1, atol=0.05 * s[peak])  # retraces the unloading


def test_a_failed_run_names_the_increment_and_keeps_the_last_converged_state(tmp_path) -> None:
    """Through the runner: the error names the increment, the particle and its residual, and
    the checkpoint holds the last converged increment, from which a run can be resumed."""
    import tomllib
    from pathlib import Path

    from hedgehog.config import parse_config
    from hedgehog.io import checkpoint
    from hedgehog.runner import run
    from hedgehog.sweeps.overrides import apply

    root = Path(__file__).resolve().parents[1]
    doc = tomllib.loads((root / "examples" / "paper_poc_qs.toml").read_text())
    doc = apply(doc, {"integrator.max_iterations": 2, "integrator.max_cuts": 1,
                      "integrator.newton_iterations": 1, "output.formats": ["history"]})
    with pytest.raises(hh.SimulationError) as info:
        run(parse_config(doc, source="test"), tmp_path / "run", progress=False)
    msg = str(info.value)
    increment = int(msg.split("load increment ")[1].split()[0])
    assert "found no equilibrium" in msg and "particle " in msg and "f_ref" in msg
    assert "overdamped_euler" in msg  # the way past an increment that has no reachable equilibrium
    assert f"the last good state (step {increment - 1})" in msg
    assert checkpoint.load(tmp_path / "run" / "checkpoint.npz").step == increment - 1


def test_progress_bar_shows_an_increments_evaluations_and_cuts() -> None:
    """The run's progress bar names each equilibrium increment's cost; an explicit step has none."""
    from hedgehog.runner.callbacks import Progress

    sim = _die(speed=0.1)
    sim.step()
    shown = Progress.postfix(sim)
    assert shown["evals"] == str(sim.last_increment.iterations) and int(shown["evals"]) >= 1
    assert shown["cuts"] == "0" and set(shown) >= {"stage", "rho", "F_punch"}
    explicit = _die(integrator=hh.OverdampedEuler(dt=0.05, translational_resistance=1.0,
                                                  rotational_resistance=1.0))
    explicit.step()
    assert "evals" not in Progress.postfix(explicit)


def test_an_increment_reports_its_progress_while_it_iterates(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every evaluation (``REPORT_EVERY = 1``) reaches the problem's observers: the step being solved,
    the attempt's count (restarting at each cut), the worst residual, the last one converged; and
    observing changes nothing (the same states bit for bit as without an observer)."""
    monkeypatch.setattr(QuasiStatic, "REPORT_EVERY", 1)
    sim, quiet = _die(speed=0.1), _die(speed=0.1)
    for _ in range(12):
        sim.step()
        quiet.step()
    seen: list[hh.integrators.IncrementProgress] = []
    sim.problem.observers.append(seen.append)
    iterated = 0
    for _ in range(4):
        before = len(seen)
        sim.step()
        quiet.step()
        mine, inc = seen[before:], sim.last_increment
        assert len(mine) == inc.iterations
        assert {p.step for p in mine} == {sim.state.timestep}
        assert mine[-1].worst <= mine[-1].tolerance == sim.integrator.tolerance
        counts = [p.evaluations for p in mine]
        assert counts[0] == 1 and all(b in (a + 1, 1) for a, b in itertools.pairwise(counts))
        assert counts.count(1) == inc.cuts + 1
        assert {p.dt for p in mine if p.evaluations == counts[-1]} >= {inc.dt}
        iterated += inc.iterations > 1
    assert iterated >= 2
    np.testing.assert_array_equal(sim.state.center, quiet.state.center)
    np.testing.assert_array_equal(sim.state.plastic_strain, quiet.state.plastic_strain)


def test_the_progress_bar_shows_an_increment_while_it_iterates(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """``hedgehog run``'s bar names the step being solved, its evaluations so far and its worst residual
    while the increment iterates, and leaves no observer behind."""
    import tomllib

    from hedgehog.config import parse_config
    from hedgehog.runner import run
    from hedgehog.sweeps.overrides import apply

    monkeypatch.setattr(QuasiStatic, "REPORT_EVERY", 1)
    root = Path(__file__).resolve().parents[1]
    doc = tomllib.loads((root / "examples" / "paper_poc_qs.toml").read_text())
    doc = apply(doc, {"output.formats": ["history"]})
    result = run(parse_config(doc, source="test"), tmp_path / "run", progress=True, max_steps=3)
    err = capsys.readouterr().err
    assert "now=step 1: 1 evals at dt" in err and "f_ref (tol 1e-06)" in err
    assert not result.sim.problem.observers


class _SizeLimited(qsmod._Increment):
    """One attempt that converges exactly when its increment is at most ``LIMIT`` s (one evaluation)."""

    LIMIT = 0.3

    def solve(self):  # type: ignore[no-untyped-def]
        start = self.problem.configuration
        return self.trial(start.center.copy(), start.rotation.copy(), start.length.copy())

    def converged(self, tr) -> bool:  # type: ignore[no-untyped-def]
        return self.dt <= self.LIMIT


def _sizes(sim: hh.Simulation, n: int) -> list[tuple[float, int, int]]:
    out = []
    for _ in range(n):
        sim.step()
        inc = sim.last_increment
        out.append((inc.dt, inc.cuts, inc.iterations))
    return out


def test_grow_after_keeps_the_cut_and_grows_back(monkeypatch: pytest.MonkeyPatch) -> None:
    """dt = 1 s converging only at <= 0.3 s: without grow_after every increment pays two failed
    attempts; with grow_after = 2 the next increments start at 0.25 s, and every third one tries
    0.5 s again (two uncut increments, then one level up, which fails once)."""
    monkeypatch.setattr(qsmod, "_Increment", _SizeLimited)
    plain = _sizes(_die(integrator=_qs(1.0)), 7)
    assert plain == [(0.25, 2, 3)] * 7
    sim = _die(integrator=_qs(1.0, grow_after=2))
    kept = _sizes(sim, 7)
    assert kept == [(0.25, 2, 3), (0.25, 0, 1), (0.25, 0, 1), (0.25, 1, 2), (0.25, 0, 1), (0.25, 0, 1),
                    (0.25, 1, 2)]
    assert (sim.state.increment_level, sim.state.increment_streak) == (2, 0)
    assert sim.time == pytest.approx(7 * 0.25)
    # the carried level leaves one cut: with max_cuts = 2 it starts at 0.5 s, not at the floor 0.25 s
    capped = _sizes(_die(integrator=_qs(1.0, grow_after=5, max_cuts=2)), 3)
    assert capped == [(0.25, 2, 3), (0.25, 1, 2), (0.25, 1, 2)]


class _Stalling(qsmod._Increment):
    """An attempt whose iterates never improve (the committed configuration again and again): it
    converges, at once, only when its increment is at most ``LIMIT`` s."""

    LIMIT = 0.3
    attempts: ClassVar[list[tuple[float, int]]] = []

    def solve(self):  # type: ignore[no-untyped-def]
        start = self.problem.configuration
        stop = self.integ.max_iterations
        tr = self.trial(start.center.copy(), start.rotation.copy(), start.length.copy())
        while not self.converged(tr) and not self.spent(stop):
            tr = self.trial(start.center.copy(), start.rotation.copy(), start.length.copy())
        self.attempts.append((self.dt, self.evaluations))
        return tr

    def converged(self, tr) -> bool:  # type: ignore[no-untyped-def]
        return self.dt <= self.LIMIT


def test_stall_window_cuts_an_attempt_that_does_not_improve(monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``stall_window = 50`` an attempt whose best residual does not fall tenfold gives up after 51
    evaluations and the increment is halved; without it each failed attempt uses ``max_iterations``.
    The last attempt, with no cut left, always gets ``max_iterations``."""
    monkeypatch.setattr(qsmod, "_Increment", _Stalling)
    monkeypatch.setattr(_Stalling, "attempts", [])
    plain = _die(integrator=_qs(1.0, max_iterations=400))
    plain.step()
    assert _Stalling.attempts == [(1.0, 400), (0.5, 400), (0.25, 1)]
    _Stalling.attempts.clear()
    sim = _die(integrator=_qs(1.0, max_iterations=400, stall_window=50))
    sim.step()
    assert _Stalling.attempts == [(1.0, 52), (0.5, 52), (0.25, 1)]
    assert (sim.last_increment.cuts, sim.last_increment.iterations, sim.last_increment.dt) == (2, 105, 0.25)
    np.testing.assert_array_equal(sim.state.center, plain.state.center)
    _Stalling.attempts.clear()
    last = _die(integrator=_qs(1.0, max_iterations=400, stall_window=50, max_cuts=1))
    with pytest.raises(ConvergenceError):
        last.step()
    assert _Stalling.attempts == [(1.0, 52), (0.5, 400)]
    with pytest.raises(hh.ValidationError, match=r"integrator\.stall_window"):
        _qs(1.0, stall_window=-1)


def test_grow_after_state_restarts_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    """The level and the streak are checkpointed: a restart continues the increments unchanged;
    a checkpoint written before they existed restarts at dt."""
    from hedgehog.io import checkpoint

    monkeypatch.setattr(qsmod, "_Increment", _SizeLimited)
    whole = _die(integrator=_qs(1.0, grow_after=2))
    first = _sizes(whole, 2)
    snap = checkpoint.capture(whole)
    rest = _sizes(whole, 4)
    again = _die(integrator=_qs(1.0, grow_after=2))
    checkpoint.restore_snapshot(snap, again)
    assert (again.state.increment_level, again.state.increment_streak) == (2, 1)
    assert _sizes(again, 4) == rest
    assert first + rest == _sizes(_die(integrator=_qs(1.0, grow_after=2)), 6)
    arrays, meta = checkpoint.capture(whole)
    old = {k: v for k, v in arrays.items() if not k.startswith("state.increment_")}
    fresh = _die(integrator=_qs(1.0, grow_after=2))
    checkpoint.restore_snapshot((old, meta), fresh)
    assert _sizes(fresh, 1) == [(0.25, 2, 3)]


def test_a_checkpoint_older_than_a_parameter_restores_at_its_default() -> None:
    """A checkpoint written before ``newton_step`` existed holds no such key: it restores into an
    integrator at the default (the step it was written with), and is refused by one that is not."""
    from hedgehog.errors import CheckpointError
    from hedgehog.io import checkpoint

    sim = _die(speed=0.1)
    sim.step()
    arrays, meta = checkpoint.capture(sim)
    del meta["integrator"]["params"]["newton_step"]
    fresh = _die(speed=0.1)
    checkpoint.restore_snapshot((arrays, meta), fresh)
    assert fresh.state.timestep == 1
    with pytest.raises(CheckpointError, match="integrator parameters"):
        checkpoint.restore_snapshot((arrays, meta), _die(speed=0.1, integrator=_qs(1.0, newton_step="lm")))
    meta["integrator"]["params"]["newton_step"] = "lm"
    with pytest.raises(CheckpointError, match="integrator parameters"):
        checkpoint.restore_snapshot((arrays, meta), _die(speed=0.1))


class _NeverConverged(qsmod._Increment):
    """The real solver, whose attempts are never declared converged: every increment fails."""

    def converged(self, tr) -> bool:  # type: ignore[no-untyped-def]
        return False


def _from_loaded(loaded: hh.Simulation, **params: object) -> hh.Simulation:
    from hedgehog.io import checkpoint

    sim = _die(speed=0.1, integrator=_qs(1.0, **params))
    arrays, meta = checkpoint.capture(loaded)
    meta["integrator"]["params"].update(params)
    checkpoint.restore_snapshot((arrays, meta), sim)
    return sim


def test_fallback_tolerance_commits_the_best_trial_of_a_failed_increment(
        monkeypatch: pytest.MonkeyPatch, loaded_die: hh.Simulation) -> None:
    """With every attempt failing, ``fallback_tolerance`` above the best trial's residual commits that
    trial (its residual recorded, its attempt's dt and walls); below it the increment fails as without
    it, and the error names the best trial's residual. Off by default; validated against tolerance."""
    monkeypatch.setattr(qsmod, "_Increment", _NeverConverged)
    params = {"max_iterations": 60, "max_cuts": 1}
    with pytest.raises(ConvergenceError) as plain:
        _from_loaded(loaded_die, **params).step()
    assert "best trial" not in str(plain.value)
    sim = _from_loaded(loaded_die, fallback_tolerance=0.5, **params)
    before = sim.state.timestep
    sim.step()
    inc = sim.last_increment
    f_ref = sim.problem.reference_force
    assert sim.state.timestep == before + 1 and inc.cuts in (0, 1) and inc.iterations > 60
    assert 1e-6 < inc.residual <= 0.5 and inc.dt in (1.0, 0.5)
    assert np.max(residuals(sim.last, f_ref)) <= inc.residual
    np.testing.assert_allclose(np.max(np.abs(sim.walls.p0 - loaded_die.walls.p0)), 0.1 * inc.dt, rtol=1e-12)
    from hedgehog.diagnostics import Monitor

    monitor = Monitor()
    monitor(sim)
    assert (monitor.unconverged, monitor.first_unconverged) == (1, sim.state.timestep)
    tight = _from_loaded(loaded_die, fallback_tolerance=inc.residual * 0.999, **params)
    with pytest.raises(ConvergenceError, match=r"the best trial, .* is above integrator\.fallback_tolerance"):
        tight.step()
    assert _qs(1.0).fallback_tolerance is None
    in_range = r"integrator\.fallback_tolerance.*\(tolerance = 0\.001, 1\)"
    with pytest.raises(hh.ValidationError, match=in_range):
        _qs(1.0, tolerance=1e-3, fallback_tolerance=1e-3)


def test_relax_from_cut_keeps_the_relaxation_out_of_the_larger_attempts(
        monkeypatch: pytest.MonkeyPatch, loaded_die: hh.Simulation) -> None:
    """With ``relax_from_cut = n`` an attempt at ``dt / 2^k`` relaxes only for ``k >= n``: the
    attempts before are Newton alone, and cut as soon as Newton stalls. 0 (the default) relaxes in
    every attempt; n > max_cuts never; a negative n is refused naming the field."""
    monkeypatch.setattr(qsmod, "_Increment", _NeverConverged)
    relaxed: list[float] = []
    attempts: list[tuple[float, int]] = []
    plain_relax, plain_solve = _NeverConverged.relax, _NeverConverged.solve

    def relax(self, tr, budget):  # type: ignore[no-untyped-def]
        relaxed.append(self.dt)
        return plain_relax(self, tr, budget)

    def solve(self):  # type: ignore[no-untyped-def]
        tr = plain_solve(self)
        attempts.append((self.dt, self.evaluations))
        return tr

    monkeypatch.setattr(_NeverConverged, "relax", relax)
    monkeypatch.setattr(_NeverConverged, "solve", solve)
    params = {"max_iterations": 200, "max_cuts": 2, "newton_iterations": 3}
    for n, expect in ((0, [1.0, 0.5, 0.25]), (1, [0.5, 0.25]), (2, [0.25]), (3, [])):
        relaxed.clear()
        attempts.clear()
        with pytest.raises(ConvergenceError):
            _from_loaded(loaded_die, relax_from_cut=n, **params).step()
        assert relaxed == expect
        assert [dt for dt, _ in attempts] == [1.0, 0.5, 0.25]
        for dt, used in attempts:
            assert (used == 200) if dt in expect else (used <= 1 + 3 * 40)
    with pytest.raises(hh.ValidationError, match=r"integrator\.relax_from_cut"):
        _qs(1.0, relax_from_cut=-1)
    assert _qs(1.0).relax_from_cut == 0


def test_relaxation_on_the_energy_reaches_the_models_equilibrium(monkeypatch: pytest.MonkeyPatch,
                                                                loaded_die: hh.Simulation) -> None:
    """``relaxation = "energy"`` moves the relaxation along the trial energy's gradient while the committed
    state's walls carry no load the equilibrium resolves, and the increment still ends in the model's
    equilibrium (its residual, not the drive's, is tested). With no window (``ENERGY_WINDOW = -1``) it
    turns to the model's forces at once and is ``"forces"`` bit for bit; from a state that carries load
    the energy is not used. Any other value is refused naming the field."""
    calls = [0]
    plain = QuasiStatic.energy_operation()

    def counted(*args):  # type: ignore[no-untyped-def]
        calls[0] += 1
        return plain(*args)

    monkeypatch.setattr(QuasiStatic, "energy_operation", classmethod(lambda cls: counted))
    params = {"newton_iterations": 2, "newton_every": 50, "max_iterations": 20000}
    ends = {}
    for relaxation, window in (("forces", None), ("energy", None), ("energy", -1)):
        if window is not None:
            monkeypatch.setattr(QuasiStatic, "ENERGY_WINDOW", window)
        calls[0] = 0
        sim = _from_loaded(loaded_die, relaxation=relaxation, **params)
        assert not qsmod._Increment(sim.integrator, sim.problem, 1.0, 0.5).carries_load()
        sim.step()
        assert sim.last_increment.residual <= sim.integrator.tolerance
        assert np.max(residuals(sim.last, sim.problem.reference_force)) <= sim.integrator.tolerance
        ends[relaxation, window] = sim.centers.copy(), sim.last_increment.iterations, calls[0]
    assert ends["forces", None][2] == 0 and ends["energy", None][2] > 10
    assert not np.array_equal(ends["forces", None][0], ends["energy", None][0])
    np.testing.assert_array_equal(ends["forces", None][0], ends["energy", -1][0])
    assert ends["forces", None][1] == ends["energy", -1][1]
    monkeypatch.setattr(QuasiStatic, "ENERGY_WINDOW", 2000)
    jammed = _die(speed=0.1, integrator=_qs(1.0, relaxation="energy", **params))
    for _ in range(40):
        jammed.step()
        if qsmod._Increment(jammed.integrator, jammed.problem, 1.0, 0.5).carries_load():
            break
    assert qsmod._Increment(jammed.integrator, jammed.problem, 1.0, 0.5).carries_load()
    calls[0] = 0
    jammed.step()
    assert calls[0] == 0
    assert jammed.last_increment.residual <= jammed.integrator.tolerance
    assert _qs(1.0).relaxation == "forces"
    with pytest.raises(hh.ValidationError, match=r"integrator\.relaxation.*'forces' or 'energy'"):
        _qs(1.0, relaxation="gradient")


def _record_minimisations(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Patch the minimiser to record, at each call, the attempt's evaluations so far (the list returned)."""
    calls: list[int] = []
    plain = qsmod._Increment.minimise_energy

    def recorded(self: qsmod._Increment, tr: qsmod._Trial) -> qsmod._Trial:
        calls.append(self.evaluations)
        return plain(self, tr)

    monkeypatch.setattr(qsmod._Increment, "minimise_energy", recorded)
    return calls


def test_the_lbfgs_minimiser_starts_by_minimising_the_trial_energy(monkeypatch: pytest.MonkeyPatch,
                                                                  loaded_die: hh.Simulation) -> None:
    """``minimiser = "lbfgs"``: where every law gives its trial energy, nothing without a potential acts
    and the committed walls carry no load, an increment starts with L-BFGS-B on ``U = sum A L psi``
    (lengths held, then updated): it ends in the model's equilibrium (the model's residual is tested)
    in fewer evaluations than without it (the default ``"none"``, which never minimises). Linear
    hardening gives its ``psi`` too; a law without it (the viscoplastic one) and friction do not
    minimise."""
    from hedgehog_plugins.laws.hardening import LinearHardening
    from hedgehog_plugins.laws.viscoplastic import Viscoplastic

    used = _record_minimisations(monkeypatch)
    params = {"newton_iterations": 2, "newton_every": 50, "max_iterations": 20000, "relaxation": "energy"}
    runs = {}
    for minimiser in ("lbfgs", "none"):
        used.clear()
        sim = _from_loaded(loaded_die, minimiser=minimiser, **params)
        sim.step()
        assert np.max(residuals(sim.last, sim.problem.reference_force)) <= sim.integrator.tolerance
        runs[minimiser] = sim.last_increment.iterations, len(used)
    assert runs["lbfgs"][1] == 1 and runs["none"][1] == 0
    assert runs["lbfgs"][0] < runs["none"][0]

    on = {**params, "minimiser": "lbfgs"}
    viscous = _die(speed=0.1, law=Viscoplastic(E=E, yield_stress=SY, viscosity=10.0),
                   integrator=_qs(1.0, **on))
    assert viscous.problem.trial_energy is not None
    assert viscous.problem.trial_energy(viscous.evaluate(viscous.configuration, 1.0), 1.0) is None
    rough = _die(speed=0.1, integrator=_qs(1.0, **on), friction={"particle": 0.3, "wall": 0.2})
    smooth = _die(speed=0.1, integrator=_qs(1.0, **on))
    hard = _die(speed=0.1, law=LinearHardening(E=E, yield_stress=SY, isotropic_modulus=50.0),
                integrator=_qs(1.0, **on))
    for sim in (viscous, rough, smooth, hard):  # the same die and steps (it loads at step 6)
        used.clear()
        for _ in range(8):
            sim.step()
            assert sim.last_increment.residual <= sim.integrator.tolerance
            if used:
                break
        assert bool(used) == (sim is smooth or sim is hard)
    with pytest.raises(hh.ValidationError, match=r"integrator\.minimiser"):
        _qs(1.0, minimiser="bfgs")


def test_the_stalled_minimiser_runs_once_inside_the_energys_relaxation(monkeypatch: pytest.MonkeyPatch,
                                                                      loaded_die: hh.Simulation) -> None:
    """``minimiser = "stalled"``: L-BFGS-B runs once per attempt, from the relaxation's iterate, after
    ``ENERGY_BLOCK_AFTER`` evaluations of the energy's relaxation without a tenfold fall, and not before
    Newton; the increment ends in the model's equilibrium."""
    where = _record_minimisations(monkeypatch)
    monkeypatch.setattr(QuasiStatic, "ENERGY_BLOCK_AFTER", 20)
    params = {"newton_iterations": 2, "newton_every": 50, "max_iterations": 20000, "relaxation": "energy"}
    sim = _from_loaded(loaded_die, minimiser="stalled", **params)
    sim.step()
    assert np.max(residuals(sim.last, sim.problem.reference_force)) <= sim.integrator.tolerance
    assert len(where) == 1 and where[0] > 20 + params["newton_iterations"]


def test_a_run_with_the_minimiser_restarts_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    """``minimiser = "lbfgs"`` keeps no state between increments: 4 increments, a checkpoint, 4 more (which
    minimise) give the positions, lengths and plastic strains of 8 in a row bit for bit; a checkpoint
    without the parameter restores only at its default ``"none"``."""
    from hedgehog.errors import CheckpointError
    from hedgehog.io import checkpoint

    used = _record_minimisations(monkeypatch)

    def lbfgs() -> hh.Simulation:
        return _die(speed=0.1, integrator=_qs(1.0, minimiser="lbfgs", relaxation="energy"))

    whole = lbfgs()
    for _ in range(4):
        whole.step()
    snap = checkpoint.capture(whole)
    for _ in range(4):
        whole.step()
    again = lbfgs()
    checkpoint.restore_snapshot(snap, again)
    used.clear()
    for _ in range(4):
        again.step()
    assert used
    for a, b in ((whole.state.center, again.state.center), (whole.state.rotation, again.state.rotation),
                 (whole.state.length, again.state.length),
                 (whole.state.plastic_strain, again.state.plastic_strain)):
        assert np.array_equal(a, b)
    arrays, meta = snap
    del meta["integrator"]["params"]["minimiser"]
    with pytest.raises(CheckpointError, match="integrator parameters"):
        checkpoint.restore_snapshot((arrays, meta), lbfgs())


def test_an_attempt_the_minimiser_leaves_out_of_equilibrium_is_cut(monkeypatch: pytest.MonkeyPatch,
                                                                   loaded_die: hh.Simulation) -> None:
    """``minimiser = "lbfgs"``: where L-BFGS-B and Newton end out of equilibrium an attempt with a cut
    left ends there (the increment is halved) without relaxing; only the last attempt may relax."""
    calls: dict[str, list[float]] = {"minimise": [], "relax": []}
    plain_min, plain_relax = qsmod._Increment.minimise_energy, qsmod._Increment.relax

    def stuck(self: qsmod._Increment, tr: qsmod._Trial) -> qsmod._Trial:
        calls["minimise"].append(self.dt)
        return tr if self.cut_left else plain_min(self, tr)

    def relax(self: qsmod._Increment, tr: qsmod._Trial, budget: int) -> qsmod._Trial:
        calls["relax"].append(self.dt)
        return plain_relax(self, tr, budget)

    monkeypatch.setattr(qsmod._Increment, "minimise_energy", stuck)
    monkeypatch.setattr(qsmod._Increment, "relax", relax)
    monkeypatch.setattr(qsmod._Increment, "newton", lambda self, tr, budget: tr)
    sim = _from_loaded(loaded_die, minimiser="lbfgs", relaxation="energy", max_cuts=2)
    sim.step()
    assert sim.last_increment.cuts == 2
    assert np.max(residuals(sim.last, sim.problem.reference_force)) <= sim.integrator.tolerance
    dt = sim.integrator.dt
    assert calls["minimise"] == [dt, dt / 2, dt / 4]
    assert calls["relax"] == []  # the attempts at dt and dt / 2 did not relax; the last converged


def test_newton_from_the_iterate_kicks_without_momentum(monkeypatch: pytest.MonkeyPatch,
                                                       loaded_die: hh.Simulation) -> None:
    """``newton_from = "iterate"``: every ``newton_every`` relaxation iterations Newton starts from the
    relaxation's own iterate and the relaxation goes on from Newton's end, in plain steps (its momentum
    unused: two momenta give the same increment bit for bit, where from the average they do not); the
    increment ends in equilibrium. ``"auto"`` is ``"average"`` until ``AUTO_WINDOW`` evaluations pass
    without a tenfold fall, then ``"iterate"``: with no window it is the latter bit for bit, with an
    endless one the former. Any other value is refused naming the field."""
    params = {"newton_iterations": 2, "newton_every": 5, "max_iterations": 20000}
    ends = {}
    runs = [("iterate", 0.0, None), ("iterate", 0.9, None), ("average", 0.0, None), ("average", 0.9, None),
            ("auto", 0.9, -1), ("auto", 0.9, 10**9)]
    for source, m, window in runs:
        if window is not None:
            monkeypatch.setattr(QuasiStatic, "AUTO_WINDOW", window)
        sim = _from_loaded(loaded_die, newton_from=source, momentum=m, **params)
        sim.step()
        inc = sim.last_increment
        assert inc.residual <= sim.integrator.tolerance
        assert np.max(residuals(sim.last, sim.problem.reference_force)) <= sim.integrator.tolerance
        ends[source, m, window] = (sim.centers.copy(), inc.iterations)
    same = [(("iterate", 0.0, None), ("iterate", 0.9, None)), (("iterate", 0.0, None), ("auto", 0.9, -1)),
            (("average", 0.9, None), ("auto", 0.9, 10**9))]
    for a, b in same:
        np.testing.assert_array_equal(ends[a][0], ends[b][0])
        assert ends[a][1] == ends[b][1]
    assert not np.array_equal(ends["average", 0.0, None][0], ends["average", 0.9, None][0])
    allowed = r"integrator\.newton_from.*'average' or 'iterate' or 'auto'"
    with pytest.raises(hh.ValidationError, match=allowed):
        _qs(1.0, newton_from="mean")
