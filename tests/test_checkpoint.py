"""Checkpoint and restart: exact continuation (as LAMMPS and GROMACS test their restarts), the
file format's checks, and the command line (step limit, SIGTERM to a subprocess, resume)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hedgehog.cli import main
from hedgehog.config import parse_config
from hedgehog.errors import CheckpointError, ValidationError
from hedgehog.io import checkpoint as ckpt
from hedgehog.io.datasets import SERIES
from hedgehog.io.vtu import read_pvd
from hedgehog.runner import resume, run
from tests.configs import die_config

TINY = die_config(description="restart test", output="""frame_period = 150
history_period = 7
checkpoint_period = 100
formats = ["vtk", "history"]""")


def tiny_config(**output: object):
    import tomllib

    data = tomllib.loads(TINY)
    data["output"].update(output)
    return parse_config(data)


def records(ck: ckpt.Checkpoint) -> list[dict]:
    """The stage records without their wall-clock times (the only thing a restart may change)."""
    recs = json.loads(ck.arrays["controller.records"].tobytes().decode())
    for r in recs:
        r.pop("wall_clock")
    return recs


def assert_same_run(a: Path, b: Path, frames: bool = True) -> None:
    """Two run folders hold bit-identical final state, the same history lines and the same frames."""
    ca, cb = ckpt.load(a / ckpt.CHECKPOINT), ckpt.load(b / ckpt.CHECKPOINT)
    assert ca.step == cb.step
    assert sorted(ca.arrays) == sorted(cb.arrays)
    for k in ca.arrays:
        if k == "controller.records":
            assert records(ca) == records(cb)
            continue
        x, y = ca.arrays[k], cb.arrays[k]
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), f"{k} differs after the restart"
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
    if frames:
        for name in SERIES:
            pa, pb = read_pvd(a / f"{name}.pvd"), read_pvd(b / f"{name}.pvd")
            assert [(t, f.name) for t, f in pa] == [(t, f.name) for t, f in pb]
            for (_, fa), (_, fb) in zip(pa, pb, strict=True):
                assert fa.read_bytes() == fb.read_bytes(), fa.name
        names = [sorted(p.name for p in (d / "frames").iterdir()) for d in (a, b)]
        assert names[0] == names[1]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted run (compact 0-779, hold -799, unload -818 steps)."""
    out = tmp_path_factory.mktemp("ref")
    res = run(tiny_config(), out, progress=False)
    assert [r.reason for r in res.stages] == ["target density", "steps", "unloaded"]
    return out


def test_resume_mid_stage_is_exact(reference: Path, tmp_path: Path) -> None:
    res = run(tiny_config(), tmp_path, progress=False, max_steps=400)
    assert res.sim.timestep == 400
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "stopped"
    again = resume(tmp_path, progress=False)
    assert [r.reason for r in again.stages] == ["target density", "steps", "unloaded"]
    assert_same_run(reference, tmp_path)
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["status"] == "finished" and info["resumed"][0]["step"] == 400


def test_chained_resumes_across_stages_are_exact(reference: Path, tmp_path: Path) -> None:
    """Stopped mid-compaction at a frame step, then mid-hold at a history step, then run to the end."""
    run(tiny_config(), tmp_path, progress=False, max_steps=300)
    mid = resume(tmp_path, steps=491, progress=False)
    assert mid.sim.timestep == 791 == 7 * 113 and mid.sim.metadata["stage"] == "hold"
    resume(tmp_path, progress=False)
    assert_same_run(reference, tmp_path)
    done = resume(tmp_path, progress=False)  # a finished run: nothing to do, nothing changes
    assert done.sim.timestep == 818
    assert_same_run(reference, tmp_path)


def test_two_n_equals_n_plus_n(tmp_path: Path) -> None:
    """A run of 2N steps and a run of N steps resumed for N more (N at a period-free step)."""
    a, b = tmp_path / "a", tmp_path / "b"
    run(tiny_config(), a, progress=False, max_steps=2 * 257)
    run(tiny_config(), b, progress=False, max_steps=257)
    resume(b, steps=257, progress=False)
    assert_same_run(a, b)


