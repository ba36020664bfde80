"""Spike laws against closed forms (issue 2, test 1; docs/model.md §3; docs/laws.md).

The hysteresis loops of the strain cycle ``0 -> 3 eps_y -> 0 -> -3 eps_y -> 0`` are derived
by hand, leg by leg, as the vertices of a piecewise-linear stress-strain curve: elastic
segments of slope ``E``, plateaus (Prandtl) or hardening segments of slope
``E_t = E (K + H) / (E + K + H)``. The backward-Euler return mapping of a linear law is
exact on every monotone increment, so the computed stress must match to rounding.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hedgehog_plugins.laws import LinearHardening, Viscoplastic

import hedgehog as hh
from hedgehog.errors import ValidationError
from hedgehog.laws import SpikeLaw
from hedgehog.testing.laws import run_path

E, SY = 200.0, 1.0
EY = SY / E


# -- hand-derived loops -------------------------------------------------------------------
def prandtl_legs() -> list[list[tuple[float, float]]]:
    """Vertices (strain, stress) of each leg of the Prandtl cycle.

    Up: elastic to ``eps_y``, plateau ``sigma_y`` to ``3 eps_y`` (``eps_p = 2 eps_y``).
    Down: elastic over ``2 sigma_y``, so tension yield at ``eps = eps_y``, plateau ``-sigma_y``.
    Then the mirror image.
    """
    return [[(0, 0), (EY, SY), (3 * EY, SY)],
            [(3 * EY, SY), (EY, -SY), (0, -SY)],
            [(0, -SY), (-3 * EY, -SY)],
            [(-3 * EY, -SY), (-EY, SY), (0, SY)]]


def isotropic_legs(K: float) -> list[list[tuple[float, float]]]:
    """Isotropic hardening (``H = 0``): the elastic range ``[-R, R]`` grows, ``R = sigma_y + K alpha``.

    Up: yield at ``eps_y``, then slope ``E_t`` to ``s1 = sigma_y + 2 E_t eps_y`` (``R = s1``).
    Down: elastic over ``2 s1`` to ``-s1`` at ``e2 = 3 eps_y - 2 s1 / E`` (> 0 for ``E_t < E/4``),
    then slope ``E_t``: ``s(0) = -s1 - E_t e2``, ``s(-3 eps_y) = s3 = -s1 - E_t (e2 + 3 eps_y)``.
    Back up: elastic, ``s(0) = s3 + 3 sigma_y`` if that stays inside ``[-|s3|, |s3|]``
    (``|s3| >= 1.5 sigma_y``); else yield at ``|s3|`` at ``e4 = -3 eps_y + 2 |s3| / E``, then slope
    ``E_t``: ``s(0) = |s3| - E_t e4``.
    """
    et = E * K / (E + K)
    s1 = SY + 2 * et * EY
    e2 = 3 * EY - 2 * s1 / E
    s3 = -s1 - et * (e2 + 3 * EY)
    assert e2 > 0, "parameters outside the regime of this closed form (needs K < E / 3)"
    if abs(s3) >= 1.5 * SY:
        last = [(-3 * EY, s3), (0, s3 + 3 * SY)]
    else:
        e4 = -3 * EY + 2 * abs(s3) / E
        last = [(-3 * EY, s3), (e4, abs(s3)), (0, abs(s3) - et * e4)]
    return [[(0, 0), (EY, SY), (3 * EY, s1)],
            [(3 * EY, s1), (e2, -s1), (0, -s1 - et * e2)],
            [(0, -s1 - et * e2), (-3 * EY, s3)],
            last]


def kinematic_legs(H: float) -> list[list[tuple[float, float]]]:
    """Kinematic hardening (``K = 0``): the elastic range ``[q - sigma_y, q + sigma_y]`` moves.

    Up: slope ``E_t`` after ``eps_y`` to ``s1 = sigma_y + 2 E_t eps_y``, back stress ``s1 - sigma_y``.
    Down: the Bauschinger effect, reverse yield after ``2 sigma_y`` at ``s1 - 2 sigma_y``, at
    ``eps = eps_y``; then slope ``E_t``: ``s(0) = s1 - 2 sigma_y - E_t eps_y``, ``s(-3 eps_y) = -s1``.
    Back up: the mirror image.
    """
    et = E * H / (E + H)
    s1 = SY + 2 * et * EY
    return [[(0, 0), (EY, SY), (3 * EY, s1)],
            [(3 * EY, s1), (EY, s1 - 2 * SY), (0, s1 - 2 * SY - et * EY)],
            [(0, s1 - 2 * SY - et * EY), (-3 * EY, -s1)],
            [(-3 * EY, -s1), (-EY, -s1 + 2 * SY), (0, -s1 + 2 * SY + et * EY)]]


def cycle(per_leg: int = 48) -> tuple[np.ndarray, list[slice]]:
    """The strain path 0 -> 3 eps_y -> 0 -> -3 eps_y -> 0 in ``per_leg`` steps per leg, and the legs."""
    ends = [(0, 3 * EY), (3 * EY, 0), (0, -3 * EY), (-3 * EY, 0)]
    path = np.concatenate([np.linspace(a, b, per_leg + 1)[1:] for a, b in ends])
    return path, [slice(k * per_leg, (k + 1) * per_leg) for k in range(4)]


def expected_stress(legs: list[list[tuple[float, float]]], path: np.ndarray, slices: list[slice]
                    ) -> np.ndarray:
    out = np.empty_like(path)
    for leg, sl in zip(legs, slices, strict=True):
        x, y = np.array(leg, dtype=float).T
        order = np.argsort(x)
        out[sl] = np.interp(path[sl], x[order], y[order])
    return out


def drive(law: SpikeLaw, path: np.ndarray, dt: float = 1e-3) -> tuple[np.ndarray, list[dict]]:
    steps = run_path(law, path[:, None], dt)
    return np.array([s.stress[0] for s in steps]), [s.after for s in steps]


@pytest.mark.parametrize("per_leg", [12, 48, 301])
def test_prandtl_cycle_matches_closed_form(per_leg: int) -> None:
    path, legs = cycle(per_leg)
    s, states = drive(hh.Prandtl(E=E, yield_stress=SY), path)
    np.testing.assert_allclose(s, expected_stress(prandtl_legs(), path, legs), rtol=0, atol=1e-12)
    assert states[-1]["plastic_strain"][0] == pytest.approx(-EY, abs=1e-15)


@pytest.mark.parametrize("K", [10.0, 50.0])
def test_isotropic_hardening_cycle_matches_closed_form(K: float) -> None:
    path, legs = cycle(48)
    s, states = drive(LinearHardening(E=E, yield_stress=SY, isotropic_modulus=K), path)
    np.testing.assert_allclose(s, expected_stress(isotropic_legs(K), path, legs), rtol=0, atol=1e-12)
    assert np.all(states[-1]["back_stress"] == 0.0)


def test_isotropic_hand_numbers() -> None:
    """E = 200, sigma_y = 1, K = 50: E_t = 40, peaks 1.4, -1.44 at zero strain, -2.04, then 0.96."""
    path = np.array([3 * EY, 0.0, -3 * EY, 0.0])
    s, states = drive(LinearHardening(E=E, yield_stress=SY, isotropic_modulus=50.0), path)
    np.testing.assert_allclose(s, [1.4, -1.44, -2.04, 0.96], atol=1e-12)
    np.testing.assert_allclose(states[0]["alpha"], [0.008], atol=1e-15)


def test_trial_energy_hand_numbers() -> None:
    """The area under the trial's stress-strain curve from eps_p (J/m^3). E = 200, sigma_y = 1: Prandtl
    at 3 eps_y: 1/400 + 2/200 = 0.0125; K = 50 (E_t = 40): 0.0125 + 40 (0.01)^2 / 2 = 0.0145; after
    the kinematic peak 1.4 (H = 50, q = 0.4, eps_p = 0.008): at eps = 0.012 (elastic, 0.8 Pa) 0.8^2 / 400
    = 0.0016, at eps = 0.020 (yield at 1.4 Pa, then slope E_t = 40 to 1.6 Pa) 0.0049 + 0.0075 = 0.0124,
    and below eps_p (a free spike) 0."""
    virgin = {"plastic_strain": np.zeros(1), "alpha": np.zeros(1), "back_stress": np.zeros(1)}
    eps = np.array([3 * EY])
    assert hh.Prandtl(E=E, yield_stress=SY).trial_energy_density(eps, virgin, 1.0)[0] == pytest.approx(0.0125)
    iso = LinearHardening(E=E, yield_stress=SY, isotropic_modulus=50.0)
    assert iso.trial_energy_density(eps, virgin, 1.0)[0] == pytest.approx(0.0145, rel=1e-12)
    kin = LinearHardening(E=E, yield_stress=SY, kinematic_modulus=50.0)
    _, states = drive(kin, np.array([3 * EY]))
    after = states[0]
    assert after["back_stress"][0] == pytest.approx(0.4)
    assert after["plastic_strain"][0] == pytest.approx(0.008)
    three = {k: np.repeat(v, 3) for k, v in after.items()}
    psi = kin.trial_energy_density(np.array([0.012, 0.020, 0.005]), three, 1.0)
    np.testing.assert_allclose(psi, [0.0016, 0.0124, 0.0], rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("H", [10.0, 50.0, 600.0])
def test_kinematic_hardening_cycle_matches_closed_form(H: float) -> None:
    path, legs = cycle(48)
    s, states = drive(LinearHardening(E=E, yield_stress=SY, kinematic_modulus=H), path)
    np.testing.assert_allclose(s, expected_stress(kinematic_legs(H), path, legs), rtol=0, atol=1e-12)
    for st in states:
        assert st["back_stress"][0] == pytest.approx(H * st["plastic_strain"][0], abs=1e-12)


def test_kinematic_hand_numbers() -> None:
    """E = 200, sigma_y = 1, H = 50: 1.4 at the peak, reverse yield at -0.6 (Bauschinger: 2 sigma_y
    below the peak), -0.8 at zero strain, -1.4, then yield at +0.6 and 0.8."""
    path = np.array([3 * EY, EY, 0.0, -3 * EY, -EY, 0.0])
    s, _ = drive(LinearHardening(E=E, yield_stress=SY, kinematic_modulus=50.0), path)
    np.testing.assert_allclose(s, [1.4, -0.6, -0.8, -1.4, 0.6, 0.8], atol=1e-12)


def test_hardening_without_moduli_is_prandtl() -> None:
    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(0, EY, (200, 3)), axis=0)
    a = run_path(LinearHardening(E=E, yield_stress=SY), path, 1e-3)
    b = run_path(hh.Prandtl(E=E, yield_stress=SY), path, 1e-3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x.stress, y.stress, atol=1e-12)
        np.testing.assert_allclose(x.after["plastic_strain"], y.after["plastic_strain"], atol=1e-15)


# -- per-spike parameters -----------------------------------------------------------------
def test_per_spike_arrays_equal_separate_scalar_laws() -> None:
    rng = np.random.default_rng(7)
    params = [dict(E=200.0, yield_stress=1.0, isotropic_modulus=0.0, kinematic_modulus=50.0),
              dict(E=50.0, yield_stress=2.0, isotropic_modulus=20.0, kinematic_modulus=0.0),
              dict(E=120.0, yield_stress=0.5, isotropic_modulus=5.0, kinematic_modulus=5.0)]
    path = np.cumsum(rng.normal(0, 0.01, (120, 3)), axis=0)
    arrays = LinearHardening(**{k: np.array([p[k] for p in params]) for k in params[0]})
    together = run_path(arrays, path, 1e-3)
    grouped = run_path(LinearHardening.concatenate([LinearHardening(**p) for p in params], [1, 1, 1]),
                       path, 1e-3)
    for i, p in enumerate(params):
        alone = run_path(LinearHardening(**p), path[:, i:i + 1], 1e-3)
        for a, g, b in zip(together, grouped, alone, strict=True):
            assert a.stress[i] == b.stress[0] == g.stress[i]
            for key in b.after:
                assert a.after[key][i] == b.after[key][0] == g.after[key][i]


def test_viscoplastic_per_spike_arrays_equal_separate_scalar_laws() -> None:
    params = [(100.0, 1.0, 0.0), (100.0, 1.0, 0.5), (30.0, 2.0, 3.0)]
    path = np.linspace(0, 0.2, 50)[:, None] * np.ones(3)
    law = Viscoplastic(E=np.array([p[0] for p in params]), yield_stress=np.array([p[1] for p in params]),
                       viscosity=np.array([p[2] for p in params]))
    together = run_path(law, path, 0.01)
    for i, (e, sy, eta) in enumerate(params):
        alone = run_path(Viscoplastic(E=e, yield_stress=sy, viscosity=eta), path[:, i:i + 1], 0.01)
        assert [a.stress[i] for a in together] == [b.stress[0] for b in alone]


# -- viscoplasticity ----------------------------------------------------------------------
@pytest.mark.parametrize(("eta", "dt"), [(0.5, 1e-3), (2.0, 0.05), (1e-4, 1e-2)])
def test_viscoplastic_relaxation_is_the_backward_euler_geometric_sequence(eta: float, dt: float) -> None:
    """Strain jumps to ``3 eps_y`` and is held: ``s_n - sigma_y = 2 sigma_y r^n`` with
    ``r = (eta/dt) / (E + eta/dt)`` (the jump's trial stress is ``3 sigma_y``)."""
    n = np.arange(1, 201)
    s, states = drive(Viscoplastic(E=E, yield_stress=SY, viscosity=eta), np.full(200, 3 * EY), dt)
    r = (eta / dt) / (E + eta / dt)
    np.testing.assert_allclose(s, SY + 2 * SY * r**n, rtol=1e-12)
    eps_p = np.array([st["plastic_strain"][0] for st in states])
    np.testing.assert_allclose(eps_p, 3 * EY - s / E, rtol=1e-12)


def test_viscoplastic_relaxation_tends_to_the_continuous_exponential() -> None:
    """As ``dt -> 0`` at fixed time ``t``, backward Euler tends to ``sigma_y + 2 sigma_y exp(-E t / eta)``,
    with an error of first order in ``dt``."""
    eta, t = 0.5, 5e-3          # relaxation time eta / E = 2.5 ms
    exact = SY + 2 * SY * math.exp(-E * t / eta)
    errors = []
    for n in (10, 100, 1000):
        s, _ = drive(Viscoplastic(E=E, yield_stress=SY, viscosity=eta), np.full(n, 3 * EY), t / n)
        errors.append(abs(s[-1] - exact))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3 * (exact - SY)
    assert errors[1] / errors[2] == pytest.approx(10.0, rel=0.05)


def test_viscoplastic_tends_to_prandtl() -> None:
    path, _ = cycle(48)
    dt = 1e-3
    prandtl, _ = drive(hh.Prandtl(E=E, yield_stress=SY), path, dt)
    errors = []
    for eta in (1.0, 1e-1, 1e-2, 1e-3, 1e-4):
        s, _ = drive(Viscoplastic(E=E, yield_stress=SY, viscosity=eta), path, dt)
        errors.append(float(np.max(np.abs(s - prandtl))))
    assert all(a > b for a, b in itertools.pairwise(errors))
    rate = 3 * EY / 48 / dt                    # strain rate of the cycle (1/s)
    assert errors[-1] <= 1e-4 * rate * 1.001   # over-stress is bounded by eta * rate
    s0, _ = drive(Viscoplastic(E=E, yield_stress=SY, viscosity=0.0), path, dt)
    np.testing.assert_allclose(s0, prandtl, atol=1e-12)


def test_viscoplastic_overstress_bounded_by_eta_times_rate() -> None:
    eta, dt, rate = 0.3, 1e-3, 2.0
    path = rate * dt * np.arange(1, 400)
    s, _ = drive(Viscoplastic(E=E, yield_stress=SY, viscosity=eta), path, dt)
    plastic = path > EY
    assert np.all(s[plastic] <= SY + eta * rate * (1 + 1e-12))
    assert s[-1] == pytest.approx(SY + eta * rate, rel=1e-6)   # steady over-stress eta * rate


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.inf, math.nan])
def test_viscoplastic_rejects_bad_dt(dt: float) -> None:
    law = Viscoplastic(E=E, yield_stress=SY, viscosity=1.0)
    with pytest.raises(ValidationError, match="dt"):
        law.stress(np.zeros(2), law.initial_state(2), dt)


