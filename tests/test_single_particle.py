"""A single particle squeezed between two walls: the spike's ramp, plateau and memory (issue 2, test 2)."""

from __future__ import annotations

import numpy as np
import pytest

import hedgehog as hh

E, SY, L = 100.0, 1.0, 1.0
EPS_Y = SY / E


def squeeze(n_spikes: int, speed: float, steps: int, dt: float = 0.01):
    """Regular particle at the origin, spikes 0 and n/2 pointing at walls that close symmetrically.

    Symmetry keeps the particle at rest, so the vertical spikes' strain is set by the walls alone.
    """
    law = hh.Prandtl(E=E, yield_stress=SY)
    p = hh.Particle.regular(n_spikes, L, (0.0, 0.0), law, rotation=np.pi / 2)
    gap = 1e-3
    b = hh.SimulationBuilder().add_particle(p)
    b.add_wall(hh.Wall((-2, -L - gap), (2, -L - gap), velocity=(0, speed), name="bottom"))
    b.add_wall(hh.Wall((2, L + gap), (-2, L + gap), velocity=(0, -speed), name="top"))
    b.integrator("overdamped_euler", dt=dt, translational_resistance=10.0, rotational_resistance=10.0)
    sim = b.build()
    history = []
    for _ in range(steps):
        y_top = sim.walls.p0[1, 1]  # wall position the step reads
        sim.step()
        history.append((y_top, sim.wall_force[1, 1], sim.wall_force[0, 1]))
    return sim, np.array(history)


def expected_force(d: np.ndarray, area: float) -> np.ndarray:
    """Monotonic loading closed form of one spike indented to length d: E A eps, capped at sigma_y A."""
    eps = np.clip((L - d) / L, 0.0, None)
    return area * np.minimum(E * eps, SY)


@pytest.mark.parametrize("n_spikes", [4, 6])
def test_ramp_with_slope_EA_over_L_then_plateau_at_yield(n_spikes: int) -> None:
    sim, h = squeeze(n_spikes, speed=2e-2, steps=400)
    area = 2 * np.pi * L / n_spikes
    assert np.allclose(sim.centers, 0.0, atol=1e-12)
    d = h[:, 0]
    np.testing.assert_allclose(h[:, 1], expected_force(d, area), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h[:, 2], -expected_force(d, area), rtol=1e-12, atol=1e-12)
    ramp = (d < L) & ((L - d) / L < EPS_Y)
    assert ramp.sum() > 10
    slope = np.polyfit(-d[ramp], h[ramp, 1], 1)[0]
    assert slope == pytest.approx(E * area / L, rel=1e-9)
    plateau = (L - d) / L > EPS_Y
    assert plateau.sum() > 10
    np.testing.assert_allclose(h[plateau, 1], SY * area, rtol=1e-12)


def test_release_keeps_plastically_shortened_shape() -> None:
    sim, _ = squeeze(4, speed=2e-2, steps=300)
    eps_p = sim.plastic_strain.copy()
    vertical = eps_p > 0
    assert vertical.sum() == 2 and eps_p[vertical].min() > 0.03
    sim.walls.velocity[:] = [[0.0, -0.05], [0.0, 0.05]]
    sim.run(1)  # this step still reads the walls where the loading left them
    assert np.all(sim.plastic_strain >= eps_p)
    eps_p = sim.plastic_strain.copy()
    sim.run(200)
    assert np.all(sim.wall_force == 0.0) and np.all(sim.spike_force == 0.0)
    np.testing.assert_array_equal(sim.plastic_strain, eps_p)
    np.testing.assert_array_equal(sim.spike_length, L * (1.0 - eps_p))


def test_unloading_is_elastic_with_slope_EA_over_L() -> None:
    sim, _ = squeeze(4, speed=2e-2, steps=300)
    area = 2 * np.pi * L / 4
    sim.walls.velocity[:] = [[0.0, -1e-2], [0.0, 1e-2]]
    sim.step()  # still reads the last loading position
    eps_p = sim.plastic_strain.max()
    forces, tops = [], []
    for _ in range(120):
        tops.append(sim.walls.p0[1, 1])
        sim.step()
        forces.append(sim.wall_force[1, 1])
    tops, forces = np.array(tops), np.array(forces)
    expected = np.clip(E * area * ((L - tops) / L - eps_p), 0.0, None)
    np.testing.assert_allclose(forces, expected, rtol=1e-9, atol=1e-12)
    assert forces[0] == pytest.approx(SY * area - E * area * 1e-4, rel=1e-9) and forces[-1] == 0.0
