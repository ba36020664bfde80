"""Measured quantities of a running simulation (MODEL.md section 4), as written to ``history.csv``.

A die is recognised by its wall names ``bottom``, ``right``, ``top`` (the
punch) and ``left``, as :class:`hedgehog.Die` makes them. Quantities that need
a die are NaN when the walls do not form one. Forces are per unit depth (2D).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

DIE_WALLS: tuple[str, ...] = ("bottom", "right", "top", "left")


def wall_label(names: list[str], k: int) -> str:
    """Name of wall ``k``: its own name, or ``wall<k>`` when it has none (or shares one)."""
    name = names[k]
    if not name or names.count(name) > 1:
        return f"wall{k}"
    return name


def has_die(sim: Simulation) -> bool:
    """True when the walls include ``bottom``, ``right``, ``top`` and ``left``, each exactly once."""
    names = sim.walls.names
    return all(names.count(n) == 1 for n in DIE_WALLS)


def _line_distance(point: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> float:
    """Distance (m) from ``point`` to the infinite line through ``p0`` and ``p1``."""
    d = p1 - p0
    return float(abs(d[0] * (point[1] - p0[1]) - d[1] * (point[0] - p0[0])) / np.hypot(d[0], d[1]))


def die_size(sim: Simulation) -> tuple[float, float]:
    """Current inner width and height (m) of the die: distances left-right and bottom-top (punch).

    ``(nan, nan)`` without a die.
    """
    if not has_die(sim):
        return float("nan"), float("nan")
    w = sim.walls
    i = {n: w.index(n) for n in DIE_WALLS}
    width = _line_distance(w.p0[i["right"]], w.p0[i["left"]], w.p1[i["left"]])
    height = _line_distance(w.p0[i["top"]], w.p0[i["bottom"]], w.p1[i["bottom"]])
    return width, height


def die_width(sim: Simulation) -> float:
    """Inner width of the die (m), NaN without a die."""
    return die_size(sim)[0]


def die_area(sim: Simulation) -> float:
    """Current area between the four die walls (m^2), NaN without a die."""
    width, height = die_size(sim)
    return width * height


def total_area(sim: Simulation) -> float:
    """Sum of all particle polygon areas (m^2), MODEL.md section 1."""
    return float(np.sum(sim.area))


def area_ratio(sim: Simulation) -> float:
    """Total particle area over its initial value (dimensionless), the paper's Fig. 6."""
    return total_area(sim) / float(np.sum(sim.initial_area))


def relative_density(sim: Simulation) -> float:
    """Total particle area over die area (dimensionless), MODEL.md section 4; NaN without a die."""
    return total_area(sim) / die_area(sim)


def punch_position(sim: Simulation) -> float:
    """Height of the punch (wall ``top``) above the bottom wall's line (m); NaN without a die."""
    return die_size(sim)[1]


def punch_force(sim: Simulation) -> float:
    """Force the particles push the punch with, along the punch's outward normal (N/m); NaN without a die.

    Positive in compression: for an upright die it is the ``y`` component of the
    force on the ``top`` wall.
    """
    if not has_die(sim):
        return float("nan")
    w = sim.walls
    top, bottom = w.index("top"), w.index("bottom")
    d = w.p1[top] - w.p0[top]
    normal = np.array([-d[1], d[0]]) / np.hypot(d[0], d[1])
    if np.dot(normal, w.p0[top] - w.p0[bottom]) < 0:
        normal = -normal
    return float(np.dot(w.force[top], normal))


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
