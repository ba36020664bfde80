"""The simulation state as structure-of-arrays: one array per quantity over all particles or spikes.

Ownership: the :class:`~hedgehog.simulation.Simulation` owns one :class:`State`
and one :class:`WallArrays`; the step updates them in place. Law-specific state
beyond the plastic strain lives in the simulation's law groups.
"""

from __future__ import annotations

import attrs
import numpy as np


@attrs.define(eq=False)
class State:
    """All particle and spike state. Spikes are stored particle by particle (CSR offsets ``first``)."""

    center: np.ndarray          #: (N, 2) centres c_p (m)
    rotation: np.ndarray        #: (N,) rotations phi_p (rad)
    first: np.ndarray           #: (N + 1,) spikes of particle p are first[p]:first[p+1]
    owner: np.ndarray           #: (S,) particle of each spike
    angle: np.ndarray           #: (S,) reference angles alpha_i (rad) in [0, 2 pi)
    ref_length: np.ndarray      #: (S,) reference lengths L_i (m)
    cross_section: np.ndarray   #: (S,) cross-sections A_i (m, per unit depth)
    length: np.ndarray          #: (S,) current lengths l_i (m)
    plastic_strain: np.ndarray  #: (S,) plastic strain eps_p_i (compression positive)
    force: np.ndarray           #: (S,) spike force f_i >= 0 of the last step (N/m)
    partner: np.ndarray         #: (S,) particle whose edge binds spike i in the last step, or -1
    wall: np.ndarray            #: (S,) wall that binds spike i in the last step, or -1
    contact_point: np.ndarray   #: (S, 2) crossing point X of the last step (m), NaN where none
    strain: np.ndarray          #: (S,) total strain eps of the last step where indented, else eps_p
    next_spike: np.ndarray      #: (S,) the spike after i on its polygon (edge i joins i and next)
    sector_key: np.ndarray      #: (S,) owner * 4 pi + alpha_i (sorted), for sector look-ups
    time: float = 0.0           #: simulated time (s)
    timestep: int = 0           #: number of steps done
    plastic_work: float = 0.0   #: dissipated plastic work sum A L s d(eps_p) (J per unit depth)

    @property
    def n_particles(self) -> int:
        return len(self.rotation)

    @property
    def n_spikes(self) -> int:
        return len(self.angle)

    @property
    def free_length(self) -> np.ndarray:
        """Stress-free lengths ``L (1 - eps_p)`` (m), MODEL.md section 1."""
        return self.ref_length * (1.0 - self.plastic_strain)

    @property
    def direction(self) -> np.ndarray:
        """(S, 2) unit spike directions ``u_i``."""
        theta = self.rotation[self.owner] + self.angle
        return np.stack([np.cos(theta), np.sin(theta)], axis=1)

    @property
    def tips(self) -> np.ndarray:
        """(S, 2) current tips ``T_i = c_p + l_i u_i`` (m): the polygon vertices."""
        return self.center[self.owner] + self.length[:, None] * self.direction


@attrs.define(eq=False)
class WallArrays:
    """All walls: segments ``p0``-``p1`` (m) moving at ``velocity`` (m/s), and their recorded forces."""

    p0: np.ndarray         #: (W, 2)
    p1: np.ndarray         #: (W, 2)
    velocity: np.ndarray   #: (W, 2) prescribed velocity (m/s)
    names: list[str]       #: (W,) names ("bottom", "right", "top", "left" for a die)
    force: np.ndarray      #: (W, 2) force the particles exert on each wall in the last step (N/m)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the wall called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            from hedgehog.errors import ValidationError

            raise ValidationError("walls", f"no wall named {name!r} (walls: {self.names})") from None

    def move(self, dt: float) -> None:
        """Prescribed motion over ``dt`` (s), MODEL.md section 2, step 6."""
        self.p0 += self.velocity * dt
        self.p1 += self.velocity * dt
