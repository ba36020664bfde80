"""Integrators: move particles from the summed forces (MODEL.md section 2, step 5).

The interface
-------------
An :class:`Integrator` owns the time step ``dt`` (s) and maps centres (m),
rotations (rad), forces (N/m) and moments (N) to new centres and rotations. It
is pure: it returns new arrays. ``walls`` gives it the die geometry for a
background flow.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hedgehog.state import WallArrays


class Integrator(abc.ABC):
    """Interface of a time integrator."""

    dt: float

    @abc.abstractmethod
    def advance(self, center: np.ndarray, rotation: np.ndarray, force: np.ndarray,
                moment: np.ndarray, walls: WallArrays) -> tuple[np.ndarray, np.ndarray]:
        """New centres (N, 2) and rotations (N,) after one step of ``dt``."""


from hedgehog.integrators.euler import OverdampedEuler  # noqa: E402

__all__ = ["Integrator", "OverdampedEuler"]