def test_viscoplastic_free_spikes_do_not_relax() -> None:
    """At zero stress ``|0| - sigma_y < 0``: no over-stress, no flow; ``relax`` is the inherited identity."""
    assert Viscoplastic.relax is SpikeLaw.relax
    law = Viscoplastic(E=E, yield_stress=SY, viscosity=1.0)
    _, st = law.stress(np.array([10 * EY]), law.initial_state(1), 1e-3)
    s, st2 = law.stress(st["plastic_strain"].copy(), st, 1e-3)
    assert s[0] == 0.0 and st2["plastic_strain"][0] == st["plastic_strain"][0]


# -- relax of kinematic hardening ----------------------------------------------------------
def test_kinematic_relax_returns_to_zero_stress_yield_surface() -> None:
    """``|q| > sigma_y + K alpha`` makes zero stress inadmissible; relax flows in reverse by
    ``dgamma = (|q| - sigma_y - K alpha) / (K + H)``; admissible states are left alone."""
    K, H = 10.0, 90.0
    law = LinearHardening(E=E, yield_stress=SY, isotropic_modulus=K, kinematic_modulus=H)
    state = {"plastic_strain": np.array([0.05, 0.05]), "alpha": np.array([0.05, 0.001]),
             "back_stress": np.array([4.5, 0.09])}
    out = law.relax(state, 1e-3)
    dgamma = (4.5 - SY - K * 0.05) / (K + H)
    np.testing.assert_allclose(out["alpha"], [0.05 + dgamma, 0.001])
    np.testing.assert_allclose(out["plastic_strain"], [0.05 - dgamma, 0.05])
    np.testing.assert_allclose(out["back_stress"], [4.5 - H * dgamma, 0.09])
    assert abs(out["back_stress"][0]) == pytest.approx(SY + K * out["alpha"][0])
    assert state["alpha"][0] == 0.05


