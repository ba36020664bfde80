"""Run output: VTK frames and .pvd (their content: test_vtk_output.py), history.csv, run.json, atomic
writes, measures."""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hedgehog as hh
from hedgehog import measures
from hedgehog.errors import ValidationError
from hedgehog.io import (
    HistoryWriter,
    VTKWriter,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    read_history,
    read_pvd,
    read_vtu,
    to_jsonable,
    write_run_json,
)
from hedgehog.io import vtu as vtu_mod
from hedgehog.io.datasets import SERIES
from hedgehog.io.history import clean_stage, columns_for, repair_trailing_line

WIDTH, HEIGHT, V_PUNCH, DT = 6.0, 5.9, 1.0, 1e-3


def tiny_sim(punch_velocity: float = V_PUNCH) -> hh.Simulation:
    """Eight random stars (12 and 16 spikes) on a 3x3 grid in a 6 x 5.9 die; contacts after ~100 steps."""
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    b = hh.SimulationBuilder()
    centres = [(1.0 + 2 * i, 1.0 + 2 * j) for i in range(3) for j in range(3)][:8]
    for k, c in enumerate(centres):
        b.add_particle(hh.Particle.random_star(12 + 4 * (k % 2), 0.7, c, law, seed=k))
    b.add_die(hh.Die(WIDTH, HEIGHT, punch_velocity=punch_velocity))
    b.integrator("overdamped_euler", dt=DT, translational_resistance=1.0, rotational_resistance=1.0)
    return b.build()


class Recorder:
    """Copies of the arrays a frame and a history line are made of, every ``period`` steps."""

    def __init__(self, period: int) -> None:
        self.period = period
        self.snaps: list[dict] = []

    def __call__(self, sim: hh.Simulation) -> None:
        s = sim.state
        self.snaps.append(dict(
            step=sim.timestep, time=sim.time, tips=s.tips.copy(), center=s.center.copy(),
            first=s.first.copy(), owner=s.owner.copy(), eps_p=s.plastic_strain.copy(),
            force=s.force.copy(), length=s.length.copy(), ratio=sim.area / sim.initial_area,
            area=sim.area.copy(), p0=sim.walls.p0.copy(), p1=sim.walls.p1.copy(),
            wall_force=sim.walls.force.copy(), elastic=sim.elastic_energy, plastic=s.plastic_work,
            stage=measures.stage(sim)))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Recorder]:
    out = tmp_path_factory.mktemp("run")
    sim = tiny_sim()
    rec = Recorder(50)
    vtk = VTKWriter(out, 50)
    hist = HistoryWriter(out / "history.csv", 50)
    sim.metadata["stage"] = "compact"
    sim.run(250, callbacks=[vtk, hist, rec])
    sim.metadata["stage"] = "hold, then unload"
    sim.walls.velocity[:] = 0.0
    sim.run(100, callbacks=[vtk, hist, rec])
    vtk.close()
    hist.close()
    return out, rec


