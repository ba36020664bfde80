"""Scratch data of one step, passed to constraints and kept for diagnostics."""

from __future__ import annotations

import attrs
import numpy as np

from hedgehog.geometry.narrowphase import Crossings
from hedgehog.geometry.polygon import FrozenGeometry


@attrs.define(eq=False)
class StepData:
    """What one step computed before moving the particles (MODEL.md section 2, steps 1-4)."""

    geometry: FrozenGeometry   #: the frozen geometry of steps 1-2
    pairs: np.ndarray          #: (P, 2) candidate particle pairs of the broad phase
    wall_pairs: np.ndarray     #: (Q, 2) candidate (particle, wall) pairs
    crossings: Crossings       #: binding crossing of every spike
    active: np.ndarray         #: (S,) spike indented and loaded this step
    strain: np.ndarray         #: (S,) total strain eps where crossing (else eps_p)
    strain_increment: np.ndarray  #: (S,) eps - eps of the previous step, for active spikes (else 0)
    force: np.ndarray          #: (S,) spike forces (N/m), may be changed by a constraint
    extra_force: np.ndarray    #: (N, 2) per-particle forces added by a constraint (N/m)
    extra_moment: np.ndarray   #: (N,) per-particle moments added by a constraint (N)
