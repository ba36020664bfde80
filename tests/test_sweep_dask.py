"""Sweeps and calibration on real Dask clusters: a LocalCluster from one command, a scheduler and
workers started as separate processes (the distributed path, by address), a worker killed mid-sweep,
and a synthetic calibration that recovers its known parameters."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from configs import die_config
from dask.distributed import Client
from dask_cluster import DASK, cluster

import hedgehog
from hedgehog.cli import main

BASE = tomllib.loads(die_config(output='formats = ["history"]'))
ROOT = Path(__file__).resolve().parents[1]


def _toml_value(v: object) -> str:
    return json.dumps(v)


def write_sweep(path: Path, grid: dict[str, list[object]], seeds: list[int] | None = None) -> Path:
    """A sweep file over the small die of tests/configs.py (written beside it as base.toml)."""
    (path.parent / "base.toml").write_text(die_config(output='formats = ["history"]'))
    lines = ['base = "base.toml"', f'out = "{path.parent / "out"}"']
    if seeds:
        lines.append(f"seeds = {seeds}")
    lines.append("[grid]")
    lines += [f'"{k}" = {_toml_value(v)}' for k, v in grid.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _table(out: Path) -> pd.DataFrame:
    df = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert list(csv.columns) == list(df.columns) and len(csv) == len(df)
    pd.testing.assert_series_equal(csv["status"], df["status"])
    return df


def test_sweep_from_one_command_on_a_local_cluster(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    f = write_sweep(tmp_path / "sweep.toml", {"material.yield_stress": [4.0, 6.0],
                                              "particles.packing_fraction": [0.3, 0.95]})
    status = main(["sweep", str(f), "--workers", "2", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1
    assert err[-1].startswith("hedgehog: error: 2 of 4 runs did not finish")
    df = _table(tmp_path / "out")
    assert list(df["run"]) == [0, 1, 2, 3]
    assert list(df["material.yield_stress"]) == [4.0, 4.0, 6.0, 6.0]
    assert list(df["particles.packing_fraction"]) == [0.3, 0.95, 0.3, 0.95]
    assert list(df["status"]) == ["finished", "failed", "finished", "failed"]
    assert df.loc[1, "error"].startswith("particles.packing_fraction: 4 particles (packing fraction 0.95)")
    assert (df["seed"] == BASE["particles"]["seed"]).all()
    ok = df[df["status"] == "finished"]
    assert (ok["max_density"] > 0.44).all() and (ok["peak_punch_force"] > 0).all()
    assert (ok["wall_time"] > 0).all() and ok["worker"].str.startswith("tcp://127.0.0.1").all()
    # a stiffer slider needs a larger force to the same density (same packing, same seed)
    assert ok["peak_axial_stress"].iloc[1] > ok["peak_axial_stress"].iloc[0]
    for run_dir, values in zip(df["run_dir"], df["material.yield_stress"], strict=True):
        run_json = Path(run_dir) / "run.json"
        info = json.loads(run_json.read_text()) if run_json.exists() else {}
        point = json.loads((Path(run_dir) / "sweep_point.json").read_text())
        assert point["values"]["material.yield_stress"] == values
        if info:
            assert info["config"]["materials"][0]["params"]["yield_stress"] == values
    assert (tmp_path / "out" / "compaction_curves.png").stat().st_size > 0
    sweep_json = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert sweep_json["status"] == "finished" and sweep_json["workers"] == 2
    assert [r["values"] for r in sweep_json["runs"]] == df[["material.yield_stress",
                                                            "particles.packing_fraction"]].to_dict("records")


def test_a_bad_axis_stops_the_command_before_any_run(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    f = write_sweep(tmp_path / "sweep.toml", {"material.yield_stress": [4.0, 0.0]})
    assert main(["sweep", str(f), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hedgehog: error: material.yield_stress: must be finite and > 0, got 0.0 "
                   "(sweep run 1: material.yield_stress = 0.0)"]
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed beside python")
def test_sweep_through_a_scheduler_address_and_rerun(tmp_path: Path) -> None:
    f = write_sweep(tmp_path / "sweep.toml", {"material.yield_stress": [4.0, 6.0]}, seeds=[2, 3])
    with cluster(tmp_path, workers=2) as c:
        df = hedgehog.sweep(f, scheduler=c.address, progress=False)
        assert list(df["status"]) == ["finished"] * 4
        assert list(df["seed"]) == [2, 3, 2, 3]
        assert not df["reused"].any()
        with Client(c.address) as client:
            addresses = set(client.scheduler_info()["workers"])
        assert len(addresses) == 2 and set(df["worker"]) <= addresses  # the separate worker processes
        stamps = {r: os.stat(Path(r) / "run.json").st_mtime_ns for r in df["run_dir"]}
        again = hedgehog.sweep(f, scheduler=c.address, progress=False)
        assert again["reused"].all() and list(again["status"]) == ["finished"] * 4
        assert stamps == {r: os.stat(Path(r) / "run.json").st_mtime_ns for r in df["run_dir"]}
        pd.testing.assert_series_equal(again["peak_axial_stress"], df["peak_axial_stress"])
        # one changed value: only its two runs run again
        write_sweep(tmp_path / "sweep.toml", {"material.yield_stress": [4.0, 7.0]}, seeds=[2, 3])
        changed = hedgehog.sweep(f, scheduler=c.address, progress=False)
        assert list(changed["reused"]) == [True, True, False, False]
        assert list(changed["status"]) == ["finished"] * 4


def _finished(out: Path) -> list[str]:
    done = []
    for run_json in sorted((out / "runs").glob("run_*/run.json")):
        try:
            if json.loads(run_json.read_text()).get("status") == "finished":
                done.append(run_json.parent.name)
        except ValueError:
            pass
    return done


@pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed beside python")
def test_killing_the_worker_mid_sweep_keeps_finished_runs_and_a_rerun_completes(tmp_path: Path) -> None:
    f = write_sweep(tmp_path / "sweep.toml", {"material.yield_stress": [3.0, 4.0, 5.0, 6.0]}, seeds=[1, 2])
    out = tmp_path / "out"
    with cluster(tmp_path, workers=1) as c:
        command = [sys.executable, "-m", "hedgehog.cli", "sweep", str(f), "--scheduler", c.address,
                   "--no-progress"]
        proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 120
            while len(_finished(out)) < 2 and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.02)
            os.killpg(c.workers[0].pid, signal.SIGKILL)
            c.workers[0].wait(10)
            before = _finished(out)
            assert 2 <= len(before) < 8
            time.sleep(1.0)  # no worker: nothing more can finish
            assert _finished(out) == before
            proc.send_signal(signal.SIGTERM)  # a batch system (or the user) stops the stalled sweep
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, err.decode()
        df = _table(out)
        assert len(df) == 8
        finished = set(df.loc[df["status"] == "finished", "run_dir"].map(lambda p: Path(p).name))
        assert finished == set(before)
        assert set(df.loc[df["status"] != "finished", "status"]) == {"pending"}
        stamps = {r: os.stat(out / "runs" / r / "run.json").st_mtime_ns for r in before}

        c.start_worker("w1")
        c.wait_for_workers(1)
        again = hedgehog.sweep(f, scheduler=c.address, progress=False)
    assert list(again["status"]) == ["finished"] * 8
    assert set(again.loc[again["reused"], "run_dir"].map(lambda p: Path(p).name)) == set(before)
    assert stamps == {r: os.stat(out / "runs" / r / "run.json").st_mtime_ns for r in before}


def test_synthetic_calibration_recovers_both_parameters(tmp_path: Path) -> None:
    base = tomllib.loads((ROOT / "examples" / "calibrate_die.toml").read_text())
    base["particles"]["count"] = 4
    base["die"]["width"] = 4.0
    base["die"]["stages"][0]["until_density"] = 0.76
    base["integrator"].update(dt=0.15625, translational_resistance=392.7, rotational_resistance=392.7)
    true = {"material.yield_stress": 5.0, "material.isotropic_modulus": 150.0}
    doc = {"base": base, "out": str(tmp_path / "cal"), "seeds": [1, 2],
           "parameters": {"material.yield_stress": {"initial": 4.2, "min": 1.0, "max": 20.0},
                          "material.isotropic_modulus": {"initial": 120.0, "min": 0.0, "max": 600.0}},
           "target": {"synthetic": true, "densities": {"start": 0.6, "stop": 0.74, "num": 8},
                      "lateral": True},
           "optimiser": {"difference": "forward", "diff_step": 0.02, "xtol": 3e-3, "max_evaluations": 30}}
    df = hedgehog.calibrate(doc, workers=2, progress=False)
    info = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    for key, value in true.items():
        p = info["parameters"][key]
        assert p["true"] == value
        assert abs(p["fitted"] / value - 1.0) < 0.02, (key, p)
        assert df.loc[key, "fitted"] == p["fitted"]
        assert p["uncertainty"] > 0 and math.isfinite(p["uncertainty"])
    history = pd.read_csv(tmp_path / "cal" / "fit_history.csv")
    assert info["n_candidates"] == len(history) and info["n_fit_runs"] == 2 * len(history)
    assert info["n_target_runs"] == 2 and info["n_runs"] == info["n_fit_runs"] + 2
    assert history["cost"].min() == pytest.approx(info["cost"])
    assert history["cost"].iloc[0] > 100 * info["cost"]
    target = pd.read_csv(tmp_path / "cal" / "target.csv")
    assert list(target.columns[:3]) == ["relative_density", "axial_stress", "lateral_stress"]
    assert (tmp_path / "cal" / "calibration.png").stat().st_size > 0