# -- VTK ------------------------------------------------------------------------------------
def test_frames_read_back_match_the_simulation(run_dir: tuple[Path, Recorder]) -> None:
    """Geometry and a few arrays of every series against the recorded state (all arrays: test_vtk_output)."""
    out, rec = run_dir
    assert len(rec.snaps) == 7
    assert max(float(snap["eps_p"].max()) for snap in rec.snaps) > 0.0, "the run must deform something"
    for snap in rec.snaps:
        n, n_s = len(snap["center"]), len(snap["owner"])
        g = {name: read_vtu(out / "frames" / f"{name}_{snap['step']:08d}.vtu") for name in SERIES}
        part = g["particles"]
        np.testing.assert_array_equal(part.points[:, 2], 0.0)
        np.testing.assert_array_equal(part.points[:n, :2], snap["center"])
        np.testing.assert_array_equal(part.points[n:, :2], snap["tips"])
        tri = part.connectivity.reshape(-1, 3)
        assert len(tri) == n_s
        np.testing.assert_array_equal(tri[:, 0], snap["owner"])
        np.testing.assert_array_equal(tri[:, 1], n + np.arange(n_s))
        np.testing.assert_array_equal(part.cell_data["particle_id"], snap["owner"])
        np.testing.assert_array_equal(part.cell_data["area"], snap["area"][snap["owner"]])
        spikes = g["spikes"]
        np.testing.assert_array_equal(spikes.connectivity.reshape(-1, 2),
                                      np.stack([snap["owner"], tri[:, 1]], 1))
        np.testing.assert_array_equal(spikes.cell_data["force"], snap["force"])
        np.testing.assert_array_equal(spikes.cell_data["plastic_strain"], snap["eps_p"])
        np.testing.assert_array_equal(g["centres"].point_data["center"][:, :2], snap["center"])
        walls = g["walls"]
        np.testing.assert_array_equal(walls.points[:, :2].reshape(-1, 2, 2),
                                      np.stack([snap["p0"], snap["p1"]], 1))
        np.testing.assert_array_equal(walls.cell_data["force"][:, :2], snap["wall_force"])
        for grid in g.values():
            assert grid.field_data["TimeValue"][0] == snap["time"]
            assert grid.field_data["step"][0] == snap["step"]
            assert grid.field_data["stage"] == [snap["stage"]]


def test_pvd_is_well_formed_and_lists_existing_frames_in_time_order(run_dir: tuple[Path, Recorder]) -> None:
    out, rec = run_dir
    for name in SERIES:
        root = ET.parse(out / f"{name}.pvd").getroot()
        assert root.tag == "VTKFile" and root.get("type") == "Collection"
        (collection,) = list(root)
        assert collection.tag == "Collection"
        sets = list(collection)
        assert [d.tag for d in sets] == ["DataSet"] * len(rec.snaps)
        times = [float(d.get("timestep")) for d in sets]
        assert times == [snap["time"] for snap in rec.snaps]
        assert all(a < b for a, b in itertools.pairwise(times))
        for d in sets:
            f = d.get("file")
            assert not Path(f).is_absolute()
            assert (out / f).is_file()
        listed = {p.name for _, p in read_pvd(out / f"{name}.pvd")}
        assert listed == {p.name for p in (out / "frames").glob(f"{name}_*.vtu")}
    assert not list(out.rglob("*.tmp"))


def test_vtk_append_keeps_earlier_frames_and_replaces_later_ones(tmp_path: Path) -> None:
    sim = tiny_sim()
    w = VTKWriter(tmp_path, 10)
    sim.run(30, callbacks=[w])
    assert [t for t, _ in read_pvd(tmp_path / "particles.pvd")] == pytest.approx([0.01, 0.02, 0.03])
    # restart from the state at step 20 (another simulation at the same step and time)
    sim2 = tiny_sim()
    sim2.run(10)
    w2 = VTKWriter(tmp_path, 10, append=True)
    first = read_vtu(w.frame_path(10, "centres")).point_data["center"][:, :2]
    np.testing.assert_array_equal(w2.reference, first)
    sim2.run(20, callbacks=[w2])
    for name in SERIES:
        entries = read_pvd(tmp_path / f"{name}.pvd")
        times = [t for t, _ in entries]
        assert times == pytest.approx([0.01, 0.02, 0.03])
        assert all(a < b for a, b in itertools.pairwise(times))
        assert [p.name for _, p in entries] == [f"{name}_{k:08d}.vtu" for k in (10, 20, 30)]
    fresh = VTKWriter(tmp_path, 10)
    fresh(sim2)
    assert all(len(read_pvd(p)) == 1 for p in fresh.pvd_paths)