def test_previous_checkpoint_is_kept_and_resumable(reference: Path, tmp_path: Path) -> None:
    run(tiny_config(), tmp_path, progress=False, max_steps=250)
    assert ckpt.load(tmp_path / ckpt.CHECKPOINT).step == 250
    assert ckpt.load(tmp_path / ckpt.PREVIOUS).step == 200
    resume(tmp_path, previous=True, progress=False)
    assert_same_run(reference, tmp_path)


def test_truncated_checkpoint_is_refused_and_previous_offered(tmp_path: Path) -> None:
    run(tiny_config(), tmp_path, progress=False, max_steps=250)
    path = tmp_path / ckpt.CHECKPOINT
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as exc:
        resume(tmp_path, progress=False)
    msg = str(exc.value)
    assert str(path) in msg and "truncated" in msg
    assert "checkpoint.prev.npz (step 200)" in exc.value.suggestion and "--previous" in exc.value.suggestion
    assert main(["resume", str(tmp_path), "--no-progress", "--steps", "1"]) == 1
    assert main(["resume", str(tmp_path), "--no-progress", "--previous", "--steps", "1"]) == 0
    assert (tmp_path / "checkpoint.skipped.npz").read_bytes() == data[: len(data) // 2]
    assert ckpt.load(tmp_path / ckpt.CHECKPOINT).step == 201
    assert ckpt.load(tmp_path / ckpt.PREVIOUS).step == 200


def test_corrupted_payload_is_refused(tmp_path: Path) -> None:
    """A flipped byte (zip CRC) and a rewritten entry (SHA-256 of the content) are both caught."""
    run(tiny_config(formats=["history"]), tmp_path, progress=False, max_steps=120)
    path = tmp_path / ckpt.CHECKPOINT
    good = path.read_bytes()
    blob = bytearray(good)
    k = good.index(b"state.center") + 200
    blob[k] ^= 0xFF
    path.write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="corrupted"):
        ckpt.load(path)
    path.write_bytes(good)
    with np.load(path) as z:
        entries = {n: z[n] for n in z.files}
    entries["state.center"] = entries["state.center"] + 1e-12
    with zipfile.ZipFile(path, "w") as zf:
        for name, arr in entries.items():
            with zf.open(name + ".npy", "w") as fh:
                np.lib.format.write_array(fh, arr)
    with pytest.raises(CheckpointError, match="SHA-256"):
        ckpt.load(path)
    (tmp_path / "other.npz").write_bytes(b"not a zip at all")
    with pytest.raises(CheckpointError, match=r"other\.npz"):
        ckpt.load(tmp_path / "other.npz")


def test_checkpoint_of_another_config_is_refused(tmp_path: Path) -> None:
    run(tiny_config(formats=["history"]), tmp_path, progress=False, max_steps=10)
    ck = ckpt.load(tmp_path / ckpt.CHECKPOINT)
    from hedgehog.runner import build_simulation

    other = parse_config({**json.loads(ck.meta["config_document"]),
                          "particles": {**json.loads(ck.meta["config_document"])["particles"], "seed": 3}})
    with pytest.raises(CheckpointError, match="differs"):
        ckpt.restore_into(ck, build_simulation(other))


def test_checkpoint_written_atomically_at_stage_ends(tmp_path: Path) -> None:
    """checkpoint_period = checkpoint_interval = 0: only stage ends and the end; no temporary file is left."""
    res = run(tiny_config(checkpoint_period=0, checkpoint_interval=0, formats=["history"]), tmp_path,
              progress=False)
    assert ckpt.load(tmp_path / ckpt.CHECKPOINT).step == res.sim.timestep == res.stages[-1].end_step
    assert ckpt.load(tmp_path / ckpt.PREVIOUS).step == res.stages[1].end_step
    assert not list(tmp_path.glob(".*.tmp"))
    header = ckpt.load(tmp_path / ckpt.CHECKPOINT).header
    assert header["format_version"] == ckpt.FORMAT_VERSION and len(header["sha256"]) == 64


