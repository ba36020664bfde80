"""Two particles head-on, against numbers computed by hand (issue 2, test 5).

Particle 1: a square (spikes at 0, pi/2, pi, 3pi/2, L = 1) at the origin.
Particle 2: the same square turned by pi/4 at c2 = (1.6, 0.2): its left edge is
the vertical line x = 1.6 - cos(pi/4) = 0.892893..., from y = 0.2 - 0.707 to 0.2 + 0.707.
Only spike 0 of particle 1 crosses it (particle 2's spikes at 135 and 225 degrees run
along x + y = 1.8 and x - y = 1.4, which never meet particle 1's edges x + y = 1, x - y = 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hedgehog as hh

E, SY = 10.0, 0.5
A = 2 * math.pi / 4  # default cross-section 2 pi r / n
DT, RT, RR = 0.1, 4.0, 2.0


def test_head_on_contact_by_hand() -> None:
    law = hh.Prandtl(E=E, yield_stress=SY)
    p1 = hh.Particle.regular(4, 1.0, (0.0, 0.0), law)
    p2 = hh.Particle.regular(4, 1.0, (1.6, 0.2), law, rotation=math.pi / 4)
    b = hh.SimulationBuilder().add_particles([p1, p2]).allow_overlaps()
    b.integrator("overdamped_euler", dt=DT, translational_resistance=RT, rotational_resistance=RR)
    sim = b.build()
    sim.step()

    d = 1.6 - math.cos(math.pi / 4)          # 0.8928932188134524
    eps = (1.0 - d) / 1.0                     # 0.1071067811865476
    eps_p = eps - SY / E                      # yielded: 0.0571067811865476
    f = A * SY                                # 0.7853981633974483
    assert sim.spike_force[0] == pytest.approx(f, rel=1e-14)
    assert sim.plastic_strain[0] == pytest.approx(eps_p, rel=1e-13)
    assert sim.spike_length[0] == pytest.approx(d, rel=1e-14)
    assert np.count_nonzero(sim.spike_force) == 1
    assert sim.contact_partner[0] == 1
    np.testing.assert_allclose(sim.state.contact_point[0], [d, 0.0], atol=1e-15)
    np.testing.assert_allclose(sim.plastic_strain[1:], 0.0)

    moment2 = -(0.0 - 0.2) * f                # (X - c2) x F = dx Fy - dy Fx with F = (f, 0)
    np.testing.assert_allclose(sim.last_force, [[-f, 0.0], [f, 0.0]], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(sim.last_moment, [0.0, moment2], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(sim.centers, [[-f / RT * DT, 0.0], [1.6 + f / RT * DT, 0.2]],
                               rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(sim.rotations, [0.0, math.pi / 4 + moment2 / RR * DT], rtol=1e-14)
    assert sim.plastic_work == pytest.approx(1.0 * A * SY * eps_p, rel=1e-13)
    assert sim.elastic_energy == pytest.approx(0.5 * E * A * 1.0 * (SY / E) ** 2, rel=1e-13)
    # Area of particle 1 after the step: the square with one spike shortened to d.
    area1 = 0.5 * (d * 1 + 1 * 1 + 1 * 1 + 1 * d)
    assert sim.area[0] == pytest.approx(area1, rel=1e-14)


def test_the_contact_force_does_work_on_a_closed_loop() -> None:
    """The spike force of docs/model.md §2 is not the gradient of an energy (docs/quasistatic.md 4.5.10).

    The head-on pair with particle 2 turned by ``theta`` about its fixed centre: spike 0 of
    particle 1 (the x axis) crosses particle 2's boundary for every ``theta`` and is yielded
    (strain 0.07-0.40 > sigma_y / E = 0.05), so it pushes with ``f = A sigma_y`` along the x axis,
    at a lever 0.2 from particle 2's centre: ``m_2 = 0.2 f`` whatever ``theta``. A quarter turn of
    the square brings every spike back to a spike's place (all are virgin), a closed loop in
    configuration space, on which the contact does the work ``0.2 f pi / 2``; a conservative force
    would do none. A particle whose indenting spikes' lines miss its centre is driven round.
    """
    law = hh.Prandtl(E=E, yield_stress=SY)
    f = A * SY
    thetas = np.linspace(0.0, math.pi / 2, 33)
    moments = []
    for theta in thetas:
        p1 = hh.Particle.regular(4, 1.0, (0.0, 0.0), law)
        p2 = hh.Particle.regular(4, 1.0, (1.6, 0.2), law, rotation=theta)
        b = hh.SimulationBuilder().add_particles([p1, p2]).allow_overlaps()
        sim = b.integrator("overdamped_euler", dt=DT, translational_resistance=RT,
                           rotational_resistance=RR).build()
        sim.step()
        assert sim.spike_force[0] == pytest.approx(f, rel=1e-14)
        assert sim.contact_partner[0] == 1
        moments.append(sim.last_moment[1])
    moments = np.array(moments)
    np.testing.assert_allclose(moments, 0.2 * f, rtol=1e-13)
    work = float(np.sum(0.5 * (moments[1:] + moments[:-1]) * np.diff(thetas)))
    assert work == pytest.approx(0.2 * f * math.pi / 2, rel=1e-13)
