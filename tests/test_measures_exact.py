"""The per-step measures are bit-identical to their plain numpy formulas; the density bound is sound.

:mod:`hedgehog.measures`, the stage controller and the monitor cache wall indices, the wall
lengths and the spike-gap sines, and skip the particle areas while a bound proves the density
below an ``until_density`` target. These tests compare them with the straightforward formulas
(``np.hypot``, ``np.dot`` on arrays, the shoelace sum of docs/model.md §1) along a
real compaction, and check the bound never claims "below" for a density at or above the target.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog import measures
from hedgehog.config import load_config
from hedgehog.diagnostics import Monitor
from hedgehog.runner import build_simulation
from hedgehog.stages import StageController
from tests.configs import die_config


def polygon_areas(length: np.ndarray, angle: np.ndarray, owner: np.ndarray, next_spike: np.ndarray,
                  n: int) -> np.ndarray:
    """The plain formula of docs/model.md §1: ``1/2 sum l_j l_{j+1} sin(alpha_{j+1} - alpha_j)`` (m^2)."""
    gap = np.mod(angle[next_spike] - angle, 2.0 * np.pi)
    return np.bincount(owner, weights=0.5 * length * length[next_spike] * np.sin(gap), minlength=n)


def _small_sim(tmp_path: Path, **kw: Any) -> tuple[Any, Any]:
    path = tmp_path / "die.toml"
    path.write_text(die_config(**kw))
    cfg = load_config(path)
    return cfg, build_simulation(cfg)


def _line_distance(point: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> float:
    d = p1 - p0
    return float(abs(d[0] * (point[1] - p0[1]) - d[1] * (point[0] - p0[0])) / np.hypot(d[0], d[1]))


def _reference(sim: Any) -> dict[str, float]:
    """The measures as plain formulas on numpy arrays (the implementation before the caches)."""
    w, s = sim.walls, sim.state
    b, r, t, left = (w.names.index(n) for n in ("bottom", "right", "top", "left"))
    width = _line_distance(w.p0[r], w.p0[left], w.p1[left])
    height = _line_distance(w.p0[t], w.p0[b], w.p1[b])
    d = w.p1[t] - w.p0[t]
    normal = np.array([-d[1], d[0]]) / np.hypot(d[0], d[1])
    if np.dot(normal, w.p0[t] - w.p0[b]) < 0:
        normal = -normal
    area = float(np.sum(polygon_areas(s.length, s.angle, s.owner, s.next_spike, s.n_particles)))
    return {"density": area / (width * height), "height": height, "area": area,
            "top": float(np.dot(w.force[t], normal)), "bottom": float(-np.dot(w.force[b], normal))}


class _Reference:
    period = 1

    def __init__(self) -> None:
        self.rows: list[tuple[int, str, dict[str, float]]] = []

    def __call__(self, sim: Any) -> None:
        ref = _reference(sim)
        assert measures.total_area(sim) == ref["area"]
        assert measures.relative_density(sim) == ref["density"]
        assert measures.punch_position(sim) == ref["height"]
        assert measures.punch_force(sim) == ref["top"]
        self.rows.append((sim.timestep, str(sim.metadata["stage_kind"]), ref))


def test_a_compaction_gives_the_reference_values_bit_for_bit(tmp_path: Path) -> None:
    cfg, sim = _small_sim(tmp_path, until_density=0.4, hold_steps=5)
    controller = StageController(cfg.die.stages)
    monitor, ref = Monitor(), _Reference()
    controller.start(sim)
    sim.run(controller.max_steps, [monitor, ref, controller])
    assert controller.finished and [r.reason for r in controller.records] == ["target density", "steps",
                                                                              "unloaded"]
    compact = [row for row in ref.rows if row[1] == "compact"]
    assert monitor.compact_top == [row[2]["top"] for row in compact]
    assert monitor.compact_bottom == [row[2]["bottom"] for row in compact]
    density = np.array([row[2]["density"] for row in compact])
    first = int(np.flatnonzero(density >= 0.4)[0])
    end = controller.records[0]
    assert end.end_step == compact[first][0] and first == len(compact) - 1
    assert end.end_relative_density == compact[first][2]["density"]
    assert end.end_punch_force == compact[first][2]["top"]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shrink=st.floats(0.0, 1.0), grow=st.floats(1.0, 1.3),
       delta=st.floats(-1e-5, 1e-5))
def test_the_density_bound_never_claims_below_a_target_it_reaches(tmp_path_factory: Any, seed: int,
                                                                  shrink: float, grow: float,
                                                                  delta: float) -> None:
    _, sim = _small_sim(tmp_path_factory.mktemp("bound"), count=3)
    s, w = sim.state, sim.walls
    rng = np.random.default_rng(seed)
    s.length = s.ref_length * rng.uniform(shrink * 0.5, grow, s.n_spikes)
    if seed % 3 == 0:
        s.length[rng.integers(0, s.n_spikes, 5)] = s.ref_length[0] * grow  # spikes at the bound's r
    rho = measures.relative_density(sim)
    for target in (rho, rho * (1.0 + delta), np.nextafter(rho, 0.0)):
        if measures.relative_density_below(sim, target):
            assert rho < target
    r = float(np.max(np.abs(s.length) / s.ref_length))
    ref_area = float(np.sum(polygon_areas(s.ref_length, s.angle, s.owner, s.next_spike, s.n_particles)))
    assert measures.relative_density_below(sim, 1.01 * r * r * ref_area / measures.die_area(sim))
    b, t = w.names.index("bottom"), w.names.index("top")
    w.p0[t, 1] = w.p1[t, 1] = w.p0[b, 1]  # the punch on the bottom wall: no finite density bound
    assert not measures.relative_density_below(sim, 0.5)
