"""The run folder (issue 17): refused output paths, one owner at a time, earlier outputs never mixed
with a new run's, a foreign checkpoint refused, damaged files found and repaired, a finished run left
as it is, stale temporaries removed, the memory estimate before any allocation."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from hedgehog.cli import main
from hedgehog.errors import CheckpointError
from hedgehog.io import checkpoint as ckpt
from hedgehog.runner import resources as est_module
from hedgehog.runner.folder import LOCK
from tests.configs import die_config
from tests.folders import SHORT, files, history_and_frames, write_config
from tests.test_bad_input import assert_one_line


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted short run."""
    base = tmp_path_factory.mktemp("reference")
    cfg = write_config(base)
    assert main(["run", str(cfg), "--out", str(base / "out"), "--no-progress"]) == 0
    assert not (base / "out" / ".hedgehog.reserve").exists(), "the reserve goes with the run"
    return base / "out"


def stopped(tmp_path: Path, steps: int = 47, name: str = "out", text: str = SHORT) -> Path:
    cfg = write_config(tmp_path, text, name=f"{name}.toml")
    out = tmp_path / name
    assert main(["run", str(cfg), "--out", str(out), "--no-progress", "--steps", str(steps)]) == 0
    return out


def refused(capsys: pytest.CaptureFixture[str], argv: list[str], want: str) -> list[str]:
    capsys.readouterr()
    assert main(argv) == 1
    return assert_one_line(capsys.readouterr().err, want)


# -- output paths -----------------------------------------------------------------------------
def test_out_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    (tmp_path / "f").write_text("x")
    refused(capsys, ["run", str(cfg), "--out", str(tmp_path / "f")], "--out")
    refused(
        capsys, ["run", str(cfg), "--out", str(tmp_path / "f"), "--no-progress"], "is a file, not a folder"
    )
    refused(capsys, ["run", str(cfg), "--out", str(tmp_path / "f" / "sub")], "which is a file, not a folder")
    assert (tmp_path / "f").read_text() == "x"


