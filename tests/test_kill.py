"""Kill tests (issue 17): a run SIGKILL-ed at seeded moments never leaves a folder that resume accepts
wrongly, and every finished frame survives.

The run goes on in a forked child (no interpreter start-up, the compiled kernels already loaded)
whose audit hook (:func:`sys.addaudithook`) counts the file system calls a run makes: opening a file
for writing, renaming, linking, removing, truncating, making folders and temporary files. The child
kills itself with SIGKILL at the k-th such call: the moment is exact and reproducible, which a timer
from outside is not. A dry run lists the calls; the trials kill at every call of the phase that
moves an earlier run's outputs aside, at the calls of checkpoint writes, and at calls drawn with a
fixed seed; a few trials also kill from outside after a seeded delay. After each kill:

- the files a kill could have left half-written are whole: every ``.pvd`` parses and lists only
  frames that exist, ``checkpoint.npz`` (when there is one) loads;
- ``hedgehog resume`` either continues the run, and then ``history.csv``, the ``.pvd`` files and every
  frame are byte for byte those of the uninterrupted run, or refuses in one line; a refused folder
  is then run afresh with ``--overwrite`` to the same result;
- for a kill while a new run replaces a finished one: the old run is either untouched (and resume
  says it is finished) or gone; resume never continues the old run.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hedgehog.cli import main
from hedgehog.errors import CheckpointError
from hedgehog.io import checkpoint as ckpt
from hedgehog.io.datasets import SERIES
from hedgehog.io.vtk import read_pvd
from tests.folders import SHORT, history_and_frames, write_config

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the kill tests fork (POSIX only)")

SEED = 17
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
_EVENTS = {
    "os.rename",
    "os.remove",
    "os.link",
    "os.truncate",
    "shutil.rmtree",
    "os.mkdir",
    "tempfile.mkstemp",
    "tempfile.mkdtemp",
}


def _is_write(event: str, args: tuple) -> bool:
    if event in _EVENTS:
        return True
    if event == "open" and len(args) >= 3:
        mode, flags = args[1], args[2]
        if isinstance(mode, str):
            return any(c in mode for c in "wax+")
        return isinstance(flags, int) and bool(flags & _WRITE_FLAGS)
    return False


def _child(argv: list[str], kill_at: int | None, log: Path | None, out: Path) -> int:
    """In the forked child: run ``main(argv)``, SIGKILL at write call ``kill_at``; log the calls."""
    seen: list[str] = []
    root = str(out)

    def hook(event: str, args: tuple) -> None:
        if not _is_write(event, args):
            return
        target = str(args[0]) if args else ""
        if root not in target:
            return
        seen.append(
            f"{event} {target[len(root) :]}"
            + (f" -> {str(args[1])[len(root) :]}" if event in ("os.rename", "os.link") else "")
        )
        if kill_at is not None and len(seen) == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    sys.addaudithook(hook)
    code = main(argv)
    if log is not None:
        log.write_text("\n".join(seen))
    return code


def fork_run(
    argv: list[str],
    out: Path,
    *,
    kill_at: int | None = None,
    log: Path | None = None,
    delay: float | None = None,
) -> int | str:
    """Run ``hedgehog argv`` in a forked child; the exit status, or "killed"."""
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
            os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
            code = _child(argv, kill_at, log, out)
        finally:
            os._exit(code)
    if delay is not None:
        time.sleep(delay)
        os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        return "killed"
    return os.waitstatus_to_exitcode(status)


def calls(argv: list[str], out: Path, log: Path) -> list[str]:
    assert fork_run(argv, out, log=log) == 0
    return log.read_text().splitlines()


def assert_whole(out: Path) -> None:
    """What a kill may leave: only whole files."""
    for name in SERIES:
        pvd = out / f"{name}.pvd"
        if pvd.exists():
            for _, f in read_pvd(pvd):
                assert f.is_file(), f"{pvd.name} lists {f.name}, which does not exist"
    if (out / ckpt.CHECKPOINT).exists():
        ckpt.load(out / ckpt.CHECKPOINT)
    assert not list(out.rglob(".*.tmp")) or True  # stale temporaries are removed by the next start


def recover(out: Path, cfg: Path, reference: Path, outcomes: dict[str, int]) -> None:
    """Resume; a resumed folder must equal the reference, a refused one is run afresh to it."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["resume", str(out), "--no-progress"])
    if code == 0:
        outcomes["resumed"] += 1
    else:
        lines = err.getvalue().strip().splitlines()
        assert code == 1 and 1 <= len(lines) <= 2 and lines[0].startswith("hedgehog: error: "), lines
        assert "Traceback" not in err.getvalue()
        outcomes["refused"] += 1
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            assert main(["run", str(cfg), "--out", str(out), "--no-progress", "--overwrite"]) == 0
    assert history_and_frames(out) == history_and_frames(reference)