def test_plastic_work_of_kinematic_reverse_yield_is_negative_but_dissipation_is_not() -> None:
    """With ``q = H alpha > sigma_y`` the reverse yield stress ``q - sigma_y`` is compressive: there
    ``s d(eps_p) < 0`` (hardening energy returned), while ``sigma_y dgamma >= 0``."""
    law = LinearHardening(E=E, yield_stress=SY, kinematic_modulus=600.0)
    steps = run_path(law, np.array([[20 * EY], [10 * EY]]), 1e-3)
    back = steps[1]
    work = back.stress * (back.after["plastic_strain"] - back.before["plastic_strain"])
    assert back.stress[0] > 0 and work[0] < 0
    assert law.dissipation_density(back.stress, back.before, back.after)[0] > 0


# -- energies -----------------------------------------------------------------------------
def shoelace(x: np.ndarray, y: np.ndarray) -> float:
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_prandtl_plastic_work_over_closed_cycle_equals_loop_area() -> None:
    """After the first cycle the loop between -3 eps_y and 3 eps_y closes: a parallelogram of
    height 2 sigma_y and plateau length 4 eps_y, area 8 sigma_y eps_y = sum of s d(eps_p)."""
    per = 60
    warm = np.concatenate([np.linspace(0, 3 * EY, per + 1)[1:],
                           np.linspace(3 * EY, -3 * EY, 2 * per + 1)[1:]])
    loop = np.concatenate([np.linspace(-3 * EY, 3 * EY, 2 * per + 1)[1:],
                           np.linspace(3 * EY, -3 * EY, 2 * per + 1)[1:]])
    steps = run_path(hh.Prandtl(E=E, yield_stress=SY), np.concatenate([warm, loop])[:, None], 1e-3)
    closed = steps[len(warm):]
    work = sum(float(s.stress[0] * (s.after["plastic_strain"][0] - s.before["plastic_strain"][0]))
               for s in closed)
    stress = np.array([s.stress[0] for s in closed])
    assert closed[-1].after["plastic_strain"][0] == pytest.approx(closed[0].before["plastic_strain"][0])
    assert work == pytest.approx(8 * SY * EY, rel=1e-12)
    assert shoelace(loop, stress) == pytest.approx(8 * SY * EY, rel=1e-12)