def test_out_names_too_long(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    refused(capsys, ["run", str(cfg), "--out", str(tmp_path / ("a" * 300))], "has a name of 300 bytes")
    deep = tmp_path.joinpath(*(["b" * 200] * 21))
    refused(capsys, ["run", str(cfg), "--out", str(deep)], "is too long")
    room = 4096 - 20 - len(str(tmp_path))  # the folder itself fits PATH_MAX, the frames in it would not
    parts = ["c" * 250] * (room // 251)
    parts.append("d" * (room - 251 * len(parts) - 1))
    near = tmp_path.joinpath(*parts)
    assert len(str(near)) == 4096 - 20
    refused(capsys, ["run", str(cfg), "--out", str(near)], "is too long")
    assert not (tmp_path / ("b" * 200)).exists() and not (tmp_path / ("c" * 250)).exists()


def test_output_dir_naming_a_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "taken").write_text("x")
    cfg = write_config(tmp_path, SHORT.replace("[output]", f'[output]\ndir = "{tmp_path / "taken"}"'))
    lines = refused(capsys, ["run", str(cfg), "--no-progress"], "output.dir")
    assert "is a file" in lines[0]


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder this process cannot write to: a read-only tmpfs as root, else a chmod 500 folder."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        ro.chmod(0o500)
        return ro
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs here (root bypasses permissions): {done.stderr!r}")
    return ro


def test_read_only_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    ro = _read_only_folder(tmp_path)
    try:
        lines = refused(capsys, ["run", str(cfg), "--out", str(ro / "run")], "--out")
        assert "cannot be created" in lines[0] and ("Read-only" in lines[0] or "Permission" in lines[0])
        lines = refused(capsys, ["run", str(cfg), "--out", str(ro)], "--out")
        assert "not writable" in lines[0] or "cannot be locked" in lines[0]
    finally:
        if os.geteuid() == 0:
            subprocess.run(["umount", str(ro)], check=False)
        else:
            ro.chmod(0o700)


# -- one owner at a time ----------------------------------------------------------------------
def test_a_folder_in_use_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from filelock import FileLock

    out = stopped(tmp_path)
    before = files(out)
    lock = FileLock(str(out / LOCK), timeout=0)
    with lock:
        refused(capsys, ["resume", str(out), "--no-progress"], "is in use by another hedgehog run")
        cfg = write_config(tmp_path, SHORT.replace("seed = 2", "seed = 3"), name="other.toml")
        refused(capsys, ["run", str(cfg), "--out", str(out), "--overwrite", "--no-progress"], "is in use")
    assert files(out) == before
    assert main(["resume", str(out), "--no-progress", "--steps", "1"]) == 0


def test_a_concurrent_second_run_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two runs of different seeds into one folder: the second is refused while the first runs."""
    import time

    cfg_a = write_config(tmp_path, name="a.toml")
    cfg_b = write_config(tmp_path, SHORT.replace("seed = 2", "seed = 5"), name="b.toml")
    out = tmp_path / "out"
    pid = os.fork()
    if pid == 0:  # the first run, in a child
        code = 1
        try:
            code = main(["run", str(cfg_a), "--out", str(out), "--no-progress"])
        finally:
            os._exit(code)
    for _ in range(400):
        if (out / "run.json").exists():
            break
        time.sleep(0.01)
    refused(capsys, ["run", str(cfg_b), "--out", str(out), "--overwrite", "--no-progress"], "is in use")
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    import json

    assert json.loads((out / "run.json").read_text())["seed"] == 2


# -- earlier outputs ----------------------------------------------------------------------------
def test_a_finished_folder_is_refused_then_replaced(
    reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    before = files(out)
    cfg = write_config(tmp_path, SHORT.replace("seed = 2", "seed = 3"), name="other.toml")
    lines = refused(capsys, ["run", str(cfg), "--out", str(out), "--no-progress"], "holds the outputs of an")
    assert "status finished" in lines[0] and "--overwrite" in lines[1]
    assert files(out) == before
    assert main(["run", str(write_config(tmp_path)), "--out", str(out), "--no-progress", "--overwrite"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)
    assert not list(out.glob(".hedgehog-replaced-*"))


def test_stale_temporaries_are_removed(tmp_path: Path) -> None:
    out = stopped(tmp_path)
    stale = [
        out / ".checkpoint.npz.k3j4h5g6.tmp",
        out / ".checkpoint.prev.npz.abcdefgh.tmp",
        out / "frames" / ".particles_00000050.vtu.a1b2c3d4.tmp",
        out / ".walls.pvd.zzzzzzzz.tmp",
        out / ".history.csv.q_w_e_r_.tmp",
    ]
    for f in stale:
        f.write_bytes(b"half")
    (out / ".hedgehog-replaced-x1").mkdir()
    (out / ".hedgehog-replaced-x1" / "history.csv").write_text("old")
    mine = out / "notes.tmp"
    mine.write_text("the user's")
    assert main(["resume", str(out), "--no-progress", "--steps", "1"]) == 0
    assert not any(f.exists() for f in stale) and not (out / ".hedgehog-replaced-x1").exists()
    assert mine.read_text() == "the user's"


# -- whose checkpoint -----------------------------------------------------------------------------
def test_a_checkpoint_of_another_run_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = stopped(tmp_path, name="a")
    b = stopped(
        tmp_path, name="b", text=SHORT.replace("count = 4", "count = 5").replace("seed = 2", "seed = 7")
    )
    same = stopped(tmp_path, name="same")
    before = files(a)
    shutil.copy(b / ckpt.CHECKPOINT, a / ckpt.CHECKPOINT)
    lines = refused(capsys, ["resume", str(a), "--no-progress"], "belongs to another run")
    assert "5 particles" in lines[0] and "4 particles" in lines[0] and "--previous" in lines[1]
    shutil.copy(same / ckpt.CHECKPOINT, a / ckpt.CHECKPOINT)
    refused(capsys, ["resume", str(a), "--no-progress"], "another run of the same config")
    refused(capsys, ["resume", str(a), "--no-progress", "--repair"], "belongs to another run")
    assert {k: v for k, v in files(a).items() if k != ckpt.CHECKPOINT} == {
        k: v for k, v in before.items() if k != ckpt.CHECKPOINT
    }
    assert main(["resume", str(a), "--previous", "--no-progress"]) == 0


# -- a finished run is left as it is ------------------------------------------------------------------
def test_resuming_a_finished_run_changes_nothing(
    reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    stamps = {
        p: (p.read_bytes(), p.stat().st_mtime_ns)
        for p in out.rglob("*")
        if p.is_file() and p.name != ".hedgehog.reserve"
    }
    capsys.readouterr()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert "the run is finished (step" in capsys.readouterr().out
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in stamps} == stamps
    assert {p for p in out.rglob("*") if p.is_file() and p.name != ".hedgehog.reserve"} == set(stamps)


# -- damaged folders ------------------------------------------------------------------------------
def _garble_history(out: Path) -> None:
    lines = (out / "history.csv").read_bytes().split(b"\n")
    lines[5] = b"1x,zz,compact"
    (out / "history.csv").write_bytes(b"\n".join(lines))


def _unclose_pvd(out: Path) -> None:
    text = (out / "particles.pvd").read_text()
    (out / "particles.pvd").write_text(text[: text.index("</Collection>")])


def _frames_a_file(out: Path) -> None:
    shutil.rmtree(out / "frames")
    (out / "frames").write_text("not a folder")


DAMAGE = {
    "history_unparsable_line": (_garble_history, "history.csv: line(s) 6 cannot be parsed"),
    "history_garbage_tail": (
        lambda out: (out / "history.csv").write_bytes(
            (out / "history.csv").read_bytes() + b"\x00\xff,garbage\n"
        ),
        "cannot be parsed or break the step order",
    ),
    "history_deleted": (lambda out: (out / "history.csv").unlink(), "history.csv: is missing"),
    "history_emptied": (lambda out: (out / "history.csv").write_bytes(b""), "history.csv: is empty"),
    "history_cut_short": (
        lambda out: (out / "history.csv").write_bytes(
            b"\n".join((out / "history.csv").read_bytes().split(b"\n")[:4]) + b"\n"
        ),
        "has no line for step(s)",
    ),
    "pvd_unclosed": (_unclose_pvd, "particles.pvd: cannot be parsed"),
    "pvd_deleted": (lambda out: (out / "spikes.pvd").unlink(), "spikes.pvd: is missing"),
    "frames_a_file": (_frames_a_file, "frames: is a file, not the folder"),
    "origin_deleted": (lambda out: (out / "displacement_origin.npy").unlink(),
                       "displacement_origin.npy: is missing"),
    "frame_deleted": (
        lambda out: (out / "frames" / "centres_00000020.vtu").unlink(),
        "lists 1 frame(s) up to step 47 that do not exist",
    ),
    "frame_emptied": (
        lambda out: (out / "frames" / "walls_00000030.vtu").write_bytes(b""),
        "walls_00000030.vtu: is empty, truncated or not a VTK file",
    ),
    "run_json_deleted": (lambda out: (out / "run.json").unlink(), "run.json: is missing"),
    "run_json_garbage": (
        lambda out: (out / "run.json").write_bytes(b'{"status": "runn'),
        "run.json: cannot be read",
    ),
}
#: Damage after which ``--repair`` reproduces the uninterrupted run exactly (nothing finished was lost).
EXACT = {"history_garbage_tail", "pvd_unclosed", "run_json_deleted", "run_json_garbage", "origin_deleted"}


def _after(history: bytes, step: int) -> list[bytes]:
    return [ln for ln in history.split(b"\n")[1:] if ln and int(ln.split(b",")[0]) > step]


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_a_damaged_folder_is_refused_then_repaired(
    kind: str, reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    damage, want = DAMAGE[kind]
    out = stopped(tmp_path)
    damage(out)
    before = files(out)
    lines = refused(capsys, ["resume", str(out), "--no-progress"], want)
    assert "--repair" in lines[1]
    assert files(out) == before, "a refused resume changes nothing"
    assert main(["resume", str(out), "--no-progress", "--repair"]) == 0
    history, entries, frames = history_and_frames(out)
    ref_history, ref_entries, ref_frames = history_and_frames(reference)
    if kind in EXACT:
        assert (history, entries, frames) == (ref_history, ref_entries, ref_frames)
    else:
        assert _after(history, 47) == _after(ref_history, 47), "the continued part is the same"
        assert set(frames) <= set(ref_frames) and all(frames[f] == ref_frames[f] for f in frames)


def test_flipped_checkpoint_bytes_are_refused_or_harmless(tmp_path: Path) -> None:
    """A flipped byte anywhere in the zip headers, the .npy headers or the directory: refused, or the
    content is intact (a byte the format does not cover, e.g. a time stamp), never a crash."""
    import random

    out = stopped(tmp_path)
    path = out / ckpt.CHECKPOINT
    good = path.read_bytes()
    intact = ckpt.load(path).arrays
    rng = random.Random(17)
    positions = sorted(
        {*range(0, 300, 2), *range(len(good) - 900, len(good), 2), *rng.sample(range(len(good)), 150)}
    )
    outcomes = {"refused": 0, "intact": 0}
    for k in positions:
        bad = bytearray(good)
        bad[k] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(bad))
        try:
            ck = ckpt.load(path)
        except CheckpointError as exc:
            assert str(path) in str(exc)
            outcomes["refused"] += 1
            continue
        assert sorted(ck.arrays) == sorted(intact)
        assert all(ck.arrays[n].tobytes() == intact[n].tobytes() for n in intact), k
        outcomes["intact"] += 1
    path.write_bytes(good)
    print(f"flipped bits in a checkpoint of {len(good)} bytes: {outcomes}")
    assert outcomes["refused"] > 0.5 * len(positions), outcomes


# -- memory and time ------------------------------------------------------------------------------
MILLION = die_config(count=1_000_000, spikes=24, packing_fraction=0.3, broad_phase="cell_list").replace(
    "width = 5.0", "width = 4000.0"
)


def test_check_of_a_million_particles_answers_without_placing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write_config(tmp_path, MILLION)
    monkeypatch.setattr(est_module, "available_memory", lambda: 64e9)
    assert main(["check", str(cfg)]) == 0
    out = capsys.readouterr().out
    assert "(particles not placed)" in out and "1000000 particles (24000000 spikes)" in out
    assert "estimate: about 1" in out and "GB of memory" in out


def test_quasi_static_estimate_gives_increments_and_no_run_time() -> None:
    """A load increment costs 10 to 10^5 evaluations: the estimate says so instead of a run time."""
    from hedgehog.config import load_config

    root = Path(__file__).resolve().parent.parent / "examples"
    qs = est_module.estimate(load_config(root / "paper_poc_qs.toml"))
    explicit = est_module.estimate(load_config(root / "paper_poc.toml"))
    assert qs.increments and qs.run_seconds is None and qs.steps is not None and qs.steps > 0
    assert "load increments of 10 to 10^5 evaluations" in qs.format()
    assert not explicit.increments and explicit.run_seconds is not None
    assert "steps of" in explicit.format() and "increments" not in explicit.format()


def test_what_does_not_fit_is_refused_unless_forced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write_config(tmp_path, MILLION)
    monkeypatch.setattr(est_module, "available_memory", lambda: 4e9)
    lines = refused(capsys, ["check", str(cfg)], "particles.count: 1,000,000 particles of 24,000,000 spikes")
    assert "4 GB is available" in lines[0] and "--force" in lines[1]
    refused(capsys, ["run", str(cfg), "--out", str(tmp_path / "o")], "need about")
    assert not (tmp_path / "o").exists(), "refused before the folder is made"
    assert main(["check", str(cfg), "--force"]) == 0


def test_a_finished_run_with_a_damaged_collection(
    reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Refused (resume and plot say what is damaged); --repair repairs it without running a step."""
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    _unclose_pvd(out)
    refused(capsys, ["plot", str(out)], "its files cannot be drawn (ParseError")
    refused(capsys, ["resume", str(out), "--no-progress"], "particles.pvd: cannot be parsed")
    history = (out / "history.csv").read_bytes()
    assert main(["resume", str(out), "--no-progress", "--repair"]) == 0
    assert "its files are repaired" in capsys.readouterr().out
    assert (
        history_and_frames(out) == history_and_frames(reference)
        and (out / "history.csv").read_bytes() == history
    )
    assert main(["plot", str(out)]) == 0


def test_the_builder_refuses_what_does_not_fit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tomllib

    from hedgehog.config import parse_config
    from hedgehog.errors import ResourceError
    from hedgehog.runner import build_simulation

    cfg = parse_config(tomllib.loads(MILLION))
    monkeypatch.setattr(est_module, "available_memory", lambda: 1e9)
    with pytest.raises(ResourceError, match="for building the simulation"):
        build_simulation(cfg)
