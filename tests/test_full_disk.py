"""A full disk and other write errors (issue 17): a clear message, a last checkpoint where it fits,
``run.json`` marked failed with the reason, no partial line, no temporary file left; after space is
freed, ``hedgehog resume`` completes the run exactly.

The real thing on a small tmpfs (mounted where the test may: as root here; skipped elsewhere, with
the reason), and ``OSError(ENOSPC)`` injected into each writer everywhere.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from hedgehog.cli import main
from hedgehog.io import checkpoint as ckpt
from hedgehog.io.datasets import SERIES
from hedgehog.io.history import read_history
from hedgehog.io.vtk import read_pvd
from hedgehog.runner.folder import RESERVE_BYTES
from tests.folders import history_and_frames, write_config
from tests.test_bad_input import assert_one_line


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("disk_reference")
    assert main(["run", str(write_config(base)), "--out", str(base / "out"), "--no-progress"]) == 0
    return base / "out"


def assert_failed_cleanly(out: Path, err: str, want: str) -> dict:
    """One error line naming the file and the reason; run.json failed with it; whole files only."""
    lines = assert_one_line(err, want)
    assert "hedgehog resume" in lines[-1]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and want in info["error"]
    assert not [p for p in out.rglob("*.tmp")], "temporary files removed"
    history = (out / "history.csv").read_bytes()
    assert history.endswith(b"\n"), "no partial line"
    rows = history.split(b"\n")[1:-1]
    assert len(read_history(out / "history.csv")["step"]) == len(rows), "every line parses"
    assert all(f.is_file() for name in SERIES for _, f in read_pvd(out / f"{name}.pvd"))
    ckpt.load(out / ckpt.CHECKPOINT)
    return info


def _mount(where: Path, size: int) -> None:
    where.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.skip(
            f"cannot mount a tmpfs here (needs root and a sandbox that allows it): {done.stderr.strip()}"
        )


@pytest.fixture
def small_disk(tmp_path: Path, reference: Path) -> Iterator[Path]:
    """A tmpfs that holds the reserve and about half of the reference run's files."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    used = sum(
        p.stat().st_size for p in reference.rglob("*") if p.is_file() and p.name != ".hedgehog.reserve"
    )
    disk = tmp_path / "disk"
    _mount(disk, RESERVE_BYTES + used // 2)
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_tmpfs(
    small_disk: Path, reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = small_disk / "out"
    cfg = write_config(tmp_path)
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    info = assert_failed_cleanly(out, err, "No space left on device")
    assert "(ENOSPC)" in err and "free space on the disk" in err
    assert "is saved in" in info["error"] or "the last checkpoint (step" in info["error"]
    subprocess.run(["mount", "-o", "remount,size=8m", str(small_disk)], check=True)
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)


# -- injected errors ------------------------------------------------------------------------------
def _enospc(name: str) -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), name)


class _FillingFile:
    """A binary file whose writes fail with ENOSPC once ``budget`` bytes are written (after half a line)."""

    def __init__(self, fh, budget: list[int]) -> None:
        self._fh, self._budget = fh, budget

    def write(self, data) -> int:
        data = bytes(data)
        if self._budget[0] < len(data):
            self._fh.write(data[: len(data) // 2])
            self._fh.flush()
            raise _enospc(self._fh.name)
        self._budget[0] -= len(data)
        return self._fh.write(data)

    def __getattr__(self, name: str):
        return getattr(self._fh, name)


def test_enospc_in_the_history(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import builtins

    import hedgehog.io.history as history

    budget = [4000]

    def filling_open(path, mode="r", *args, **kwargs):
        fh = builtins.open(path, mode, *args, **kwargs)
        return _FillingFile(fh, budget) if "a" in mode or "w" in mode else fh

    monkeypatch.setattr(history, "open", filling_open, raising=False)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(write_config(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    info = assert_failed_cleanly(out, capsys.readouterr().err, "history.csv: cannot be written at step")
    assert "is saved in" in info["error"]
    monkeypatch.undo()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)


def test_enospc_in_a_frame(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import hedgehog.io.vtu as vtu

    real, calls = vtu._write_all, [0]

    def failing_write(fh, chunks):
        calls[0] += 1
        if calls[0] >= 17:  # the particles of the fifth frame, step 40 (four files a frame)
            fh.write(b"<?xml half a frame")
            raise _enospc(fh.name)
        return real(fh, chunks)

    monkeypatch.setattr(vtu, "_write_all", failing_write)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(write_config(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert_failed_cleanly(out, err, "particles_00000040.vtu: cannot be written at step 40")
    assert ".tmp" not in err, "the message names the frame, not its temporary file"
    monkeypatch.undo()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)


def test_enospc_in_every_checkpoint_after_the_first(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real, calls = ckpt.write, [0]

    def failing(path, *args, **kwargs):
        calls[0] += 1
        if calls[0] >= 3:
            raise _enospc(str(Path(path).with_name(".checkpoint.npz.abcdefgh.tmp")))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(ckpt, "write", failing)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(write_config(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    info = assert_failed_cleanly(out, capsys.readouterr().err, "checkpoint.npz: cannot be written at step 40")
    assert "the last checkpoint (step 20)" in info["error"]
    monkeypatch.undo()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)


def test_the_reserve_makes_room_for_the_last_run_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """When the disk is full at the end, the reserve is deleted and run.json is still marked failed."""
    import hedgehog.io.history as history
    import hedgehog.runner.loop as loop

    real_write, real_json, full = history.HistoryWriter._write, loop.write_run_json, [False]

    def history_fills(self, fh, line):
        if b"\n30," in b"\n" + line:
            full[0] = True
            raise _enospc(str(self.path))
        return real_write(self, fh, line)

    def run_json(path, data, **kw):
        if full[0] and (Path(path).parent / ".hedgehog.reserve").exists():
            raise _enospc(str(path))
        return real_json(path, data, **kw)

    monkeypatch.setattr(history.HistoryWriter, "_write", history_fills)
    monkeypatch.setattr(loop, "write_run_json", run_json)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(write_config(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    assert_failed_cleanly(out, capsys.readouterr().err, "history.csv: cannot be written at step 30")
    assert not (out / ".hedgehog.reserve").exists()
