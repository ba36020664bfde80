"""The fixed layout of a simulation's spikes and the constants derived from it, built once.

A :class:`Topology` holds every per-spike quantity that never changes during a run (the
builder packs it from the particles): the CSR layout of spikes over particles, reference
angles, lengths and cross-sections (docs/model.md §1), and what the step would otherwise
recompute or cache (the angles' cosines and sines, the neighbour spikes, the sines of the
spike gaps, the reference-length area bound). It is frozen: no step writes it.
"""

from __future__ import annotations

import attrs
import numpy as np

TWO_PI = 2.0 * np.pi


def next_spike_index(first: np.ndarray) -> np.ndarray:
    """For each spike, the index of the following spike of the same polygon (cyclic)."""
    s = int(first[-1])
    nxt = np.arange(1, s + 1, dtype=np.int64)
    nxt[first[1:] - 1] = first[:-1]
    return nxt


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


@attrs.frozen(eq=False)
class Topology:
    """Constant spike layout and derived constants (docs/model.md §1); spikes stored particle by particle.

    Every array is read-only. Build it with :meth:`of`.
    """

    first: np.ndarray          #: (N + 1,) int64: spikes of particle p are first[p]:first[p+1]
    owner: np.ndarray          #: (S,) int64: particle of each spike
    angle: np.ndarray          #: (S,) reference angles alpha_i (rad) in [0, 2 pi), increasing per particle
    ref_length: np.ndarray     #: (S,) reference lengths L_i (m)
    cross_section: np.ndarray  #: (S,) cross-sections A_i (m, per unit depth)
    next_spike: np.ndarray     #: (S,) int64: the spike after i on its polygon (edge i joins i and next)
    prev_spike: np.ndarray     #: (S,) int64: the spike before i on its polygon
    sector_key: np.ndarray     #: (S,) owner * 4 pi + alpha_i (sorted), for the angular-sector look-ups
    angle_trig: np.ndarray     #: (2, S) cos(alpha_i) and sin(alpha_i)
    sin_gap: np.ndarray        #: (S,) sin(alpha_{i+1} - alpha_i) of the cyclic gap (> 0: every gap < pi)
    inv_ref_length: np.ndarray  #: (S,) 1 / L_i (1/m)
    ref_area: float            #: 1/2 sum L_i L_{i+1} |sin(gap_i)| (m^2): the area bound's reference

    @classmethod
    def of(cls, first: np.ndarray, angle: np.ndarray, ref_length: np.ndarray,
           cross_section: np.ndarray) -> Topology:
        """The topology of spikes ``first`` (CSR offsets) with angles (rad), lengths and sections (m)."""
        first = np.asarray(first, dtype=np.int64)
        counts = np.diff(first)
        owner = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
        angle = np.asarray(angle, dtype=np.float64)
        ref_length = np.asarray(ref_length, dtype=np.float64)
        nxt = next_spike_index(first)
        prev = np.empty_like(nxt)
        prev[nxt] = np.arange(len(nxt))
        sin_gap = np.sin(np.mod(angle[nxt] - angle, TWO_PI))
        ref_area = float(np.sum(0.5 * ref_length * ref_length[nxt] * np.abs(sin_gap)))
        return cls(first=_readonly(first), owner=_readonly(owner), angle=_readonly(angle),
                   ref_length=_readonly(ref_length),
                   cross_section=_readonly(np.asarray(cross_section, dtype=np.float64)),
                   next_spike=_readonly(nxt), prev_spike=_readonly(prev),
                   sector_key=_readonly(owner * (4.0 * np.pi) + angle),
                   angle_trig=_readonly(np.stack([np.cos(angle), np.sin(angle)])),
                   sin_gap=_readonly(sin_gap), inv_ref_length=_readonly(1.0 / ref_length), ref_area=ref_area)

    @property
    def n_particles(self) -> int:
        return len(self.first) - 1

    @property
    def n_spikes(self) -> int:
        return len(self.angle)

    @property
    def count(self) -> np.ndarray:
        """(N,) spikes per particle."""
        return np.diff(self.first)

    def spike_slice(self, p: int) -> slice:
        """The spikes of particle ``p`` in the spike arrays."""
        return slice(int(self.first[p]), int(self.first[p + 1]))

    def polygon_areas(self, length: np.ndarray) -> np.ndarray:
        """(N,) polygon areas (m^2) for spike lengths ``length`` (m): docs/model.md §1.

        ``1/2 sum_j l_j l_{j+1} sin(alpha_{j+1} - alpha_j)``, the gap of the last spike taken cyclically.
        """
        tri = 0.5 * length * length[self.next_spike] * self.sin_gap
        return np.bincount(self.owner, weights=tri, minlength=self.n_particles)

    def area_gradient(self, length: np.ndarray) -> np.ndarray:
        """(S,) ``dA/dl_i = 1/2 (l_{i+1} sin g_i + l_{i-1} sin g_{i-1})`` (m) of each spike's polygon."""
        nxt, prev = self.next_spike, self.prev_spike
        return 0.5 * (length[nxt] * self.sin_gap + length[prev] * self.sin_gap[prev])
