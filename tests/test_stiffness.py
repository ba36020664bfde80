"""The compiled tangent (``hedgehog.stiffness.compiled``) against the numpy reference, bit for bit.

Both give the quasi-static Newton its Jacobian blocks and each particle's contact stiffness; the
compiled twin works over the indented spikes only. The states are a loaded quasi-static die moved
off equilibrium (contacts opening and closing), without and with friction (sticking and slipping
contacts, spikes on the walls), at random perturbations drawn by hypothesis.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog import stiffness
from hedgehog.integrators import quasistatic as qsmod
from hedgehog.integrators.quasistatic import QuasiStatic
from hedgehog.stiffness import compiled


def _die(mu: float) -> hh.Simulation:
    """A 3 x 3 die of stars after 16 quasi-static increments: every particle in contact."""
    rng = np.random.default_rng(3)
    a = 2.5
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    ps = [hh.Particle.random_star(16, 1.0, ((i + 0.5) * a + rng.uniform(-0.05, 0.05),
                                            (j + 0.5) * a + rng.uniform(-0.05, 0.05)), law, seed=rng,
                                  angle_jitter=0.5, length_jitter=0.15)
          for j in range(3) for i in range(3)]
    die = hh.Die(3 * a, 3 * a, punch_velocity=0.1, overhang=0.5)
    b = hh.SimulationBuilder().add_particles(ps).add_die(die)
    if mu:
        b = b.friction(particle=mu, wall=mu)
    sim = b.integrator(QuasiStatic(dt=1.0)).build()
    for _ in range(16):
        sim.step()
    return sim


@functools.cache
def _loaded(mu: float) -> hh.Simulation:
    return _die(mu)


def _trial(sim: hh.Simulation, seed: int, eps: float) -> tuple[qsmod._Increment, qsmod._Trial]:
    inc = qsmod._Increment(sim.integrator, sim.problem, 1.0, 0.5)
    cfg = sim.problem.configuration
    rng = np.random.default_rng(seed)
    return inc, inc.trial(cfg.center + eps * rng.standard_normal(cfg.center.shape),
                          cfg.rotation + eps * rng.standard_normal(cfg.rotation.shape), cfg.length.copy())


def _matrices(split: tuple, n_keep: int, n_drop: int) -> tuple[sp.csc_matrix, sp.csr_matrix]:
    (r, c, v), (rd, cd, vd) = split
    return (sp.csc_matrix((v, (r, c)), shape=(n_keep, n_keep)),
            sp.csr_matrix((vd, (rd, cd)), shape=(n_keep, n_drop)))


@pytest.mark.parametrize("mu", [0.0, 0.3])
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), eps=st.sampled_from([0.0, 1e-4, 1e-3, 5e-3]))
def test_compiled_tangent_equals_the_reference_bit_for_bit(mu: float, seed: int, eps: float) -> None:
    """The same triplets in the same order (kept and dropped blocks), the same assembled matrices, the
    same contact stiffness and the same energy drive (forces, moments, stiffness blocks), to the last
    bit; and the blocks are the full Jacobian's slices."""
    sim = _loaded(mu)
    inc, tr = _trial(sim, seed, eps)
    ev, t = tr.ev, sim.topology
    tangent = sim.problem.tangent(ev, 1.0)
    ref, got = stiffness.jacobian_split(t, ev, tangent), compiled.jacobian_split(t, ev, tangent)
    for block_ref, block_got in zip(ref, got, strict=True):
        for a, b in zip(block_ref, block_got, strict=True):
            np.testing.assert_array_equal(a, b)
    active = ev.active
    n_keep, n_drop = 3 * t.n_particles + int(active.sum()), int((~active).sum())
    keep = np.concatenate([np.arange(3 * t.n_particles), 3 * t.n_particles + np.flatnonzero(active)])
    drop = 3 * t.n_particles + np.flatnonzero(~active)
    full = stiffness.jacobian(t, ev, tangent)[keep]
    j_kk, j_kd = _matrices(got, n_keep, n_drop)
    np.testing.assert_array_equal(j_kk.toarray(), full[:, keep].toarray())
    np.testing.assert_array_equal(j_kd.toarray(), full[:, drop].toarray())
    np.testing.assert_array_equal(compiled.local_stiffness(t, ev, sim.problem.spike_stiffness, inc.floor),
                                  stiffness.local_stiffness(t, ev, sim.problem.spike_stiffness, inc.floor))
    for a, b in zip(compiled.energy_drive(t, ev, sim.problem.spike_stiffness),
                    stiffness.energy_drive(t, ev, sim.problem.spike_stiffness), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_the_states_cover_what_the_tangent_distinguishes(mu: float) -> None:
    """The loaded dies hold spikes on walls and on particles, unloaded and dropped lengths in the
    dropped block, and with friction both sticking and slipping contacts: the equality above is
    checked on every branch of the twin."""
    sim = _loaded(mu)
    _, tr = _trial(sim, 1, 1e-3)
    ev = tr.ev
    on = ev.active
    assert np.any(on & (ev.crossings.wall >= 0)) and np.any(on & (ev.crossings.partner >= 0))
    (_, _, _), (rd, _, _) = compiled.jacobian_split(sim.topology, ev, sim.problem.tangent(ev, 1.0))
    assert len(rd) > 0
    if mu:
        fr = ev.friction
        assert fr is not None
        bound = on & (fr.force != 0.0)
        assert np.any(bound & fr.slip) and np.any(bound & ~fr.slip)


def test_the_integrator_takes_the_same_path_with_either_tangent(monkeypatch: pytest.MonkeyPatch) -> None:
    """Four increments from the loaded die with the compiled and with the numpy tangent: the same
    evaluations and the same state, bit for bit (the twin changes the speed, not the path)."""
    from hedgehog.io import checkpoint

    snapshot = checkpoint.capture(_loaded(0.0))
    out = []
    for name in ("numpy", "compiled"):
        monkeypatch.setattr(qsmod.QuasiStatic, "TANGENT", name)
        sim = _die(0.0)
        checkpoint.restore_snapshot(snapshot, sim)
        counts = []
        for _ in range(4):
            sim.step()
            counts.append(sim.last_increment.iterations)
        out.append((counts, sim.state.center.copy(), sim.state.rotation.copy(), sim.state.length.copy()))
    assert out[0][0] == out[1][0] and sum(out[0][0]) > 4 * 5
    for a, b in zip(out[0][1:], out[1][1:], strict=True):
        np.testing.assert_array_equal(a, b)