def test_failed_frame_write_leaves_old_frame_and_pvd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sim = tiny_sim()
    w = VTKWriter(tmp_path, 1)
    w(sim)
    frames = {name: w.frame_path(sim.timestep, name) for name in SERIES}
    old = {name: f.read_bytes() for name, f in frames.items()}
    old_pvd = {p.name: p.read_bytes() for p in w.pvd_paths}
    real = vtu_mod._write_all

    def half_then_die(fh, chunks):
        chunks = list(chunks)
        real(fh, chunks[: len(chunks) // 2])
        raise KeyboardInterrupt("killed while writing")

    monkeypatch.setattr(vtu_mod, "_write_all", half_then_die)
    with pytest.raises(KeyboardInterrupt):
        w(sim)
    sim.step()
    with pytest.raises(KeyboardInterrupt):
        w(sim)
    assert {name: f.read_bytes() for name, f in frames.items()} == old
    assert {p.name: p.read_bytes() for p in w.pvd_paths} == old_pvd
    assert not any(w.frame_path(sim.timestep, name).exists() for name in SERIES)
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(
        ["frames", *old_pvd, *(f.name for f in frames.values()), "displacement_origin.npy"])


KILL_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from test_io import tiny_sim
    from hedgehog.io import HistoryWriter, VTKWriter
    out = {out!r}
    sim = tiny_sim()
    cbs = [VTKWriter(out, 1, fsync=False), HistoryWriter(out + "/history.csv", 1)]
    sim.run(10**6, callbacks=cbs)
""")


def test_sigkill_during_a_run_leaves_only_complete_files(tmp_path: Path) -> None:
    out = tmp_path / "run"
    script = KILL_SCRIPT.format(tests=str(Path(__file__).parent), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:  # the .pvd lists a frame once the frame is complete
            listed = read_pvd(out / "walls.pvd") if (out / "walls.pvd").exists() else []
            if len(listed) >= 15 or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    entries = read_pvd(out / "particles.pvd")
    assert len(entries) >= 15
    for _, f in entries:
        assert len(np.unique(read_vtu(f).cell_data["particle_id"])) == 8
    for name in SERIES:
        for _, f in read_pvd(out / f"{name}.pvd"):
            assert f.exists()
    for f in (out / "frames").glob("*.vtu"):
        read_vtu(f)
    assert (out / "history.csv").read_bytes().endswith(b"\n")
    hist = read_history(out / "history.csv")
    assert len(hist["step"]) >= 14
    np.testing.assert_array_equal(hist["step"], np.arange(1, len(hist["step"]) + 1))
    VTKWriter(out, 1, append=True)
    assert not list(out.rglob("*.tmp")), "stale temporaries are cleaned when the writer reopens"


# -- history.csv ----------------------------------------------------------------------------
def test_history_columns_and_values_match_the_simulation(run_dir: tuple[Path, Recorder]) -> None:
    out, rec = run_dir
    with open(out / "history.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["step", "time", "stage", "punch_position",
                      "F_bottom_x", "F_bottom_y", "F_right_x", "F_right_y",
                      "F_top_x", "F_top_y", "F_left_x", "F_left_y",
                      "relative_density", "area_ratio", "axial_stress", "elastic_energy",
                      "plastic_work", "n_contacts"]
    h = read_history(out / "history.csv")
    snaps = rec.snaps
    np.testing.assert_array_equal(h["step"], [s["step"] for s in snaps])
    np.testing.assert_array_equal(h["time"], [s["time"] for s in snaps])
    assert h["stage"].tolist() == [s["stage"] for s in snaps]
    assert h["stage"][-1] == "hold, then unload"
    for j, name in enumerate(["bottom", "right", "top", "left"]):
        np.testing.assert_array_equal(h[f"F_{name}_x"], [s["wall_force"][j, 0] for s in snaps])
        np.testing.assert_array_equal(h[f"F_{name}_y"], [s["wall_force"][j, 1] for s in snaps])
    height = np.array([s["p0"][2, 1] - s["p0"][0, 1] for s in snaps])
    np.testing.assert_allclose(height, HEIGHT - V_PUNCH * np.minimum(h["time"], 0.25), rtol=1e-12)
    np.testing.assert_allclose(h["punch_position"], height, rtol=1e-14)
    area = np.array([s["area"].sum() for s in snaps])
    np.testing.assert_allclose(h["relative_density"], area / (WIDTH * height), rtol=1e-14)
    np.testing.assert_allclose(h["area_ratio"], area / tiny_sim().area.sum(), rtol=1e-14)
    np.testing.assert_allclose(h["axial_stress"], h["F_top_y"] / WIDTH, rtol=1e-14)
    np.testing.assert_array_equal(h["elastic_energy"], [s["elastic"] for s in snaps])
    np.testing.assert_array_equal(h["plastic_work"], [s["plastic"] for s in snaps])
    np.testing.assert_array_equal(h["n_contacts"], [int((s["force"] > 0).sum()) for s in snaps])
    assert h["n_contacts"].max() > 0 and h["plastic_work"][-1] > 0
    assert np.all(np.diff(h["plastic_work"]) >= 0)


def _write_rows(path: Path, sim: hh.Simulation, n: int, **kw) -> HistoryWriter:
    w = HistoryWriter(path, 1, **kw)
    sim.run(n, callbacks=[w])
    w.close()
    return w


def test_trailing_partial_line_is_repaired_on_append(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    sim = tiny_sim()
    _write_rows(path, sim, 5)
    complete = path.read_bytes()
    with open(path, "ab") as fh:
        fh.write(b"6,0.006,compact,5.8")
    assert len(read_history(path)["step"]) == 5, "readers ignore the incomplete line"
    assert repair_trailing_line(path) == len(b"6,0.006,compact,5.8")
    assert path.read_bytes() == complete
    assert repair_trailing_line(path) == 0
    with open(path, "ab") as fh:
        fh.write(b"6,0.006,comp")
    _write_rows(path, sim, 3, append=True)
    data = path.read_bytes()
    assert data.startswith(complete) and data.endswith(b"\n")
    h = read_history(path)
    np.testing.assert_array_equal(h["step"], np.arange(1, 9))
    assert all(len(r) == len(columns_for(sim.walls.names)) for r in csv.reader(data.decode().splitlines()))


def test_partial_header_only_is_rewritten(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    path.write_bytes(b"step,time,sta")
    _write_rows(path, tiny_sim(), 2, append=True)
    np.testing.assert_array_equal(read_history(path)["step"], [1, 2])


def test_resume_step_drops_later_lines(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    _write_rows(path, tiny_sim(), 6)
    sim = tiny_sim()
    sim.run(3)
    _write_rows(path, sim, 2, append=True, resume_step=3)
    np.testing.assert_array_equal(read_history(path)["step"], [1, 2, 3, 4, 5])


def test_append_to_a_history_of_other_walls_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    path.write_text("step,time,stage,punch_position,F_lid_x,F_lid_y\n")
    with pytest.raises(ValidationError, match=r"output.history"):
        _write_rows(path, tiny_sim(), 1, append=True)


@pytest.mark.parametrize("bad", [0, -3, 1.5, True, "10"])
def test_writer_periods_are_validated(tmp_path: Path, bad: object) -> None:
    with pytest.raises(ValidationError, match=r"output.history.period"):
        HistoryWriter(tmp_path / "h.csv", bad)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"output.vtk.period"):
        VTKWriter(tmp_path, bad)  # type: ignore[arg-type]


@settings(max_examples=40, deadline=None)
@given(stage=st.text(max_size=30), x=st.floats(allow_nan=True, allow_infinity=True))
def test_history_values_and_stage_names_round_trip(tmp_path_factory: pytest.TempPathFactory,
                                                   stage: str, x: float) -> None:
    path = tmp_path_factory.mktemp("h") / "history.csv"
    sim = tiny_sim()
    sim.metadata["stage"] = stage
    sim.state.plastic_work = x
    with HistoryWriter(path, 1) as w:
        w(sim)
    h = read_history(path)
    assert h["stage"].tolist() == [clean_stage(stage)]
    got = h["plastic_work"][0]
    assert (math.isnan(got) and math.isnan(x)) or got == x


# -- atomic writes --------------------------------------------------------------------------
def test_atomic_write_replaces_and_leaves_no_temporaries(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b.txt"
    atomic_write_text(path, "first")
    atomic_write_text(path, "second é")
    assert path.read_text(encoding="utf-8") == "second é"
    atomic_write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert os.listdir(path.parent) == ["b.txt"]
    assert path.stat().st_mode & 0o444 == 0o444 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_kill_during_an_atomic_write_keeps_the_old_file(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run.json"
    atomic_write_text(path, "old")
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as tmp:
        tmp.write_text("new but only ha")
        raise KeyboardInterrupt
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["run.json"]

    def failing_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["run.json"]


# -- run.json -------------------------------------------------------------------------------
def test_run_json_is_strict_json_of_numpy_content(tmp_path: Path) -> None:
    import datetime

    data = {"seed": np.int64(7), "dt": np.float32(0.5), "ok": np.bool_(True),
            "radii": np.array([1.0, 2.0]), "bad": [float("nan"), np.inf], "path": tmp_path,
            "started": datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.UTC),
            "stages": ({"name": "compact", "wall_clock_s": np.float64(1.25)},), 3: "int key",
            "law": hh.Prandtl(E=1.0, yield_stress=0.5)}
    path = write_run_json(tmp_path / "run.json", data)
    text = path.read_text()
    loaded = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert loaded["seed"] == 7 and loaded["dt"] == 0.5 and loaded["ok"] is True
    assert loaded["radii"] == [1.0, 2.0] and loaded["bad"] == [None, None]
    assert loaded["path"] == str(tmp_path) and loaded["started"] == "2026-01-02T03:04:05+00:00"
    assert loaded["stages"] == [{"name": "compact", "wall_clock_s": 1.25}]
    assert loaded["3"] == "int key"
    assert loaded["law"] == {"E": 1.0, "yield_stress": 0.5}
    assert to_jsonable({"a": (1, np.float64(2.5))}) == {"a": [1, 2.5]}
    assert os.listdir(tmp_path) == ["run.json"]


# -- measures -------------------------------------------------------------------------------
def test_measures_of_a_die_against_closed_forms() -> None:
    sim = tiny_sim()
    sim.run(120)
    height = HEIGHT - V_PUNCH * sim.time
    assert measures.punch_position(sim) == pytest.approx(height, rel=1e-12)
    assert measures.die_area(sim) == pytest.approx(WIDTH * height, rel=1e-12)
    assert measures.relative_density(sim) == pytest.approx(sim.area.sum() / (WIDTH * height), rel=1e-12)
    forces = measures.wall_force_by_name(sim)
    assert list(forces) == ["bottom", "right", "top", "left"]
    for k, name in enumerate(forces):
        np.testing.assert_array_equal(forces[name], sim.wall_force[k])
        assert forces[name].shape == (2,)
    assert measures.punch_force(sim) == sim.wall_force[2, 1] > 0
    assert measures.n_active_contacts(sim) == int((sim.spike_force > 0).sum()) > 0
    assert measures.stage(sim) == ""


def test_measures_without_a_die_are_nan() -> None:
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    sim = (hh.SimulationBuilder().add_particle(hh.Particle.regular(8, 1.0, (0, 0), law))
           .add_wall(hh.Wall((-2, -1.5), (2, -1.5))).add_wall(hh.Wall((-2, 3), (2, 3), name="lid"))
           .integrator("overdamped_euler", dt=1e-3, translational_resistance=1.0,
                       rotational_resistance=1.0).build())
    for f in (measures.die_area, measures.relative_density, measures.punch_position,
              measures.axial_stress):
        assert math.isnan(f(sim))
    assert list(measures.wall_force_by_name(sim)) == ["wall0", "lid"]
    assert measures.area_ratio(sim) == 1.0
    assert columns_for(sim.walls.names)[4:8] == ["F_wall0_x", "F_wall0_y", "F_lid_x", "F_lid_y"]