def test_kinematic_dissipation_over_closed_cycle_equals_loop_area() -> None:
    """Kinematic loop between -+3 eps_y: its four vertices are (-3 eps_y, -s1), (-eps_y, 2 sigma_y - s1),
    (3 eps_y, s1), (eps_y, s1 - 2 sigma_y); the dissipation ``sum sigma_y dgamma`` equals its area."""
    H = 50.0
    law = LinearHardening(E=E, yield_stress=SY, kinematic_modulus=H)
    s1 = SY + 2 * E * H / (E + H) * EY
    per = 60
    warm = np.concatenate([np.linspace(0, 3 * EY, per + 1)[1:],
                           np.linspace(3 * EY, -3 * EY, 2 * per + 1)[1:]])
    loop = np.concatenate([np.linspace(-3 * EY, 3 * EY, 2 * per + 1)[1:],
                           np.linspace(3 * EY, -3 * EY, 2 * per + 1)[1:]])
    steps = run_path(law, np.concatenate([warm, loop])[:, None], 1e-3)[len(warm):]
    dissipated = sum(float(law.dissipation_density(s.stress, s.before, s.after)[0]) for s in steps)
    area = shoelace(np.array([-3 * EY, -EY, 3 * EY, EY]), np.array([-s1, 2 * SY - s1, s1, s1 - 2 * SY]))
    assert dissipated == pytest.approx(area, rel=1e-10)
    assert area == pytest.approx(2 * SY * (6 * EY - 2 * s1 / E), rel=1e-12)


