"""Short runs into folders, and their files as bytes, for the run-folder, kill and full-disk tests."""

from __future__ import annotations

from pathlib import Path

from tests.configs import die_config

#: A short run: 4 particles compacted to 0.31, held 6 steps, unloaded (97 steps).
SHORT = die_config(
    description="folder test",
    until_density=0.31,
    hold_steps=6,
    output="""frame_period = 10
history_period = 3
checkpoint_period = 20
formats = ["vtk", "history"]""",
).replace('kind = "unload"', 'kind = "unload"\nvelocity = 0.1')


def write_config(folder: Path, text: str = SHORT, name: str = "short.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def files(out: Path) -> dict[str, bytes]:
    """Every file of a run folder (``run.json`` and the lock and reserve left out) and its bytes."""
    skip = {"run.json", ".hedgehog.lock", ".hedgehog.reserve"}
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.name not in skip
    }


def history_and_frames(out: Path) -> tuple[bytes, list[str], dict[str, bytes]]:
    """``history.csv``, the entries of every ``.pvd`` and the frame files: what a resume must reproduce."""
    from hedgehog.io.datasets import SERIES
    from hedgehog.io.vtu import read_pvd

    entries = [f"{t!r} {f.name}" for name in SERIES for t, f in read_pvd(out / f"{name}.pvd")]
    frames = {f.name: f.read_bytes() for f in sorted((out / "frames").glob("*.vtu"))}
    return (out / "history.csv").read_bytes(), entries, frames
