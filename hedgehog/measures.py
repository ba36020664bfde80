"""Measured quantities of a running simulation (docs/model.md §4), as written to ``history.csv``.

A die is the boundary's :attr:`~hedgehog.boundary.Boundary.die` (the walls
``bottom``, ``right``, ``top`` (the punch) and ``left`` that :class:`hedgehog.Die`
makes). Quantities that need a die are NaN when the walls do not form one. Forces are per
unit depth (2D).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from hedgehog.boundary import DIE_ROLES

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

#: Names of the die walls in role order (bottom, right, top = punch, left).
DIE_WALLS: tuple[str, ...] = DIE_ROLES


def wall_label(names: list[str], k: int) -> str:
    """Name of wall ``k``: its own name, or ``wall<k>`` when it has none (or shares one)."""
    name = names[k]
    if not name or names.count(name) > 1:
        return f"wall{k}"
    return name


def die_walls(sim: Simulation) -> tuple[int, int, int, int] | None:
    """Indices of the die's ``bottom``, ``right``, ``top`` and ``left`` walls, or None without a die."""
    die = sim.boundary.die
    return None if die is None else die.as_tuple()


def has_die(sim: Simulation) -> bool:
    """True when the walls form a die (:attr:`Boundary.die <hedgehog.boundary.Boundary.die>`)."""
    return sim.boundary.die is not None


@lru_cache(maxsize=64)
def _hypot(dx: float, dy: float) -> float:
    """``np.hypot`` of a wall direction (m), cached: the die walls keep their direction during a run."""
    return float(np.hypot(np.float64(dx), np.float64(dy)))


def _sign_of_dot(ax: float, ay: float, bx: float, by: float) -> float:
    """``a . b`` with the sign ``np.dot`` gives it; computed in Python floats when the sign cannot differ.

    With products of one sign (or a zero one, as for an upright die) the rounded sum has that
    sign however it is evaluated; otherwise ``np.dot`` decides.
    """
    p, q = ax * bx, ay * by
    if p * q < 0.0:
        return float(np.dot(np.array([ax, ay]), np.array([bx, by])))
    return p + q


def _line_distance(point: tuple[float, float], p0: tuple[float, float], p1: tuple[float, float]) -> float:
    """Distance (m) from ``point`` to the infinite line through ``p0`` and ``p1``."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    return abs(dx * (point[1] - p0[1]) - dy * (point[0] - p0[0])) / _hypot(dx, dy)


def die_size(sim: Simulation) -> tuple[float, float]:
    """Current inner width and height (m) of the die: distances left-right and bottom-top (punch).

    ``(nan, nan)`` without a die.
    """
    die = die_walls(sim)
    if die is None:
        return float("nan"), float("nan")
    b, r, t, left = die
    p0, p1 = sim.walls.p0.tolist(), sim.walls.p1.tolist()
    width = _line_distance(p0[r], p0[left], p1[left])
    height = _line_distance(p0[t], p0[b], p1[b])
    return width, height


def die_width(sim: Simulation) -> float:
    """Inner width of the die (m), NaN without a die."""
    return die_size(sim)[0]


def die_area(sim: Simulation) -> float:
    """Current area between the four die walls (m^2), NaN without a die."""
    width, height = die_size(sim)
    return width * height


def _polygon_areas(sim: Simulation) -> np.ndarray:
    """``sim.area`` (m^2)."""
    return sim.topology.polygon_areas(sim.state.length)


def total_area(sim: Simulation) -> float:
    """Sum of all particle polygon areas (m^2), docs/model.md §1."""
    return float(np.sum(_polygon_areas(sim)))


def area_ratio(sim: Simulation) -> float:
    """Total particle area over its initial value (dimensionless), the paper's Fig. 6."""
    return total_area(sim) / float(np.sum(sim.initial_area))


def relative_density(sim: Simulation) -> float:
    """Total particle area over die area (dimensionless), docs/model.md §4; NaN without a die."""
    return total_area(sim) / die_area(sim)


