"""The paper's central claim: the plastic shortening stays with the particle (issue 2, test 3).

A is deformed against B, B is taken away, then C approaches: the contact with C
starts from A's deformed shape, so the force begins only once C's edge has
closed the plastic gap ``L eps_p``.
"""

from __future__ import annotations

import numpy as np
import pytest

import hedgehog as hh

E, SY, L = 100.0, 1.0, 1.0
N = 8
AREA = 2 * np.pi * L / N
HALF_WIDTH = L * np.cos(np.pi / N)  # centre-to-edge distance of a regular 8-gon turned by pi/8


def scene() -> hh.Simulation:
    """A soft octagon at the origin with a tip at +x; rigid-ish octagons B and C far away on its right,
    turned so that a flat edge faces A. Huge resistances: particles move only when placed by hand."""
    soft = hh.Prandtl(E=E, yield_stress=SY)
    hard = hh.Prandtl(E=1e6, yield_stress=1e6)
    a = hh.Particle.regular(N, L, (0.0, 0.0), soft)
    b = hh.Particle.regular(N, L, (10.0, 0.0), hard, rotation=np.pi / N)
    c = hh.Particle.regular(N, L, (20.0, 0.0), hard, rotation=np.pi / N)
    builder = hh.SimulationBuilder().add_particles([a, b, c])
    builder.integrator("overdamped_euler", dt=1.0, translational_resistance=1e20,
                       rotational_resistance=1e20)
    return builder.build()


def face_at(sim: hh.Simulation, who: int, d: float) -> None:
    """Place particle ``who`` so that its flat edge is at distance d from A's centre, on +x."""
    sim.state.center[who] = (d + HALF_WIDTH, 0.0)


def force_on_tip(sim: hh.Simulation) -> float:
    return float(sim.spike_force[0])


def test_contact_with_a_new_partner_starts_from_the_deformed_shape() -> None:
    sim = scene()
    for d in np.linspace(1.0, 0.95, 26):  # press B into A's tip: strain 5 %, yield at 1 %
        face_at(sim, 1, d)
        sim.step()
    eps_p = float(sim.plastic_strain[0])
    assert eps_p == pytest.approx(0.05 - SY / E, rel=1e-6)
    assert force_on_tip(sim) == pytest.approx(SY * AREA, rel=1e-9)
    sim.state.center[1] = (50.0, 0.0)  # B leaves
    sim.step()
    assert force_on_tip(sim) == 0.0
    free = L * (1 - eps_p)
    assert sim.spike_length[0] == pytest.approx(free, rel=1e-12)

    # C approaches: inside the plastic gap (free < d < L) the probe crosses but no force arises.
    for d in np.linspace(0.999, free + 1e-6, 20):
        face_at(sim, 2, d)
        sim.step()
        assert force_on_tip(sim) == 0.0
        assert sim.spike_length[0] == pytest.approx(free, rel=1e-12)
        assert sim.plastic_strain[0] == eps_p
    # Past the gap the force is elastic from the deformed shape: E A ((L - d)/L - eps_p).
    for d in (free - 1e-3, free - 5e-3):
        face_at(sim, 2, d)
        sim.step()
        assert force_on_tip(sim) == pytest.approx(E * AREA * ((L - d) / L - eps_p), rel=1e-9)
        assert sim.contact_partner[0] == 2


def test_a_pristine_particle_would_have_felt_c_inside_that_gap() -> None:
    sim = scene()
    d = 0.995  # inside the gap the deformed A showed no force
    face_at(sim, 2, d)
    sim.step()
    assert force_on_tip(sim) == pytest.approx(E * AREA * (L - d) / L, rel=1e-9)
