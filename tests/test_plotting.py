"""Figures of a run folder: real PNGs, also of a run in progress; text that never overlaps; snapshots that
include the densest frame, give density and stage, and zoom where particles are small; the force balance of
all four walls; the Heckel fit against a closed form."""

from __future__ import annotations

import itertools
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.image import imread
from matplotlib.text import Text

import hedgehog as hh
from hedgehog.analysis import heckel_fit, read_curve
from hedgehog.io import HistoryWriter, VTKWriter, read_history, read_vtu
from hedgehog.plotting import (
    ZOOM_MIN,
    area_figure,
    compaction_figure,
    forces_figure,
    heckel_y,
    pick_frames,
    plot_run,
    plot_snapshot,
    run_frames,
    snapshots_figure,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = {"forces.png", "area.png", "compaction.png", "snapshots.png"}


def tiny_sim() -> hh.Simulation:
    """Eight random stars in a 6 x 5.9 die under a punch at 1 m/s (contacts after ~100 steps)."""
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    b = hh.SimulationBuilder()
    centres = [(1.0 + 2 * i, 1.0 + 2 * j) for i in range(3) for j in range(3)][:8]
    for k, c in enumerate(centres):
        b.add_particle(hh.Particle.random_star(12 + 4 * (k % 2), 0.7, c, law, seed=k))
    b.add_die(hh.Die(6.0, 5.9, punch_velocity=1.0))
    b.integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0)
    return b.build()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Compaction (frames every 40 steps, the densest at 240), a hold, then the punch backs off: two stages
    of a few lines each after a long one (where stage labels used to print over each other)."""
    out = tmp_path_factory.mktemp("run")
    sim = tiny_sim()
    writers = [VTKWriter(out, 40), HistoryWriter(out / "history.csv", 5)]
    sim.metadata["stage"] = "compact"
    sim.run(240, callbacks=writers)
    sim.metadata["stage"] = "hold"
    sim.walls.velocity[:] = 0.0
    sim.run(10, callbacks=writers)
    sim.metadata["stage"] = "unload"
    sim.walls.velocity[2] = (0.0, 1.0)
    sim.run(70, callbacks=writers)
    for w in writers:
        w.close()
    return out


def assert_real_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000
    img = imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert float(img[..., :3].std()) > 0.01, f"{path.name} is blank"


def _drawn_tick_labels(fig: Figure) -> tuple[list[Text], set[int]]:
    """The tick labels matplotlib draws (ticks inside the view), and the ids of every tick label."""
    drawn, every = [], set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            slack = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
                every.update((id(tick.label1), id(tick.label2)))
                if ax.get_visible() and lo - slack <= tick.get_loc() <= hi + slack:
                    drawn += [t for t in (tick.label1, tick.label2)
                              if t.get_visible() and t.get_text().strip()]
    return drawn, every


def overlapping_texts(fig: Figure) -> list[tuple[str, str]]:
    """Pairs of drawn, non-empty texts of ``fig`` whose boxes overlap (by more than a pixel)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    ticks, every_tick = _drawn_tick_labels(fig)
    texts = [t for t in fig.findobj(Text) if id(t) not in every_tick and t.get_visible()
             and t.get_text().strip() and (t.axes is None or t.axes.get_visible())]
    boxes = [(t.get_text(), t.get_window_extent(renderer).padded(-1.0)) for t in [*texts, *ticks]]
    return [(a, b) for (a, ba), (b, bb) in itertools.combinations(boxes, 2) if ba.overlaps(bb)]


def test_plot_run_draws_every_figure(run_dir: Path) -> None:
    made = plot_run(run_dir)
    assert {p.name for p in made} == FIGURES
    for p in made:
        assert p.parent == run_dir / "figures"
        assert_real_png(p)
    assert not list((run_dir / "figures").glob("*.tmp"))


def test_no_text_of_any_figure_overlaps_another(run_dir: Path) -> None:
    hist = read_history(run_dir / "history.csv")
    assert list(dict.fromkeys(hist["stage"].tolist())) == ["compact", "hold", "unload"]
    figures = [forces_figure(hist), area_figure(hist), compaction_figure(read_curve(run_dir))[0],
               snapshots_figure(run_frames(run_dir), 6)]
    for fig in figures:
        assert overlapping_texts(fig) == []