# -- validation and registration ----------------------------------------------------------
@pytest.mark.parametrize(("cls", "field", "kwargs"), [
    (LinearHardening, "isotropic_modulus", dict(E=1.0, yield_stress=1.0, isotropic_modulus=-1.0)),
    (LinearHardening, "kinematic_modulus", dict(E=1.0, yield_stress=1.0, kinematic_modulus=math.nan)),
    (LinearHardening, "E", dict(E=0.0, yield_stress=1.0)),
    (Viscoplastic, "viscosity", dict(E=1.0, yield_stress=1.0, viscosity=-0.1)),
    (Viscoplastic, "yield_stress", dict(E=1.0, yield_stress=np.array([1.0, -1.0]), viscosity=0.0)),
])
def test_parameters_are_validated(cls: type[SpikeLaw], field: str, kwargs: dict) -> None:
    with pytest.raises(ValidationError, match=field):
        cls(**kwargs).validate()


def test_laws_resolve_by_entry_point_name() -> None:
    from hedgehog import registry

    law = registry.create("spike_law", "linear_hardening", E=1.0, yield_stress=1.0, kinematic_modulus=2.0)
    assert isinstance(law, LinearHardening)
    assert isinstance(registry.create("spike_law", "viscoplastic", E=1.0, yield_stress=1.0, viscosity=0.1),
                      Viscoplastic)