@nb.njit(cache=True)
def _max_ratio(length: np.ndarray, inv_ref: np.ndarray) -> float:
    """``max |length| * inv_ref`` in one pass (NaN if any product is)."""
    r = 0.0
    for i in range(length.shape[0]):
        v = abs(length[i]) * inv_ref[i]
        if v != v:
            return np.nan
        r = max(r, v)
    return r


_BOUND_MARGIN = 1e-6  #: relative safety margin of the bound, far above its rounding errors (~ n_spikes 1e-16)


def relative_density_below(sim: Simulation, target: float) -> bool:
    """True only when ``relative_density(sim) < target`` is certain from a bound, without the areas.

    With ``r = max |l_i| / L_i`` every triangle of docs/model.md §1 obeys
    ``|l_i l_j sin| <= r^2 L_i L_j |sin|``, so the particle area is at most ``r^2 A_L`` with
    ``A_L = 1/2 sum L_i L_j |sin(gap)|`` (reference lengths, computed once). The bound,
    widened by :data:`_BOUND_MARGIN` on each side to cover the rounding of both this test
    and :func:`relative_density`, decides below the target; False means "compute it" (also
    near the target, without a die and for non-finite lengths). One pass over the spikes
    instead of the area's gather and per-particle sums.
    """
    s = sim.state
    t = sim.topology
    area = die_area(sim)
    if not (len(s.length) and area > 0.0):
        return False
    r = _max_ratio(s.length, t.inv_ref_length)
    bound = r * r * t.ref_area * (1.0 + _BOUND_MARGIN)
    return bound / area < target * (1.0 - _BOUND_MARGIN)


def punch_position(sim: Simulation) -> float:
    """Height of the punch (wall ``top``) above the bottom wall's line (m); NaN without a die."""
    return die_size(sim)[1]


def punch_normal(sim: Simulation) -> np.ndarray:
    """Unit vector (shape (2,)) normal to the punch (wall ``top``), from wall ``bottom`` towards it.

    The punch moves along minus this to compact.
    """
    die = sim.boundary.require_die("the punch normal")
    return _punch_normal(sim, die.top, die.bottom)


def _punch_normal(sim: Simulation, t: int, b: int) -> np.ndarray:
    p0, p1 = sim.walls.p0.tolist(), sim.walls.p1.tolist()
    dx, dy = p1[t][0] - p0[t][0], p1[t][1] - p0[t][1]
    h = _hypot(dx, dy)
    nx, ny = -dy / h, dx / h
    if _sign_of_dot(nx, ny, p0[t][0] - p0[b][0], p0[t][1] - p0[b][1]) < 0:
        nx, ny = -nx, -ny
    return np.array([nx, ny])


def punch_force(sim: Simulation) -> float:
    """Force the particles push the punch with, along the punch's outward normal (N/m); NaN without a die.

    Positive in compression: for an upright die it is the ``y`` component of the
    force on the ``top`` wall.
    """
    die = die_walls(sim)
    if die is None:
        return float("nan")
    return float(np.dot(sim.walls.force[die[2]], _punch_normal(sim, die[2], die[0])))


def axial_stress(sim: Simulation) -> float:
    """Punch force over die width (Pa: N/m per m), the compaction curve's ordinate; NaN without a die."""
    return punch_force(sim) / die_width(sim)


def n_active_contacts(sim: Simulation) -> int:
    """Number of spikes carrying force in the last step (spike-edge and spike-wall contacts)."""
    return int(np.count_nonzero(sim.state.force > 0.0))


def wall_force_by_name(sim: Simulation) -> dict[str, np.ndarray]:
    """Force (N/m, shape (2,)) the particles exerted on every wall in the last step, by wall label.

    Labels are the wall names; unnamed or duplicated names become ``wall<k>``.
    """
    w = sim.walls
    return {wall_label(w.names, k): w.force[k].copy() for k in range(len(w))}


def stage(sim: Simulation) -> str:
    """The current stage name, ``sim.metadata["stage"]`` (``""`` when unset)."""
    return str(sim.metadata.get("stage", ""))