def test_the_overlap_check_sees_overlapping_labels() -> None:
    fig = Figure()
    ax = fig.add_subplot()
    ax.annotate("hold", (0.5, 0.5))
    ax.annotate("unload", (0.505, 0.5))
    assert ("hold", "unload") in overlapping_texts(fig)


def test_force_balance_has_all_four_walls_and_their_sums(compaction_run: Path) -> None:
    hist = read_history(compaction_run / "history.csv")
    fig = forces_figure(hist)
    top, balance = fig.axes
    labels = [line.get_label() for line in top.get_lines()]
    assert labels == ["bottom: -F_y", "right: F_x", "top (punch): F_y", "left: -F_x"]
    for line, (name, sign, comp) in zip(top.get_lines(), [("bottom", -1, "y"), ("right", 1, "x"),
                                                          ("top", 1, "y"), ("left", -1, "x")], strict=True):
        np.testing.assert_array_equal(line.get_ydata(), sign * hist[f"F_{name}_{comp}"])
    vertical, horizontal = balance.get_lines()[1:]
    np.testing.assert_array_equal(vertical.get_ydata(), hist["F_top_y"] + hist["F_bottom_y"])
    np.testing.assert_array_equal(horizontal.get_ydata(), hist["F_right_x"] + hist["F_left_x"])
    for name in ("bottom", "right", "top", "left"):
        loaded = np.abs(hist[f"F_{name}_x"]).max() + np.abs(hist[f"F_{name}_y"]).max()
        assert loaded > 0, f"the {name} wall is not loaded"
    assert overlapping_texts(fig) == []


def test_snapshots_always_include_the_densest_frame_with_density_and_stage(run_dir: Path) -> None:
    frames = run_frames(run_dir)
    assert [f.step for f in frames] == [40, 80, 120, 160, 200, 240, 280, 320]
    density = [float(read_vtu(f.paths["particles"], geometry=False).field_data["relative_density"][0])
               for f in frames]
    dense = int(np.argmax(density))
    assert frames[dense].step == 240, "the punch is at its lowest at the end of the compaction"
    fig = snapshots_figure(frames, 3)  # evenly spaced: steps 40, 200, 320; the densest is 240
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [f"t = {frames[k].time:.4g} s, {stage}\nrelative density {density[k]:.3f}"
                      for k, stage in ((0, "compact"), (dense, "compact"), (7, "unload"))]
    polys = [c for ax in fig.axes for c in ax.collections if isinstance(c, PolyCollection)]
    vmax = max(float(np.max(p.get_array())) for p in polys)
    assert all(p.get_clim() == (0.0, vmax) for p in polys), "one scale, fitted to the particles"


@given(st.lists(st.floats(0.1, 0.9), min_size=1, max_size=40), st.integers(1, 8))
def test_pick_frames_spreads_and_keeps_the_densest(densities: list[float], n: int) -> None:
    d = np.array(densities)
    pick = pick_frames(d, n)
    assert pick == sorted(set(pick)) and len(pick) == min(n, len(d))
    assert int(np.argmax(d)) in pick
    if n >= 3 and len(d) >= 3:
        assert pick[0] == 0 and pick[-1] == len(d) - 1, "the first and the last frame stay"