# -- inside the engine ----------------------------------------------------------------------
A = 2 * math.pi / 4                          # default cross-section of a regular 4-gon of radius 1


def squeeze(law: SpikeLaw, *, v: float = 0.05, dt: float = 2e-3, steps: int = 1000
            ) -> tuple[hh.Simulation, np.ndarray, np.ndarray]:
    """A regular 4-gon (radius 1, spikes along +-x, +-y) between a fixed bottom wall and a top wall
    moving down at ``v`` (m/s); returns the simulation and the per-step strain and force arrays."""
    p = hh.Particle.regular(4, 1.0, (0.0, 0.0), law)
    b = hh.SimulationBuilder().add_particle(p)
    b.add_wall(hh.Wall((-2.0, -1.001), (2.0, -1.001), name="bottom"))
    b.add_wall(hh.Wall((2.0, 1.001), (-2.0, 1.001), velocity=(0.0, -v), name="top"))
    b.integrator("overdamped_euler", dt=dt, translational_resistance=10.0, rotational_resistance=10.0)
    sim = b.build()
    strains, forces = [], []
    for _ in range(steps):
        sim.step()
        strains.append(sim.state.strain.copy())
        forces.append(sim.spike_force.copy())
    return sim, np.array(strains), np.array(forces)


ENGINE_LAWS = {
    "prandtl": hh.Prandtl(E=100.0, yield_stress=1.0),
    "isotropic": LinearHardening(E=100.0, yield_stress=1.0, isotropic_modulus=20.0),
    "kinematic": LinearHardening(E=100.0, yield_stress=1.0, kinematic_modulus=20.0),
    "viscoplastic": Viscoplastic(E=100.0, yield_stress=1.0, viscosity=2.0),
}


