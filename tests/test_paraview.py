"""`hedgehog paraview DIR` and its pvpython script: the command it builds, its errors, and, where ParaView is
installed, the series loaded by ParaView's own PVD reader, its measurements, and screenshots of a run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from hedgehog import paraview
from hedgehog.cli import main
from hedgehog.errors import ValidationError
from hedgehog.io import read_pvd, read_vtu
from hedgehog.io.datasets import SERIES, TABLES
from hedgehog.paraview import open_run as script

PVPYTHON = shutil.which("pvpython")
needs_paraview = pytest.mark.skipif(
    PVPYTHON is None, reason="ParaView's pvpython is not installed here (ParaView >= 5.10; e.g. `apt install "
                             "paraview`); the same files are read by VTK's own reader in test_vtk_output.py")


def fake_exe(folder: Path, name: str) -> Path:
    exe = folder / name
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(0o755)
    return exe


def test_the_gui_runs_the_script_with_the_run_folder(compaction_run: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    gui = fake_exe(tmp_path, "paraview")
    cmd, env = paraview.command(compaction_run)
    assert cmd == [str(gui), f"--script={paraview.SCRIPT}"]
    assert env["HEDGEHOG_RUN_DIR"] == str(compaction_run.resolve())
    assert paraview.SCRIPT.is_file() and paraview.SCRIPT.parent.name == "paraview"


def test_screenshots_run_pvpython_under_xvfb_without_a_display(compaction_run: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    pv = fake_exe(tmp_path, "pvpython")
    cmd, _ = paraview.command(compaction_run, screenshot="a.png", times=[1.0, 2.5], size=(800, 600))
    tail = [str(pv), str(paraview.SCRIPT), str(compaction_run.resolve()), "--screenshot",
            str(Path("a.png").resolve()), "--time", "1.0", "2.5", "--size", "800", "600"]
    assert cmd == tail
    xvfb = fake_exe(tmp_path, "xvfb-run")
    cmd, _ = paraview.command(compaction_run, screenshot="a.png", times=[1.0, 2.5], size=(800, 600))
    assert cmd == [str(xvfb), "-a", "-s", "-screen 0 1920x1200x24", *tail]
    big = paraview.command(compaction_run, screenshot="a.png", size=(2400, 1000))[0]
    assert big[:4] == [str(xvfb), "-a", "-s", "-screen 0 2400x1200x24"]
    monkeypatch.setenv("DISPLAY", ":0")
    assert paraview.command(compaction_run, screenshot="a.png", times=[1.0, 2.5], size=(800, 600))[0] == tail


def test_without_paraview_the_command_says_what_to_do(compaction_run: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    assert main(["paraview", str(compaction_run)]) == 1
    err = capsys.readouterr().err
    assert "paraview not found" in err and "particles.pvd" in err and str(paraview.SCRIPT) in err
    assert main(["paraview", str(compaction_run), "--screenshot", "x.png"]) == 1
    assert "pvpython not found" in capsys.readouterr().err


def test_a_folder_without_frames_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValidationError, match=r"no particles\.pvd"):
        paraview.command(tmp_path)
    assert main(["paraview", str(tmp_path), "--dry-run"]) == 1
    assert "no particles.pvd" in capsys.readouterr().err


def test_the_script_imports_without_paraview_and_needs_a_folder(monkeypatch: pytest.MonkeyPatch) -> None:
    assert script.SERIES == SERIES and set(script.SHOWN) <= set(SERIES)
    monkeypatch.delenv("HEDGEHOG_RUN_DIR", raising=False)
    with pytest.raises(SystemExit):
        script.main([])
    text = paraview.SCRIPT.read_text()
    assert "import hedgehog" not in text and "from hedgehog" not in text, "pvpython has no hedgehog"


CHECK = textwrap.dedent("""
    import json, sys
    from paraview import simple as pv
    from paraview import servermanager as sm
    run, expected = sys.argv[1], json.loads(sys.argv[2])
    out = {}
    for name, (where, arrays) in expected.items():
        r = pv.PVDReader(FileName=f"{run}/{name}.pvd")
        data = r.PointData if where == "point" else r.CellData
        out[name] = {"arrays": sorted(data.keys()), "times": list(r.TimestepValues),
                     "fields": sorted(r.FieldData.keys())}
        if name == "particles":
            t = r.TimestepValues[-1]
            size = pv.CellSize(Input=r)
            size.ComputeArea = 1
            integ = pv.IntegrateVariables(Input=r)
            integ.UpdatePipeline(t)
            size.UpdatePipeline(t)
            cells = sm.Fetch(size)
            import numpy as np
            from vtkmodules.util.numpy_support import vtk_to_numpy
            area = vtk_to_numpy(cells.GetCellData().GetArray("Area"))
            pid = vtk_to_numpy(cells.GetCellData().GetArray("particle_id"))
            out[name]["areas"] = np.bincount(pid, weights=area).tolist()
            out[name]["integrated"] = sm.Fetch(integ).GetCellData().GetArray("Area").GetValue(0)
    over_time = sm.Fetch(pv.PlotDataOverTime(Input=pv.PVDReader(FileName=f"{run}/centres.pvd")))
    stats = over_time.GetBlock(0)
    out["over_time"] = {"rows": stats.GetNumberOfRows(),
                        "columns": [stats.GetColumnName(k) for k in range(stats.GetNumberOfColumns())]}
    print("RESULT" + json.dumps(out))