def test_timed_checkpoint_every_step_when_the_interval_has_passed(tmp_path: Path) -> None:
    """checkpoint_period = 0 and an interval shorter than a step: every step is checkpointed, so
    the previous checkpoint is the step before the last (what a killed long run keeps)."""
    res = run(tiny_config(checkpoint_period=0, checkpoint_interval=1e-9, formats=["history"]), tmp_path,
              progress=False, max_steps=40)
    assert ckpt.load(tmp_path / ckpt.CHECKPOINT).step == res.sim.timestep == 40
    assert ckpt.load(tmp_path / ckpt.PREVIOUS).step == 39


def test_checkpoint_due_by_steps_or_by_wall_time(monkeypatch: pytest.MonkeyPatch) -> None:
    import hedgehog.writers.checkpoint as module

    clock = [100.0]
    monkeypatch.setattr(module.time, "monotonic", lambda: clock[0])
    w = module.Checkpoints(period=50, interval=30.0)
    w.saved_at = clock[0]
    assert w.due(50) and w.due(100) and not w.due(51)
    clock[0] = 129.9
    assert not w.due(51)
    clock[0] = 130.0
    assert w.due(51)
    assert not module.Checkpoints(period=0, interval=0).due(7)
    with pytest.raises(ValidationError, match=r"output\.checkpoint\.interval.*>= 0"):
        module.Checkpoints(interval=-1.0)


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > end:
            raise AssertionError(f"{path} did not appear")
        time.sleep(0.05)


def test_cli_step_limit_and_sigterm_then_resume(tmp_path: Path) -> None:
    """`hedgehog run --steps`, a SIGTERM to a running `hedgehog resume`, and `hedgehog resume` again."""
    text = TINY.replace("checkpoint_period = 100", "checkpoint_period = 50")
    text = text.replace("steps = 20", "steps = 3000")
    cfg = tmp_path / "long.toml"
    cfg.write_text(text)
    ref = tmp_path / "ref"
    assert main(["run", str(cfg), "--out", str(ref), "--no-progress"]) == 0
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress", "--steps", "120"]) == 0
    assert ckpt.load(out / ckpt.CHECKPOINT).step == 120
    proc = subprocess.Popen([sys.executable, "-c", "from hedgehog.cli import main; import sys; "
                             "sys.exit(main(sys.argv[1:]))", "resume", str(out), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while ckpt.load(out / ckpt.CHECKPOINT).step < 900:  # in the hold stage, ~2900 steps from the end
        assert time.monotonic() < end and proc.poll() is None
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "interrupted" in err and "hedgehog resume" in err
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "signal 15" in info["error"]
    stopped = ckpt.load(out / ckpt.CHECKPOINT).step
    assert 900 <= stopped < 3700
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert_same_run(ref, out)


def test_ctrl_c_stops_after_the_step_with_a_checkpoint(reference: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A real SIGINT in the middle of a step's callbacks: the run stops after that step, checkpoints it."""
    from hedgehog.diagnostics import Monitor
    from hedgehog.runner import Interrupted

    original = Monitor.__call__

    def ctrl_c_at_step_50(self: Monitor, sim: object) -> bool:
        if sim.timestep == 50:  # type: ignore[attr-defined]
            signal.raise_signal(signal.SIGINT)
        return original(self, sim)  # type: ignore[arg-type]

    monkeypatch.setattr(Monitor, "__call__", ctrl_c_at_step_50)
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN where the suite runs as a background job
    with pytest.raises(Interrupted) as exc:
        run(tiny_config(), tmp_path, progress=False)
    assert exc.value.signum == signal.SIGINT
    assert ckpt.load(tmp_path / ckpt.CHECKPOINT).step == 50
    assert signal.getsignal(signal.SIGINT) is before  # the run put back the handler it found
    monkeypatch.setattr(Monitor, "__call__", original)
    resume(tmp_path, progress=False)
    assert_same_run(reference, tmp_path)