@pytest.mark.parametrize("name", list(ENGINE_LAWS))
def test_each_law_runs_in_the_engine(name: str) -> None:
    """The engine's spike forces are ``A s`` with ``s`` the law replayed on the engine's strains,
    and reach the law's stress level: the plateau ``A sigma_y`` (Prandtl), ``A (sigma_y + E_t
    (eps - eps_y))`` (hardening, monotone loading), ``A sigma_y < f <= A (sigma_y + eta eps_rate)``."""
    law = ENGINE_LAWS[name]
    dt = 2e-3
    sim, strain, force = squeeze(law, dt=dt)
    vertical = [1, 3]
    assert np.all(force[:, [0, 2]] == 0.0)
    replay = run_path(law, strain, dt)
    np.testing.assert_allclose(force, A * np.maximum([s.stress for s in replay], 0.0), rtol=1e-12, atol=0)
    eps = strain[:, vertical]
    assert np.all(np.diff(eps, axis=0) >= -1e-15), "the closed forms below assume monotone loading"
    ey = 1.0 / 100.0
    plastic = eps > ey * 1.01
    assert plastic[-1, 0], "the top spike must have yielded"
    f = force[:, vertical]
    if name == "prandtl":
        np.testing.assert_allclose(f[plastic], A * 1.0, rtol=1e-12)
    elif name in ("isotropic", "kinematic"):
        et = 100.0 * 20.0 / 120.0
        expect = np.where(eps > ey, A * (1.0 + et * (eps - ey)), A * 100.0 * eps)
        np.testing.assert_allclose(f, expect, rtol=1e-12, atol=1e-14)
    else:
        rate = np.max(np.diff(eps, axis=0)) / dt
        assert np.all(f[plastic] > A * 1.0)
        assert np.all(f[plastic] <= A * (1.0 + 2.0 * rate) * (1 + 1e-12))
    np.testing.assert_allclose(sim.plastic_strain[vertical], eps[-1] - f[-1] / (A * 100.0), rtol=1e-10)
    assert sim.wall_force[1, 1] == pytest.approx(f[-1, 0])


def test_kinematic_spike_released_in_one_step_relaxes_to_an_admissible_free_state() -> None:
    """Squeezed past ``q > sigma_y`` and then freed in one step (the wall jumps away), the top spike
    is free: ``relax`` performs the reverse yield at zero stress it skipped, and its length is the
    new stress-free length ``L (1 - eps_p)``."""
    law = LinearHardening(E=100.0, yield_stress=1.0, kinematic_modulus=2000.0)
    sim, _, _ = squeeze(law, steps=600)
    sim.walls.velocity[1] = (0.0, 10.0 / sim.dt)   # the punch leaves at the end of the next step
    sim.step()
    assert sim.spike_force[1] > 0.0
    before = sim.law_state(0)
    assert before["back_stress"][1] > 1.0          # zero stress would be inadmissible for the top spike
    assert not law.admissible(np.zeros(1), {k: v[1:2] for k, v in before.items()})[0]
    sim.step()
    after = sim.law_state(0)
    assert sim.spike_force[1] == 0.0 and sim.contact_wall[1] == -1
    expected = law.relax({k: v[1:2] for k, v in before.items()}, sim.dt)
    for key in after:
        assert after[key][1] == pytest.approx(expected[key][0], rel=1e-12)
    assert law.admissible(np.zeros(4), after)[1]
    assert after["plastic_strain"][1] < before["plastic_strain"][1]
    assert sim.spike_length[1] == pytest.approx(1.0 * (1.0 - after["plastic_strain"][1]), rel=1e-12)