""")


def _display_alive(name: str) -> bool:
    """Whether ``name`` (``:N`` or ``host:N.S``) names an X server: a local one by its socket."""
    if not name:
        return False
    host, _, rest = name.partition(":")
    if host not in ("", "unix"):
        return True
    number = rest.split(".")[0]
    return number.isdigit() and Path(f"/tmp/.X11-unix/X{number}").exists()


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    """An X display for ParaView's renderer: $DISPLAY if its server is there, else a private Xvfb
    on a display it picks itself (a $DISPLAY left over from a server that is gone would abort
    ParaView)."""
    if _display_alive(os.environ.get("DISPLAY", "")):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("ParaView renders through X: no $DISPLAY and no Xvfb (e.g. `apt install xvfb`)")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write_fd), "-screen", "0", "1600x1200x24", "-nolisten",
                             "tcp"], pass_fds=(write_fd,), stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as fh:
        number = fh.readline().strip()
    try:
        assert number, "Xvfb did not start"
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def pvpython(args: list[str], tmp_path: Path, display: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PVPYTHON, *args], capture_output=True, text=True, timeout=300, check=False,
                          cwd=tmp_path, env=dict(os.environ, DISPLAY=display))


@needs_paraview
def test_paraview_loads_every_series_with_its_arrays_measures_areas_and_plots_over_time(compaction_run: Path,
                                                                                        tmp_path: Path,
                                                                                        display: str) -> None:
    (tmp_path / "check.py").write_text(CHECK)
    expected = {name: (where, [a.name for a in arrays]) for name, (arrays, where, _) in TABLES.items()}
    args = [str(tmp_path / "check.py"), str(compaction_run), json.dumps(expected)]
    proc = pvpython(args, tmp_path, display)
    assert proc.returncode == 0, proc.stderr
    (line,) = [x for x in proc.stdout.splitlines() if x.startswith("RESULT")]
    got = json.loads(line[len("RESULT"):])
    for name, (_, arrays) in expected.items():
        assert got[name]["arrays"] == sorted(arrays)
        assert got[name]["times"] == [t for t, _ in read_pvd(compaction_run / f"{name}.pvd")]
        assert {"TimeValue", "step", "stage", "array_units"} <= set(got[name]["fields"])
    last = read_pvd(compaction_run / "particles.pvd")[-1][1]
    g = read_vtu(last)
    exact = np.zeros(int(g.cell_data["particle_id"].max()) + 1)
    exact[g.cell_data["particle_id"]] = g.cell_data["area"]
    np.testing.assert_allclose(got["particles"]["areas"], exact, rtol=1e-12)
    # Plot Data Over Time on the centres shows every per-particle array, one row per frame
    assert got["over_time"]["rows"] == len(read_pvd(compaction_run / "centres.pvd"))
    columns = set(got["over_time"]["columns"])
    assert {"avg(pressure)", "max(plastic_strain_mean)", "avg(coordination)"} <= columns
    assert got["particles"]["integrated"] == pytest.approx(exact.sum(), rel=1e-12)


@needs_paraview
def test_hedgehog_paraview_saves_screenshots_of_a_run(compaction_run: Path, tmp_path: Path, display: str,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DISPLAY", display)
    times = [t for t, _ in read_pvd(compaction_run / "particles.pvd")]
    shot = tmp_path / "run.png"
    cmd, env = paraview.command(compaction_run, screenshot=str(shot), times=[times[0], times[-3]],
                                size=(600, 450))
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == [str(tmp_path / "run_0.png"), str(tmp_path / "run_1.png")]
    for k in (0, 1):
        img = imread(tmp_path / f"run_{k}.png")[..., :3]
        assert img.shape[:2] == (450, 600)
        grey = np.all(np.abs(img - 0.45) < 0.03, axis=-1).sum()
        white = np.all(img > 0.97, axis=-1).sum()
        coloured = (img.max(axis=-1) - img.min(axis=-1) > 0.2).sum()
        assert grey > 500, "the walls are grey"
        assert white > 0.3 * img.shape[0] * img.shape[1], "a white background"
        assert coloured > 2000, "the particles are coloured"
