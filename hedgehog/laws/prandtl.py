"""Perfectly plastic spring-friction element, the paper's Prandtl body (MODEL.md section 3)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import attrs
import numba as nb
import numpy as np

from hedgehog.geometry import kernels
from hedgehog.laws import SpikeLaw, State, parameter_field

if TYPE_CHECKING:
    from hedgehog.step import SpikeUpdate


@attrs.frozen
class Prandtl(SpikeLaw):
    """Linear spring in series with a rigid-perfectly-plastic friction slider.

    Return mapping (Simo and Hughes, ch. 1; MODEL.md section 3):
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

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s| <= sigma_y`` with a relative slack of 1e-12 for rounding."""
        return np.abs(stress) <= self.yield_stress * (1.0 + 1e-12)

    def compiled_update(self, n: int) -> CompiledPrandtlUpdate | None:
        """The compiled twin of the update of ``n`` spikes of this law (None if a subclass changes it)."""
        if type(self).stress is not Prandtl.stress or (
                type(self).stored_energy_density is not SpikeLaw.stored_energy_density):
            return None
        arrays = self.broadcast(n)
        return CompiledPrandtlUpdate(modulus=np.ascontiguousarray(arrays["E"]),
                                     yield_stress=np.ascontiguousarray(arrays["yield_stress"]))


@nb.njit(cache=True)
def _prandtl_update(distance: np.ndarray, ref_length: np.ndarray, cross_section: np.ndarray,
                    plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray,
                    modulus: np.ndarray, yield_stress: np.ndarray, rows: np.ndarray, active: np.ndarray
                    ) -> tuple[float, float]:
    """The whole spike update (docs/model.md §2.3) of spikes that all follow :class:`Prandtl`, in one pass.

    The arithmetic of :func:`~hedgehog.geometry.kernels.spike_strains`, :meth:`Prandtl.stress`,
    :func:`~hedgehog.geometry.kernels.merge_law_result`, the default stored energy summed in spike
    order and :func:`~hedgehog.geometry.kernels.finish_spikes`, operation for operation. ``rows``
    (6, S) receives the law strain, new plastic strain, force, strain increment, length and stress;
    returns the plastic work and the stored energy (J per unit depth).
    """
    law_strain, new_eps_p, force, increment, length, stress = rows
    free = np.empty(distance.shape[0], dtype=np.bool_)
    kernels._strains_into(distance, ref_length, plastic_strain, law_strain, active, free)
    energy = 0.0
    for i in range(distance.shape[0]):
        ep = plastic_strain[i]
        if active[i]:
            e = modulus[i]
            trial = e * (law_strain[i] - ep)
            excess = abs(trial) - yield_stress[i]
            if excess > 0:
                sign = np.sign(trial)
                ep = ep + excess / e * sign
                stress[i] = yield_stress[i] * sign
            else:
                stress[i] = trial
            elastic = law_strain[i] - ep
            energy += 0.5 * e * elastic * elastic * cross_section[i] * ref_length[i]
        else:
            stress[i] = 0.0
        new_eps_p[i] = ep
    work = kernels._finish_into(active, distance, law_strain, stress, cross_section, ref_length, new_eps_p,
                                plastic_strain, old_force, old_strain, force, increment, length)
    return work, energy


@attrs.frozen(eq=False)
class CompiledPrandtlUpdate:
    """The compiled twin of the spike update of a group of one :class:`Prandtl` law (per-spike E, sigma_y)."""

    modulus: np.ndarray       #: (S,) E (Pa)
    yield_stress: np.ndarray  #: (S,) sigma_y (Pa)

    def __call__(self, distance: np.ndarray, plastic_strain: np.ndarray, old_force: np.ndarray,
                 old_strain: np.ndarray, ref_length: np.ndarray, cross_section: np.ndarray, dt: float
                 ) -> SpikeUpdate:
        from hedgehog.step import SpikeUpdate

        rows = np.empty((6, len(distance)))
        active = np.empty(len(distance), dtype=np.bool_)
        work, energy = _prandtl_update(distance, ref_length, cross_section, plastic_strain, old_force,
                                       old_strain, self.modulus, self.yield_stress, rows, active)
        return SpikeUpdate(active=active, strain=rows[0], strain_increment=rows[3], force=rows[2],
                           length=rows[4], plastic_strain=rows[1], law_state=({},), plastic_work=work,
                           elastic_energy=energy)
