"""Perfectly plastic spring-friction element, the paper's Prandtl body (docs/model.md §3)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import attrs
import numba as nb
import numpy as np

from hedgehog.compiled import BLOCK, pick, twins
from hedgehog.geometry.pool import Pool
from hedgehog.laws import SpikeLaw, State, parameter_field
from hedgehog.laws import kernels as lk

if TYPE_CHECKING:
    from hedgehog.step import SpikeUpdate


@attrs.frozen
class Prandtl(SpikeLaw):
    """Linear spring in series with a rigid-perfectly-plastic friction slider.

    Return mapping (Simo and Hughes, ch. 1; docs/model.md §3):
    ``s_tr = E (eps - eps_p)``; elastic if ``|s_tr| <= sigma_y``, else
    ``eps_p += (|s_tr| - sigma_y) / E * sign(s_tr)`` and ``s = sigma_y sign(s_tr)``.
    """

    E: float | np.ndarray = parameter_field("Pa", "Young's modulus")
    yield_stress: float | np.ndarray = parameter_field("Pa", "yield stress sigma_y")

    parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    positive_parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    units: ClassVar[dict[str, str]] = {"E": "Pa", "yield_stress": "Pa"}

    def initial_state(self, n: int) -> State:
        return {"plastic_strain": np.zeros(n)}

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        eps_p = state["plastic_strain"]
        trial = self.E * (strain - eps_p)
        excess = np.abs(trial) - self.yield_stress
        plastic = excess > 0
        sign = np.sign(trial)
        new_eps_p = np.where(plastic, eps_p + excess / self.E * sign, eps_p)
        s = np.where(plastic, self.yield_stress * sign, trial)
        return s, {**state, "plastic_strain": new_eps_p}

    def trial_energy_density(self, strain: np.ndarray, state: State, dt: float) -> np.ndarray:
        """``psi`` (J/m^3) of the trial from ``state``: ``E x^2 / 2`` up to ``x = sigma_y / E``, then
        ``sigma_y (x - sigma_y / (2 E))``, with ``x = eps - eps_p`` (compression; 0 for ``x <= 0``)."""
        x = np.maximum(strain - state["plastic_strain"], 0.0)
        e, sy = np.asarray(self.E), np.asarray(self.yield_stress)
        return np.where(e * x <= sy, 0.5 * e * x * x, sy * (x - 0.5 * sy / e))

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s| <= sigma_y`` with a relative slack of 1e-12 for rounding."""
        return np.abs(stress) <= self.yield_stress * (1.0 + 1e-12)

    def compiled_update(self, n: int) -> CompiledPrandtlUpdate | None:
        """The compiled twin of the update of ``n`` spikes of this law (None if a subclass changes it)."""
        if type(self).stress is not Prandtl.stress or (
                type(self).stored_energy_density is not SpikeLaw.stored_energy_density):
            return None
        return CompiledPrandtlUpdate(modulus=_per_spike(self.E, n),
                                     yield_stress=_per_spike(self.yield_stress, n))


def _per_spike(value: float | np.ndarray, n: int) -> float | np.ndarray:
    """A parameter for the twin: one float when all ``n`` spikes share it (no memory traffic), else (n,)."""
    a = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,))
    if n == 0 or np.all(a == a[0]):
        return float(a[0]) if n else 1.0
    return np.ascontiguousarray(a)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _prandtl_block(distance: np.ndarray, ref_length: np.ndarray, cross_section: np.ndarray,
                   plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray,
                   modulus: float | np.ndarray, yield_stress: float | np.ndarray, law_strain: np.ndarray,
                   new_eps_p: np.ndarray, force: np.ndarray, increment: np.ndarray, length: np.ndarray,
                   active: np.ndarray, work: np.ndarray, energy: np.ndarray) -> None:
    """One block of :func:`_prandtl_body`, on slices, each spike's work and energy into ``work``, ``energy``.

    Flat selects, no sum in the loop, indices from 0: numba's loop then vectorises (which
    branch a spike takes is unpredictable and both sides are cheap).
    """
    for i in range(distance.shape[0]):
        d = distance[i]
        ln = ref_length[i]
        a = cross_section[i]
        old_ep = plastic_strain[i]
        e = lk.at(modulus, i)
        sy = lk.at(yield_stress, i)
        eps = (ln - d) / ln
        act = (d < np.inf) & (d > -np.inf) & (eps > old_ep)
        eps = eps if act else old_ep
        trial = e * (eps - old_ep)
        excess = abs(trial) - sy
        plastic = act & (excess > 0)
        sign = 1.0 if trial > 0.0 else -1.0  # np.sign wherever it is used (|trial| > sigma_y > 0)
        ep = old_ep + excess / e * sign
        ep = ep if plastic else old_ep
        sig = sy * sign
        sig = sig if plastic else trial
        sig = sig if act else 0.0
        elastic = eps - ep
        en = 0.5 * e * elastic * elastic * a * ln
        energy[i] = en if act else 0.0
        loaded = act & (sig != 0.0)
        pos = 0.0 if sig < 0.0 else sig
        w = a * ln * pos * (ep - old_ep)
        work[i] = w if loaded else 0.0
        f = a * sig
        f = f if sig != sig else 0.0
        fl = a * pos
        f = fl if loaded else f
        inc = eps - old_strain[i]
        inc = inc if old_force[i] > 0.0 else 0.0
        inc = inc if act else 0.0
        free = ln * (1.0 - ep)
        law_strain[i] = eps
        new_eps_p[i] = ep
        force[i] = f
        increment[i] = inc
        length[i] = d if act else free
        active[i] = act


