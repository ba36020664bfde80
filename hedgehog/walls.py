"""Walls: rigid segments with a prescribed velocity; the die helper (MODEL.md section 2, steps 2 and 6)."""

from __future__ import annotations

import attrs
import numpy as np


def _point(value: object) -> np.ndarray:
    return np.array(value, dtype=float).reshape(2)


@attrs.frozen(eq=False)
class Wall:
    """A wall segment from ``p0`` to ``p1`` (m) moving at ``velocity`` (m/s).

    Walls are edges without spikes: particle spikes cross them and the wall
    records the force the particles exert on it (MODEL.md section 2, step 4).
    """

    p0: np.ndarray = attrs.field(converter=_point)
    p1: np.ndarray = attrs.field(converter=_point)
    velocity: np.ndarray = attrs.field(factory=lambda: np.zeros(2), converter=_point)
    name: str = ""


@attrs.frozen
class Die:
    """A rectangular die of ``width`` x ``height`` (m) with its lower-left corner at ``origin``.

    Four walls, in this order and with these names: ``bottom``, ``right``,
    ``top``, ``left``. The top wall is the punch and moves down at
    ``punch_velocity`` (m/s, > 0 compacts). The side walls extend ``overhang``
    times the height above the die so that a rising punch still meets them.
    """

    width: float = attrs.field(converter=float)
    height: float = attrs.field(converter=float)
    punch_velocity: float = attrs.field(default=0.0, converter=float)
    origin: tuple[float, float] = (0.0, 0.0)
    overhang: float = 0.0

    def walls(self) -> list[Wall]:
        """The four walls: bottom, right, top (punch), left."""
        from hedgehog._validate import positive_finite

        positive_finite("die.width", self.width)
        positive_finite("die.height", self.height)
        x0, y0 = map(float, self.origin)
        x1, y1 = x0 + self.width, y0 + self.height
        ytop = y1 + self.overhang * self.height
        return [
            Wall((x0, y0), (x1, y0), name="bottom"),
            Wall((x1, y0), (x1, ytop), name="right"),
            Wall((x1, y1), (x0, y1), velocity=(0.0, -self.punch_velocity), name="top"),
            Wall((x0, ytop), (x0, y0), name="left"),
        ]
