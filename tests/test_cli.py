"""The ``hedgehog`` command end to end: run, check, plot, plugins, --version, --help, errors."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest

import hedgehog
from hedgehog.cli import main
from hedgehog.config import parse_config
from hedgehog.io.datasets import SERIES
from hedgehog.io.history import read_history
from hedgehog.io.vtu import read_pvd
from hedgehog.runner import run
from tests.configs import die_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

TINY = die_config(description="tiny CLI test", output="frame_period = 200\nhistory_period = 5")


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def test_run_writes_the_output_folder_and_prints_the_summary(tiny: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(tiny), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    for fragment in ("kappa = n (E A / r) dt / r_t", "Lambda = r_t v_punch", "F_bottom / F_top",
                     "largest per-step strain increment", "particles outside the die: 0",
                     "stage compact", "stage hold", "stage unload", "particles.pvd", "Heckel fit"):
        assert fragment in text
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished" and info["hedgehog_version"] == hedgehog.__version__
    assert info["seed"] == 2 and info["config"]["particles"]["count"] == 4
    assert [s["name"] for s in info["stages"]] == ["compact", "hold", "unload"]
    assert [s["reason"] for s in info["stages"]] == ["target density", "steps", "unloaded"]
    assert set(info["wall_clock_per_stage"]) == {"compact", "hold", "unload"}
    assert info["started"] <= info["finished"]
    assert info["diagnostics"]["kappa"] == pytest.approx(0.5, rel=0.02)  # r: mean actual spike length
    assert info["diagnostics"]["Lambda"] == pytest.approx(2.0, rel=1e-9)
    assert info["provenance"]["spike_laws"][0]["name"] == "prandtl"
    assert info["provenance"]["writers"]["vtk"]["class"] == "hedgehog.writers.vtk:VTKFrames"
    (dist,) = dict.fromkeys(importlib.metadata.packages_distributions()["hedgehog"])
    version = importlib.metadata.version(dist)
    assert info["packages"]["hedgehog"] == [{"distribution": dist, "version": version}]
    assert [d["distribution"] for d in info["packages"]["hedgehog_plugins"]] == \
        list(dict.fromkeys(importlib.metadata.packages_distributions()["hedgehog_plugins"]))
    hist = read_history(out / "history.csv")
    steps = info["steps"]
    assert hist["step"][0] == 0 and hist["step"][-1] == steps, "initial and final states recorded"
    stages = list(dict.fromkeys(hist["stage"][1:].tolist()))
    assert stages == ["compact", "hold", "unload"]
    comp = hist["stage"] == "compact"
    assert np.all(np.diff(hist["punch_position"][comp]) < 0)
    assert info["stages"][0]["end_relative_density"] >= 0.45
    frames = read_pvd(out / "particles.pvd")
    times = [t for t, _ in frames]
    assert all(f.exists() for _, f in frames) and times == sorted(times) and len(frames) >= 2
    assert times[-1] == pytest.approx(info["time"])
    names = {p.name for p in (out / "figures").glob("*.png")}
    assert {"forces.png", "area.png", "compaction.png", "snapshots.png"} <= names
    assert main(["plot", str(out)]) == 0
    assert "forces.png" in capsys.readouterr().out
    stale = out / "frames" / "particles_99999999.vtu"
    stale.write_text("from an older run")
    capsys.readouterr()
    assert main(["run", str(tiny), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert "holds the outputs of an earlier run (status finished" in err[0] and "--overwrite" in err[1]
    assert stale.exists()
    assert main(["run", str(tiny), "--out", str(out), "--no-progress", "--overwrite"]) == 0
    assert not stale.exists() and not list(out.glob(".hedgehog-replaced-*"))
    assert sorted((out / "frames").glob("*.vtu")) == sorted(
        f for name in SERIES for _, f in read_pvd(out / f"{name}.pvd"))


def test_check_validates_without_running(tiny: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(tiny)]) == 0
    out = capsys.readouterr().out
    assert "valid" in out and "4 particles" in out and "kappa = 0.49" in out and "Lambda = 2 " in out
    assert not (tiny.parent / "tiny_out").exists()


def test_config_error_is_one_line_on_stderr_with_exit_2(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("count = 4", "count = -4"))
    assert main(["check", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("hedgehog: error: particles.count: must be an integer >= 1")
    assert main(["run", str(tmp_path / "missing.toml")]) == 1
    assert "cannot be read" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "nowhere")]) == 1
    assert "is not a directory" in capsys.readouterr().err


def test_version_and_help_on_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    plugins = importlib.metadata.version("hedgehog-dem-plugins")
    expected = f"hedgehog-dem {hedgehog.__version__} (hedgehog-dem-plugins {plugins})"
    assert capsys.readouterr().out.strip() == expected
    assert hedgehog.__version__ == importlib.metadata.version("hedgehog-dem")
    for sub in ([], ["run"], ["check"], ["plot"], ["plugins"]):
        with pytest.raises(SystemExit) as info:
            main([*sub, "--help"])
        assert info.value.code == 0
        assert "usage: hedgehog" in capsys.readouterr().out
    assert main([]) == 1


def test_plugins_lists_builtin_implementations(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    for name in ("prandtl", "overdamped_euler", "nsquared", "none", "hedgehog.writers (4)", "vtk", "history",
                 "checkpoint", "figures"):
        assert name in out


def test_console_script_runs_in_a_subprocess(tiny: Path, tmp_path: Path) -> None:
    exe = shutil.which("hedgehog")
    assert exe is not None, "the console script is installed with the package (pip install -e .)"
    out = tmp_path / "sub"
    proc = subprocess.run([exe, "run", str(tiny), "--out", str(out)], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "quasi-static diagnostics" in proc.stdout
    assert json.loads((out / "run.json").read_text())["status"] == "finished"


def test_paper_poc_shows_the_papers_three_facts(tmp_path: Path) -> None:
    """The paper's section 5: bottom wall force rises, left wall force rises, total area decreases.

    Shortened: the compaction stops at relative density 0.7 instead of 0.8 and there is no unloading.
    """
    data = tomllib.loads((EXAMPLES / "paper_poc.toml").read_text())
    data["die"]["stages"] = [{**data["die"]["stages"][0], "until_density": 0.7}]
    data["output"] = {"formats": ["history"], "history_period": 10}
    result = run(parse_config(data, source="paper_poc.toml"), tmp_path / "poc", progress=False)
    hist = read_history(tmp_path / "poc" / "history.csv")
    n = len(hist["time"])
    first, last = slice(0, n // 5), slice(n - n // 5, n)
    bottom = -hist["F_bottom_y"]
    left = -hist["F_left_x"]
    assert np.mean(bottom[first]) == 0.0 and np.mean(bottom[last]) > 0.0
    assert np.mean(left[last]) > 10 * max(np.mean(left[first]), 1e-12)
    assert bottom[-1] > 0 and left[-1] > 0
    area = hist["area_ratio"]
    assert area[0] == pytest.approx(1.0) and area[-1] < 0.99
    assert np.mean(area[last]) < np.mean(area[first])
    sim = result.sim
    assert np.sum(sim.free_area) < np.sum(sim.initial_area), "plastic flow lost area for good (Fig. 6)"
    assert result.diagnostics.particles_outside == 0


def test_ctrl_c_completes_the_outputs_and_exits_130(tiny: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from hedgehog.diagnostics import Monitor

    original = Monitor.__call__

    def interrupt_at_step_30(self: Monitor, sim: object) -> bool:
        if sim.timestep == 30:  # type: ignore[attr-defined]
            raise KeyboardInterrupt
        return original(self, sim)  # type: ignore[arg-type]

    monkeypatch.setattr(Monitor, "__call__", interrupt_at_step_30)
    out = tmp_path / "int"
    assert main(["run", str(tiny), "--out", str(out), "--no-progress"]) == 130
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and info["error"] == "interrupted at step 30"
    assert info["stages"][0]["reason"] == "interrupted" and info["stages"][0]["end_step"] == 30
    assert read_history(out / "history.csv")["step"][-1] == 30
    assert "interrupted" in capsys.readouterr().err
