"""Walls: rigid segments with a prescribed velocity; the die helper (docs/model.md §2.2 and 6)."""

from __future__ import annotations

import attrs
import numpy as np

from hedgehog._validate import number, vector
from hedgehog.errors import ValidationError


def _point(value: object, field: attrs.Attribute) -> np.ndarray:
    return vector(f"wall.{field.name}", value, 2)


def _name(instance: object, attribute: attrs.Attribute, value: object) -> None:
    if not isinstance(value, str):
        raise ValidationError("wall.name", f"must be a string, got {type(value).__name__} {value!r}")


def _die_number(value: object, field: attrs.Attribute) -> float:
    return number(f"die.{field.name}", value)


def _origin(value: object) -> tuple[float, float]:
    x, y = vector("die.origin", value, 2)
    return (float(x), float(y))


@attrs.frozen(eq=False)
class Wall:
    """A wall segment from ``p0`` to ``p1`` (m) moving at ``velocity`` (m/s).

    Walls are edges without spikes: particle spikes cross them and the wall
    records the force the particles exert on it (docs/model.md §2.4).
    """

    p0: np.ndarray = attrs.field(converter=attrs.Converter(_point, takes_field=True))  # type: ignore[misc]
    p1: np.ndarray = attrs.field(converter=attrs.Converter(_point, takes_field=True))  # type: ignore[misc]
    velocity: np.ndarray = attrs.field(factory=lambda: np.zeros(2),
                                       converter=attrs.Converter(_point, takes_field=True))  # type: ignore[misc]
    name: str = attrs.field(default="", validator=_name)


@attrs.frozen
class Die:
    """A rectangular die of ``width`` x ``height`` (m) with its lower-left corner at ``origin``.

    Four walls, in this order and with these names: ``bottom``, ``right``,
    ``top``, ``left``. The top wall is the punch and moves down at
    ``punch_velocity`` (m/s, > 0 compacts). The side walls extend ``overhang``
    times the height above the die so that a rising punch still meets them.
    """

    width: float = attrs.field(converter=attrs.Converter(_die_number, takes_field=True))  # type: ignore[misc]
    height: float = attrs.field(converter=attrs.Converter(_die_number, takes_field=True))  # type: ignore[misc]
    punch_velocity: float = attrs.field(default=0.0, converter=attrs.Converter(_die_number, takes_field=True))  # type: ignore[misc]
    origin: tuple[float, float] = attrs.field(default=(0.0, 0.0), converter=_origin)
    overhang: float = attrs.field(default=0.0, converter=attrs.Converter(_die_number, takes_field=True))  # type: ignore[misc]

    def walls(self) -> list[Wall]:
        """The four walls: bottom, right, top (punch), left."""
        from hedgehog._validate import finite, nonnegative_finite, positive_finite

        positive_finite("die.width", self.width)
        positive_finite("die.height", self.height)
        finite("die.punch_velocity", self.punch_velocity)
        finite("die.origin", self.origin)
        nonnegative_finite("die.overhang", self.overhang)
        x0, y0 = map(float, self.origin)
        x1, y1 = x0 + self.width, y0 + self.height
        ytop = y1 + self.overhang * self.height
        return [
            Wall((x0, y0), (x1, y0), name="bottom"),
            Wall((x1, y0), (x1, ytop), name="right"),
            Wall((x1, y1), (x0, y1), velocity=(0.0, -self.punch_velocity), name="top"),
            Wall((x0, ytop), (x0, y0), name="left"),
        ]
