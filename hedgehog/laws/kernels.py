"""Compiled per-spike bookkeeping of the spike update, docs/model.md §2 step 3 (both backends use it).

Strains from the crossing distances, merging a law's result into the indented spikes, the
stored energy and the forces, increments, lengths and plastic work. Every kernel is
elementwise over spikes, so it runs serially or over blocks of spikes in parallel with the
same result; the energy and work sums follow :mod:`hedgehog.compiled` (blocks of
``BLOCK`` spikes in spike order, then the blocks in order).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from hedgehog.compiled import BLOCK, pick, twins


def at(value: float | np.ndarray, i: int) -> float:
    """``value[i]`` for a per-spike array, ``value`` for one number (compiled code only)."""
    raise NotImplementedError("compiled code only")


@overload(at, inline="always")
def _at(value, i):
    if isinstance(value, types.Float | types.Integer):
        return lambda value, i: value
    return lambda value, i: value[i]


def block_of(value: float | np.ndarray, lo: int, hi: int) -> float | np.ndarray:
    """``value[lo:hi]`` for a per-spike array, ``value`` for one number (compiled code only)."""
    raise NotImplementedError("compiled code only")


@overload(block_of, inline="always")
def _block_of(value, lo, hi):
    if isinstance(value, types.Float | types.Integer):
        return lambda value, lo, hi: value
    return lambda value, lo, hi: value[lo:hi]


@nb.njit(cache=True)
def sequential_sum(values: np.ndarray) -> float:
    """``values[0] + values[1] + ...`` from 0.0, left to right (the order every blocked sum uses)."""
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i]
    return total


def _n_blocks(s: int) -> int:
    return (s + BLOCK - 1) // BLOCK


@nb.njit(cache=True, inline="always")
def _strain(d: float, ln: float, ep: float) -> tuple[float, bool, bool]:
    """Law strain, indented and free flags of one spike: ``eps = (L - d) / L`` where ``eps > eps_p``."""
    if np.isfinite(d):
        eps = (ln - d) / ln
        if eps > ep:
            return eps, True, False
        return ep, False, False
    return ep, False, True


def _strains_body(distance: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                  law_strain: np.ndarray, active: np.ndarray, free: np.ndarray) -> None:
    for i in nb.prange(distance.shape[0]):
        law_strain[i], active[i], free[i] = _strain(distance[i], ref_length[i], plastic_strain[i])


_strains = twins(_strains_body)


def spike_strains(distance: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Law strain (``eps`` where indented, else ``eps_p``), indented and free masks of every spike."""
    s = distance.shape[0]
    law_strain = np.empty(s)
    active = np.empty(s, dtype=np.bool_)
    free = np.empty(s, dtype=np.bool_)
    pick(_strains, s)(distance, ref_length, plastic_strain, law_strain, active, free)
    return law_strain, active, free


def _merge_body(active: np.ndarray, sig: np.ndarray, new_plastic_strain: np.ndarray,
                stress: np.ndarray, plastic_strain: np.ndarray) -> None:
    for i in nb.prange(active.shape[0]):
        if active[i]:
            stress[i] = sig[i]
            plastic_strain[i] = new_plastic_strain[i]
        else:
            stress[i] = 0.0


_merge = twins(_merge_body)


def merge_law_result(active: np.ndarray, sig: np.ndarray, new_plastic_strain: np.ndarray,
                     stress: np.ndarray, plastic_strain: np.ndarray) -> None:
    """In place: ``stress = sig`` and ``plastic_strain = new`` where indented; 0 and unchanged elsewhere."""
    pick(_merge, len(active))(active, sig, new_plastic_strain, stress, plastic_strain)


