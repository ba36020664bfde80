"""Explicit overdamped Euler, the paper's eq. (7), with the background flow of docs/model.md §2.5."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import attrs
import numba as nb
import numpy as np

from hedgehog._validate import number, one_of, positive_finite
from hedgehog.compiled import pick, twins
from hedgehog.errors import ValidationError
from hedgehog.integrators import ExplicitIntegrator

if TYPE_CHECKING:
    from hedgehog.boundary import Boundary


def _to_dt(value: Any) -> float:
    return float(number("integrator.dt", value))


def _to_translational_resistance(value: Any) -> float:
    return float(number("integrator.translational_resistance", value))


def _to_rotational_resistance(value: Any) -> float:
    return float(number("integrator.rotational_resistance", value))


def _check_positive(instance: object, attribute: attrs.Attribute, value: float) -> None:
    positive_finite(f"integrator.{attribute.name}", value)


def _to_length_mixing(value: Any) -> float:
    return float(number("integrator.length_mixing", value))


def _check_mixing(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise ValidationError("integrator.length_mixing", f"must be in (0, 1], got {value!r}")


@attrs.frozen
class OverdampedEuler(ExplicitIntegrator):
    """``c += (v_bg(c) + F / r_t) dt`` and ``phi += m / r_r dt`` (eq. (7), docs/model.md §2.5).

    Attributes:
        dt: time step (s).
        translational_resistance: ``r_t`` (N s/m^2 per unit depth: force per velocity).
        rotational_resistance: ``r_r`` (N s: moment per angular velocity, per unit depth).
        background: ``"none"`` (the paper: drag against a fixed background) or ``"die"``
            (the die's affine flow ``v_bg(c) = v_punch (y - y_bottom) / (y_punch - y_bottom)``
            in the pressing direction, Ball and Melrose). ``"die"`` needs a die
            (:attr:`Boundary.die <hedgehog.boundary.Boundary.die>`), as :class:`~hedgehog.walls.Die` makes.
        length_mixing: ``alpha`` in ``(0, 1]``: the edge lengths a step commits are ``l + alpha (l_new - l)``
            instead of the evaluation's ``l_new`` (1, the default: the paper's frozen step, docs/model.md
            §2.3). The frozen step's lag makes the lengths of particles pressing on each other's vertices
            oscillate with period two, most of the jitter of docs/model.md §5; ``alpha = 0.5`` damps it and
            keeps every rest state (where ``l_new = l``). A departure from the paper's scheme.
    """

    dt: float = attrs.field(converter=_to_dt, validator=_check_positive)
    translational_resistance: float = attrs.field(
        converter=_to_translational_resistance, validator=_check_positive)
    rotational_resistance: float = attrs.field(converter=_to_rotational_resistance,
                                               validator=_check_positive)
    background: Literal["none", "die"] = attrs.field(
        default="none", validator=one_of("integrator.background", "none", "die"))
    length_mixing: float = attrs.field(default=1.0, converter=_to_length_mixing, validator=_check_mixing)

    units: ClassVar[dict[str, str]] = {"dt": "s", "translational_resistance": "N s/m^2",
                                       "rotational_resistance": "N s", "background": "", "length_mixing": ""}

    def flow(self, walls: Boundary) -> str:
        """This step's background flow: the boundary's override where a stage set one, else ``background``."""
        return walls.background if walls.background is not None else self.background

    def background_velocity(self, center: np.ndarray, walls: Boundary) -> np.ndarray:
        """Background flow ``v_bg`` (m/s): zero for ``"none"``, the die's affine flow for ``"die"``."""
        if self.flow(walls) == "none":
            return np.zeros_like(center)
        return walls.flow_velocity(center, walls.p0)

    def advance(self, center: np.ndarray, rotation: np.ndarray, force: np.ndarray,
                moment: np.ndarray, walls: Boundary) -> tuple[np.ndarray, np.ndarray]:
        if self.flow(walls) == "none" and _plain(center, rotation, force, moment):
            c, r = np.empty_like(center), np.empty_like(rotation)
            pick(_advance, ADVANCE_WEIGHT * len(rotation))(center, rotation, force, moment,
                                                           self.translational_resistance, self.dt,
                                                           self.dt / self.rotational_resistance, c, r)
            return c, r
        velocity = force / self.translational_resistance
        if self.flow(walls) != "none":
            velocity = velocity + self.background_velocity(center, walls)
        return center + velocity * self.dt, rotation + moment * (self.dt / self.rotational_resistance)


def _plain(center: np.ndarray, rotation: np.ndarray, force: np.ndarray, moment: np.ndarray) -> bool:
    """Whether the compiled advance applies: float64 arrays of shapes (N, 2), (N,), (N, 2), (N,)."""
    arrays = (center, rotation, force, moment)
    if not all(type(a) is np.ndarray and a.dtype == np.float64 for a in arrays):
        return False
    n = len(rotation)
    return center.shape == force.shape == (n, 2) and moment.shape == (n,) and rotation.ndim == 1


def _advance_body(center: np.ndarray, rotation: np.ndarray, force: np.ndarray, moment: np.ndarray,
                  resistance: float, dt: float, turn: float, c: np.ndarray, r: np.ndarray) -> None:
    """``c = center + (force / resistance) dt``, ``r = rotation + moment turn``: numpy's operations."""
    for p in nb.prange(rotation.shape[0]):
        c[p, 0] = center[p, 0] + (force[p, 0] / resistance) * dt
        c[p, 1] = center[p, 1] + (force[p, 1] / resistance) * dt
        r[p] = rotation[p] + moment[p] * turn


_advance = twins(_advance_body)
#: A particle's move against :data:`hedgehog.compiled.PARALLEL_MIN` (in spike-kernel items): parallel
#: from some 12,500 particles, where the fresh output pages cost more than starting the threads.
ADVANCE_WEIGHT = 4
