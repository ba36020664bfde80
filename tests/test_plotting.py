"""Figures of a run folder: non-empty PNGs, also from a run still in progress."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

import hedgehog as hh
from hedgehog.io import HistoryWriter, VTKWriter
from hedgehog.plotting import plot_run, plot_snapshot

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
    out = tmp_path_factory.mktemp("run")
    sim = tiny_sim()
    writers = [VTKWriter(out, 40), HistoryWriter(out / "history.csv", 5)]
    sim.metadata["stage"] = "compact"
    sim.run(240, callbacks=writers)
    sim.metadata["stage"] = "hold"
    sim.walls.velocity[:] = 0.0
    sim.run(60, callbacks=writers)
    for w in writers:
        w.close()
    return out


def assert_real_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000
    img = imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert float(img[..., :3].std()) > 0.01, f"{path.name} is blank"


def test_plot_run_draws_every_figure(run_dir: Path) -> None:
    made = plot_run(run_dir)
    assert {p.name for p in made} == FIGURES
    for p in made:
        assert p.parent == run_dir / "figures"
        assert_real_png(p)
    assert not list((run_dir / "figures").glob("*.tmp"))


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
    (out / "frames.pvd").unlink()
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
    np.testing.assert_allclose(np.sort(drawn), np.sort(mean), rtol=0, atol=1e-15)
    assert drawn.max() > 0
    lo, hi = pc.get_clim()
    assert lo == 0.0 and hi == pytest.approx(s.plastic_strain.max())
    for path, n in zip(pc.get_paths(), np.sort(counts), strict=True):
        assert len(path.vertices) >= n
    fig.savefig(tmp_path / "one.png")
    assert_real_png(tmp_path / "one.png")