def _energy_body(active: np.ndarray, density: np.ndarray, cross_section: np.ndarray,
                 ref_length: np.ndarray, partial: np.ndarray) -> float:
    s = active.shape[0]
    for b in nb.prange(partial.shape[0]):
        total = 0.0
        for i in range(b * BLOCK, min(s, (b + 1) * BLOCK)):
            if active[i]:
                total += density[i] * cross_section[i] * ref_length[i]
        partial[b] = total
    out = 0.0
    for b in range(partial.shape[0]):
        out += partial[b]
    return out


_energy = twins(_energy_body)


def masked_energy(active: np.ndarray, density: np.ndarray, cross_section: np.ndarray,
                  ref_length: np.ndarray) -> float:
    """Stored elastic energy ``sum density A L`` over the indented spikes (J per unit depth), blocked sum."""
    s = len(active)
    return float(pick(_energy, s)(active, density, cross_section, ref_length, np.empty(_n_blocks(s))))


@nb.njit(cache=True, inline="always")
def _n_blocks_nb(s: int) -> int:
    return (s + BLOCK - 1) // BLOCK


@nb.njit(cache=True)
def ordered_sum(values: np.ndarray, index: np.ndarray, n_spikes: int) -> float:
    """``sum(values)`` where ``values[k]`` belongs to spike ``index[k]`` (ascending), in the blocked order."""
    out = 0.0
    k = 0
    m = values.shape[0]
    for b in range(_n_blocks_nb(n_spikes)):
        stop = (b + 1) * BLOCK
        total = 0.0
        while k < m and index[k] < stop:
            total += values[k]
            k += 1
        out += total
    return out


@nb.njit(cache=True, inline="always")
def finish_spike(active: bool, distance: float, law_strain: float, sig: float, a: float, ln: float,
                 eps_p: float, old_eps_p: float, old_force: float, old_strain: float
                 ) -> tuple[float, float, float, float]:
    """Force (N/m), strain increment, new length (m) and plastic work (J/m) of one spike."""
    work = 0.0
    if active and sig != 0.0:
        if sig < 0.0:
            sig = 0.0
        force = a * sig
        work = a * ln * sig * (eps_p - old_eps_p)
    else:
        # Zero stress: zero force and no work (A > 0 is finite); NaN propagates as in numpy.
        force = a * sig if sig != sig else 0.0
    if active:
        increment = law_strain - old_strain if old_force > 0.0 else 0.0
        length = distance
    else:
        increment = 0.0
        length = ln * (1.0 - eps_p)
    return force, increment, length, work


def _finish_body(active: np.ndarray, distance: np.ndarray, law_strain: np.ndarray, stress: np.ndarray,
                 cross_section: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                 old_plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray,
                 force: np.ndarray, increment: np.ndarray, length: np.ndarray, partial: np.ndarray) -> float:
    s = active.shape[0]
    for b in nb.prange(partial.shape[0]):
        total = 0.0
        for i in range(b * BLOCK, min(s, (b + 1) * BLOCK)):
            force[i], increment[i], length[i], w = finish_spike(
                active[i], distance[i], law_strain[i], stress[i], cross_section[i], ref_length[i],
                plastic_strain[i], old_plastic_strain[i], old_force[i], old_strain[i])
            total += w
        partial[b] = total
    out = 0.0
    for b in range(partial.shape[0]):
        out += partial[b]
    return out


_finish = twins(_finish_body)


def finish_spikes(active: np.ndarray, distance: np.ndarray, law_strain: np.ndarray, stress: np.ndarray,
                  cross_section: np.ndarray, ref_length: np.ndarray, plastic_strain: np.ndarray,
                  old_plastic_strain: np.ndarray, old_force: np.ndarray, old_strain: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Forces, strain increments, new lengths and the plastic work of the step (J per unit depth)."""
    s = active.shape[0]
    force = np.empty(s)
    increment = np.empty(s)
    length = np.empty(s)
    work = pick(_finish, s)(active, distance, law_strain, stress, cross_section, ref_length, plastic_strain,
                            old_plastic_strain, old_force, old_strain, force, increment, length,
                            np.empty(_n_blocks(s)))
    return force, increment, length, float(work)