def test_large_runs_get_a_zoom_without_outlines(tmp_path: Path) -> None:
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    b = hh.SimulationBuilder()
    side = math.isqrt(ZOOM_MIN)
    for k in range(side * side):
        i, j = divmod(k, side)
        b.add_particle(hh.Particle.random_star(10, 1.0, (1.2 + 1.95 * i, 1.2 + 1.95 * j), law, seed=k))
    b.add_die(hh.Die(2.0 * side + 0.5, 2.0 * side + 0.5, punch_velocity=1.0))
    b.integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0, rotational_resistance=1.0)
    b.allow_overlaps()
    sim = b.build()
    w = VTKWriter(tmp_path, 5, fsync=False)
    sim.run(10, callbacks=[w])
    fig = snapshots_figure(run_frames(tmp_path), 6)
    panels = [ax for ax in fig.axes if ax.get_title().startswith("t =")]
    (zoom,) = [ax for ax in fig.axes if ax.get_title().startswith("zoom")]
    assert len(panels) == 2
    for ax in panels:
        (pc,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
        assert len(pc.get_paths()) == sim.n_particles and np.all(pc.get_linewidths() == 0)
    (zpc,) = [c for c in zoom.collections if isinstance(c, PolyCollection)]
    assert np.all(zpc.get_linewidths() > 0)
    width = zoom.get_xlim()[1] - zoom.get_xlim()[0]
    assert width < 0.5 * (panels[0].get_xlim()[1] - panels[0].get_xlim()[0])
    assert overlapping_texts(fig) == []


def test_heckel_ordinate_is_ln_one_over_porosity() -> None:
    k, a = 0.03, 0.4
    sigma = np.linspace(0.0, 50.0, 200)
    density = 1.0 - np.exp(-(k * sigma + a))
    np.testing.assert_allclose(heckel_y(density), k * sigma + a, rtol=1e-12)
    fit = heckel_fit(density, sigma)
    assert fit.slope == pytest.approx(k, rel=1e-10) and fit.intercept == pytest.approx(a, rel=1e-10)


def test_compaction_figure_has_the_heckel_plot_beside_it(compaction_run: Path) -> None:
    curve = read_curve(compaction_run)
    fig, fit = compaction_figure(curve)
    left, heckel = fig.axes
    assert left.get_title() == "Compaction curve" and heckel.get_title() == "Heckel plot"
    assert heckel.get_xlabel() == "axial stress (Pa)" and heckel.get_ylabel() == "ln(1 / (1 - D))"
    d, s, _ = curve.loading_branch()
    assert fit == heckel_fit(d, s) and math.isfinite(fit.slope) and fit.slope > 0
    assert any(f"k = {fit.slope:.3g} 1/Pa" in t.get_text() for t in heckel.get_legend().get_texts())
    drawn = np.concatenate([line.get_xdata() for line in heckel.get_lines()[:2]])
    np.testing.assert_array_equal(np.sort(drawn), np.sort(s))
    assert overlapping_texts(fig) == []


def test_plot_run_on_a_run_in_progress(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "running"
    shutil.copytree(run_dir, out, ignore=shutil.ignore_patterns("figures"))
    lines = (out / "history.csv").read_bytes().splitlines(keepends=True)
    (out / "history.csv").write_bytes(b"".join(lines[:4]) + lines[4][:7])
    made = plot_run(out, n_snapshots=4)
    assert {p.name for p in made} == FIGURES
    for p in made:
        assert_real_png(p)

    (out / "history.csv").write_bytes(lines[0])
    for f in (out / "frames").glob("*.vtu"):
        f.unlink()
    for f in out.glob("*.pvd"):
        f.unlink()
    assert plot_run(out, figures_dir=tmp_path / "figs") == []

    empty = tmp_path / "just_started"
    empty.mkdir()
    assert plot_run(empty) == []


def test_plot_snapshot_draws_the_simulation_coloured_by_plastic_strain(tmp_path: Path) -> None:
    sim = tiny_sim()
    sim.run(250)
    fig = Figure()
    ax = fig.add_subplot()
    pc = plot_snapshot(sim, ax)
    s = sim.state
    assert len(pc.get_paths()) == sim.n_particles
    counts = np.diff(s.first)
    mean = np.bincount(s.owner, weights=s.plastic_strain) / counts
    drawn = np.asarray(pc.get_array())
    np.testing.assert_array_equal(drawn, mean)
    assert drawn.max() > 0
    assert pc.get_clim() == (0.0, mean.max()), "the scale is fitted to the particles, not the spikes"
    assert mean.max() < s.plastic_strain.max()
    for path, n in zip(pc.get_paths(), counts, strict=True):
        assert len(path.vertices) >= n
    fig.savefig(tmp_path / "one.png")
    assert_real_png(tmp_path / "one.png")