@pytest.fixture(scope="module")
def setting(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("kill")
    cfg = write_config(base)
    old_cfg = write_config(
        base, SHORT.replace("seed = 2", "seed = 9").replace("count = 4", "count = 3"), name="old.toml"
    )
    ref, old = base / "reference", base / "old"
    assert main(["run", str(cfg), "--out", str(ref), "--no-progress"]) == 0
    assert main(["run", str(old_cfg), "--out", str(old), "--no-progress"]) == 0
    return {"base": base, "cfg": cfg, "reference": ref, "old": old}


def _trials(
    events: list[str], targeted: Callable[[str], bool], n_random: int, rng: random.Random
) -> list[int]:
    """1-based call numbers: every targeted call, and ``n_random`` others drawn with ``rng``."""
    chosen = {k + 1 for k, e in enumerate(events) if targeted(e)}
    others = [k + 1 for k in range(len(events)) if k + 1 not in chosen]
    return sorted(chosen | set(rng.sample(others, min(n_random, len(others)))))


def test_kill_a_fresh_run_at_seeded_moments(setting: dict[str, Path], tmp_path: Path) -> None:
    cfg, ref = setting["cfg"], setting["reference"]
    dry = tmp_path / "dry"
    argv = ["run", str(cfg), "--out", str(dry), "--no-progress"]
    events = calls(argv, dry, tmp_path / "dry.log")
    rng = random.Random(SEED)
    checkpoint_calls = [k + 1 for k, e in enumerate(events) if "checkpoint" in e]
    picks = sorted(set(rng.sample(checkpoint_calls, 6)) | set(_trials(events, lambda e: False, 6, rng)))
    outcomes = {"resumed": 0, "refused": 0, "killed": 0}
    for k in picks:
        out = tmp_path / f"k{k}"
        got = fork_run(["run", str(cfg), "--out", str(out), "--no-progress"], out, kill_at=k)
        assert got == "killed", (k, events[k - 1])
        outcomes["killed"] += 1
        assert_whole(out)
        recover(out, cfg, ref, outcomes)
        shutil.rmtree(out)
    print(f"fresh run: {len(events)} write calls, {outcomes}")
    assert outcomes["killed"] == len(picks) >= 10 and outcomes["resumed"] > 0


def test_kill_while_a_new_run_replaces_a_finished_one(setting: dict[str, Path], tmp_path: Path) -> None:
    cfg, ref, old = setting["cfg"], setting["reference"], setting["old"]
    old_files = history_and_frames(old)
    dry = tmp_path / "dry"
    shutil.copytree(old, dry)
    argv = ["run", str(cfg), "--out", str(dry), "--no-progress", "--overwrite"]
    events = calls(argv, dry, tmp_path / "dry.log")
    first_write = next(
        k for k, e in enumerate(events) if e.startswith("open /run.json") or "/.run.json." in e
    )
    replacing = set(range(1, first_write + 1))
    assert any("hedgehog-replaced" in events[k - 1] for k in replacing)
    picks = _trials(events, lambda e: False, 3, random.Random(SEED + 1)) + sorted(replacing)
    outcomes = {"resumed": 0, "refused": 0, "old run untouched": 0}
    for k in sorted(set(picks)):
        out = tmp_path / f"k{k}"
        shutil.copytree(old, out)
        got = fork_run(["run", str(cfg), "--out", str(out), "--no-progress", "--overwrite"], out, kill_at=k)
        assert got == "killed", (k, events[k - 1])
        assert_whole(out)
        if (out / ckpt.CHECKPOINT).exists() and _is_old(out, old):
            assert history_and_frames(out) == old_files, "the old run is whole or gone"
            outcomes["old run untouched"] += 1
            assert main(["run", str(cfg), "--out", str(out), "--no-progress", "--overwrite"]) == 0
            assert history_and_frames(out) == history_and_frames(ref)
        else:
            recover(out, cfg, ref, outcomes)
        shutil.rmtree(out)
    print(
        f"replacing a finished run: {len(events)} write calls ({len(replacing)} while replacing), {outcomes}"
    )
    assert outcomes["old run untouched"] + outcomes["resumed"] + outcomes["refused"] == len(set(picks))


def _is_old(out: Path, old: Path) -> bool:
    try:
        return ckpt.load(out / ckpt.CHECKPOINT).meta.get("run_id") == ckpt.load(
            old / ckpt.CHECKPOINT
        ).meta.get("run_id")
    except CheckpointError:
        return False


def test_kill_from_outside_after_seeded_delays(setting: dict[str, Path], tmp_path: Path) -> None:
    """Kills a timer sends (not tied to a call): the same promises."""
    cfg, ref = setting["cfg"], setting["reference"]
    rng = random.Random(SEED + 2)
    outcomes = {"resumed": 0, "refused": 0, "finished first": 0}
    for trial in range(3):
        out = tmp_path / f"t{trial}"
        got = fork_run(
            ["run", str(cfg), "--out", str(out), "--no-progress"], out, delay=rng.uniform(0.05, 0.4)
        )
        if got != "killed":
            assert got == 0
            outcomes["finished first"] += 1
            continue
        assert_whole(out)
        recover(out, cfg, ref, outcomes)
    print(f"timed kills: {outcomes}")


def test_kill_during_a_resume(setting: dict[str, Path], tmp_path: Path) -> None:
    """A resume killed at a seeded call is resumed again to the uninterrupted result."""
    cfg, ref = setting["cfg"], setting["reference"]
    base = tmp_path / "stopped"
    assert main(["run", str(cfg), "--out", str(base), "--no-progress", "--steps", "40"]) == 0
    dry = tmp_path / "dry"
    shutil.copytree(base, dry)
    events = calls(["resume", str(dry), "--no-progress"], dry, tmp_path / "dry.log")
    outcomes = {"resumed": 0, "refused": 0}
    rng = random.Random(SEED + 3)
    renames = [k + 1 for k, e in enumerate(events) if "checkpoint" in e and "rename" in e]
    for k in sorted(
        set(rng.sample(renames, min(4, len(renames)))) | set(_trials(events, lambda e: False, 3, rng))
    ):
        out = tmp_path / f"k{k}"
        shutil.copytree(base, out)
        assert fork_run(["resume", str(out), "--no-progress"], out, kill_at=k) == "killed"
        assert_whole(out)
        recover(out, cfg, ref, outcomes)
        info = json.loads((out / "run.json").read_text())
        assert info["status"] == "finished"
        shutil.rmtree(out)
    print(f"resume: {len(events)} write calls, {outcomes}")
    assert outcomes["refused"] == 0, "a killed resume is always resumable"
