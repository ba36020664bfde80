"""The boundary: rigid wall segments with prescribed velocities, the die's named roles and its flow.

Walls are edges without spikes (docs/model.md §2, steps 2 and 6): particle spikes cross
them and each wall records the force the particles exert on it. A die is four walls with
the roles bottom, right, top (the punch) and left; the integrator, the stages and the
measures find them through :attr:`Boundary.die`, never by name.

Writers: :meth:`Simulation.commit <hedgehog.simulation.Simulation.commit>` writes the wall
positions and forces of every step; the velocities and the background override change only
through :meth:`Boundary.set_velocity` and :meth:`Boundary.override_background` (the stage
controller's levers).
"""

from __future__ import annotations

from collections.abc import Sequence

import attrs
import numpy as np

from hedgehog.errors import ValidationError

#: Roles of the four die walls, in the order :class:`~hedgehog.walls.Die` makes them.
DIE_ROLES: tuple[str, ...] = ("bottom", "right", "top", "left")


@attrs.frozen
class DieRoles:
    """Wall indices of a die: ``top`` is the punch; ``bottom`` faces it; ``left``, ``right`` the sides."""

    bottom: int
    right: int
    top: int
    left: int

    @property
    def punch(self) -> int:
        return self.top

    @property
    def sides(self) -> tuple[int, int]:
        return (self.left, self.right)

    def as_tuple(self) -> tuple[int, int, int, int]:
        """``(bottom, right, top, left)``."""
        return (self.bottom, self.right, self.top, self.left)


def die_roles_from_names(names: Sequence[str]) -> DieRoles | None:
    """The die of walls named ``bottom``, ``right``, ``top`` and ``left`` (each exactly once), else None."""
    if all(list(names).count(n) == 1 for n in DIE_ROLES):
        return DieRoles(*(list(names).index(n) for n in DIE_ROLES))
    return None


@attrs.define(eq=False)
class Boundary:
    """All walls: segments ``p0``-``p1`` (m) moving at ``velocity`` (m/s), their recorded forces, the die.

    ``background`` overrides the integrator's background flow while it is not None
    (``"none"`` or ``"die"``, docs/model.md §2.5); the stage controller sets it for an
    unload stage that asks for another flow.
    """

    p0: np.ndarray         #: (W, 2) start points (m)
    p1: np.ndarray         #: (W, 2) end points (m)
    velocity: np.ndarray   #: (W, 2) prescribed velocity (m/s)
    names: list[str]       #: (W,) names ("bottom", "right", "top", "left" for a die)
    force: np.ndarray      #: (W, 2) force the particles exert on each wall in the last step (N/m)
    die: DieRoles | None = None  #: the die's walls, or None when the walls form no die
    background: str | None = None  #: override of the integrator's background flow, or None

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the wall called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValidationError("walls", f"no wall named {name!r} (walls: {self.names})") from None

    def require_die(self, what: str) -> DieRoles:
        """The die's roles, or a ValidationError saying that ``what`` needs a die."""
        if self.die is None:
            raise ValidationError("walls", f"{what} needs a die (walls bottom, right, top, left); "
                                           f"the walls are {self.names}")
        return self.die

    # -- motion (docs/model.md §2.6) ---------------------------------------------------
    def moved(self, p0: np.ndarray, p1: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Wall end points (m) after the prescribed motion over ``dt`` (s) from ``p0``, ``p1``: new arrays."""
        return p0 + self.velocity * dt, p1 + self.velocity * dt

    def flow_velocity(self, center: np.ndarray, p0: np.ndarray) -> np.ndarray:
        """The die's affine flow ``v_bg(c) = v_punch (y - y_bottom) / (y_punch - y_bottom)`` (m/s), §2.5.

        ``y`` is measured along the punch's direction of motion from the bottom wall (start
        points ``p0``, m); zero everywhere while the punch rests.
        """
        die = self.require_die("the background flow 'die'")
        v = self.velocity[die.top]
        speed = float(np.hypot(v[0], v[1]))
        if speed == 0.0:
            return np.zeros_like(center)
        n = v / speed
        p_bottom = p0[die.bottom]
        gap = float(np.dot(p0[die.top] - p_bottom, n))
        frac = ((center - p_bottom) @ n) / gap
        return frac[:, None] * v[None, :]

    # -- the stage controller's levers -------------------------------------------------
    def set_velocity(self, wall: int, velocity: np.ndarray | Sequence[float]) -> None:
        """Prescribe the velocity (m/s, shape (2,)) of wall ``wall`` from the next step on."""
        self.velocity[wall] = velocity

    def override_background(self, kind: str | None) -> None:
        """Use the background flow ``kind`` (``"none"``, ``"die"``) over the integrator's; None: its own."""
        if kind not in (None, "none", "die"):
            raise ValidationError("background", f"must be 'none', 'die' or None, got {kind!r}")
        self.background = kind


#: The former name of :class:`Boundary`.
WallArrays = Boundary