def _prandtl_body(distance: np.ndarray, ref_length: np.ndarray, cross_section: np.ndarray,
                  plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray,
                  modulus: float | np.ndarray, yield_stress: float | np.ndarray, rows: np.ndarray,
                  active: np.ndarray, partial: np.ndarray) -> tuple[float, float]:
    """The whole spike update (docs/model.md §2.3) of spikes that all follow :class:`Prandtl`, in one pass.

    Per spike, the arithmetic of :func:`~hedgehog.laws.kernels.spike_strains`, :meth:`Prandtl.stress`,
    :func:`~hedgehog.laws.kernels.merge_law_result`, the default stored energy and
    :func:`~hedgehog.laws.kernels.finish_spikes`, operation for operation; the work and energy
    sums in the blocked order of :mod:`hedgehog.compiled`. ``modulus`` and ``yield_stress``
    (Pa) are one value or one per spike. ``rows`` (5, S) receives the law strain, new plastic
    strain, force, strain increment and length; ``partial`` (2, blocks) is scratch. Returns
    the plastic work and the stored energy (J per unit depth).
    """
    s = distance.shape[0]
    for b in nb.prange(partial.shape[1]):
        lo = b * BLOCK
        hi = min(s, lo + BLOCK)
        terms = np.empty((2, hi - lo))
        _prandtl_block(distance[lo:hi], ref_length[lo:hi], cross_section[lo:hi], plastic_strain[lo:hi],
                       old_force[lo:hi], old_strain[lo:hi], lk.block_of(modulus, lo, hi),
                       lk.block_of(yield_stress, lo, hi), rows[0, lo:hi], rows[1, lo:hi], rows[2, lo:hi],
                       rows[3, lo:hi], rows[4, lo:hi], active[lo:hi], terms[0], terms[1])
        partial[0, b] = lk.sequential_sum(terms[0])
        partial[1, b] = lk.sequential_sum(terms[1])
    return lk.sequential_sum(partial[0]), lk.sequential_sum(partial[1])


_prandtl_update = twins(_prandtl_body, error_model="numpy")


@attrs.frozen(eq=False)
class CompiledPrandtlUpdate:
    """The compiled twin of the spike update of a group of one :class:`Prandtl` law (per-spike E, sigma_y)."""

    modulus: float | np.ndarray       #: E (Pa): one value for every spike, or (S,)
    yield_stress: float | np.ndarray  #: sigma_y (Pa): one value for every spike, or (S,)
    pool: Pool = attrs.field(factory=Pool, repr=False)  #: the outputs' memory, reused once released

    def __call__(self, distance: np.ndarray, plastic_strain: np.ndarray, old_force: np.ndarray,
                 old_strain: np.ndarray, ref_length: np.ndarray, cross_section: np.ndarray, dt: float
                 ) -> SpikeUpdate:
        from hedgehog.step import SpikeUpdate

        n = len(distance)
        rows = self.pool.take((5, n))
        active = self.pool.take(n, np.bool_)
        partial = np.empty((2, (n + BLOCK - 1) // BLOCK))
        work, energy = pick(_prandtl_update, n)(distance, ref_length, cross_section, plastic_strain,
                                                old_force, old_strain, self.modulus, self.yield_stress, rows,
                                                active, partial)
        return SpikeUpdate(active=active, strain=rows[0], strain_increment=rows[3], force=rows[2],
                           length=rows[4], plastic_strain=rows[1], law_state=({},), plastic_work=work,
                           elastic_energy=energy)
