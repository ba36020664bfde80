"""Damage checks and repairs of the ``vtk`` writer's files before a resume (:meth:`Writer.check`).

A run folder's frames continue after a checkpoint at step ``k`` when ``frames/`` is a
folder, ``frames.pvd`` parses, every frame it lists up to ``k`` exists and looks like a VTK
file, every frame file up to ``k`` is listed, and there is a frame at every multiple of the
period up to ``k`` (step 0 included: a fresh run writes its initial state). The repair
keeps every intact frame: it sets damaged files aside as ``<name>.damaged``, drops entries
of missing frames from the collection, lists unlisted frames (at the time ``step * dt``)
and rebuilds an unparsable or missing ``frames.pvd`` from what can be read of it and the
frame files.
"""

from __future__ import annotations

import os
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

from hedgehog.io.atomic import atomic_write_text
from hedgehog.writers import Damage

FRAMES = "frames"
PVD = "frames.pvd"
_ENTRY = re.compile(r"<DataSet\b[^>]*?timestep=\"([^\"]*)\"[^>]*?file=\"([^\"]*)\"")


def _aside(path: Path) -> Path:
    """A free name ``<name>.damaged`` (``.damaged1``, ... when taken) beside ``path``."""
    k, target = 0, path.with_name(path.name + ".damaged")
    while target.exists():
        k += 1
        target = path.with_name(f"{path.name}.damaged{k}")
    return target


def _looks_like_vtk(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError:
        return False
    return head.lstrip().startswith(b"<")


def _frame_files(out: Path) -> dict[int, Path]:
    from hedgehog.io.vtk import frame_step

    folder = out / FRAMES
    if not folder.is_dir():
        return {}
    found = {}
    for f in folder.iterdir():
        step = frame_step(f.name)
        if step is not None and f.name.endswith(".vtu"):
            found[step] = f
    return found


def _entries(out: Path) -> tuple[list[tuple[float, str]] | None, str]:
    """The ``(time, file)`` entries of ``frames.pvd`` (None when it does not parse) and the parse error."""
    pvd = out / PVD
    try:
        root = ET.parse(pvd).getroot()
        return [(float(d.get("timestep", "nan")), str(d.get("file"))) for d in root.iter("DataSet")], ""
    except (ET.ParseError, ValueError, OSError) as exc:
        return None, str(exc)


def _salvage(out: Path) -> list[tuple[float, str]]:
    """The entries that can be read from a damaged ``frames.pvd``, line by line."""
    try:
        text = (out / PVD).read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return []
    found = []
    for t, f in _ENTRY.findall(text):
        try:
            found.append((float(t), f))
        except ValueError:
            continue
    return found


def frames_damage(out: Path, period: int, step: int) -> list[Damage]:
    """What keeps the frames of ``out`` from continuing after a checkpoint at ``step``."""
    from hedgehog.io.vtk import frame_step

    out = Path(out)
    folder, pvd = out / FRAMES, out / PVD
    damage: list[Damage] = []
    if folder.exists() and not folder.is_dir():
        damage.append(Damage(folder, "is a file, not the folder of the frames",
                             f"sets it aside as {_aside(folder).name}"))
    files = _frame_files(out)
    upto = {s: f for s, f in files.items() if s <= step}
    for _, f in sorted(upto.items()):
        if not _looks_like_vtk(f):
            damage.append(Damage(f, "is empty or not a VTK file", f"sets it aside as {f.name}.damaged"))
    listed: set[int] = set()
    if not pvd.exists():
        damage.append(Damage(pvd, "is missing", f"rebuilds it from the {len(upto)} frame file(s) up to step "
                                                f"{step} (times step x dt)"))
    elif pvd.is_dir():
        damage.append(Damage(pvd, "is a folder, not the frame collection",
                             f"sets it aside as {_aside(pvd).name} and rebuilds the collection"))
    else:
        entries, error = _entries(out)
        if entries is None:
            damage.append(Damage(pvd, f"cannot be parsed ({error})",
                                 f"rebuilds it from the {len(_salvage(out))} entries that can be "
                                 "read and the "
                                 "frame files (the original is kept as frames.pvd.damaged)"))
            entries = _salvage(out)
        gone = []
        for _, f in entries:
            s = frame_step(f)
            if s is None or s > step:
                continue
            listed.add(s)
            if not (out / f).is_file():
                gone.append(f)
        if gone:
            damage.append(Damage(pvd, f"lists {len(gone)} frame(s) up to step {step} that do not exist "
                                      f"(first: {gone[0]})", "drops them from the collection"))
        unlisted = sorted(s for s in upto if s not in listed)
        if unlisted and entries is not None and pvd.is_file():
            damage.append(Damage(pvd, f"does not list {len(unlisted)} frame file(s) up to step "
                                      f"{step} (first: "
                                      f"step {unlisted[0]})", "lists them (times step x dt)"))
    missing = [s for s in range(0, step + 1, period) if s not in upto]
    if missing:
        first = ", ".join(str(s) for s in missing[:3]) + (", ..." if len(missing) > 3 else "")
        damage.append(Damage(folder, f"has no frame for {len(missing)} step(s) of the period up to "
                                     f"step {step} "
                                     f"({first})", f"continues after step {step} without them"))
    return damage


def repair_frames(out: Path, period: int, step: int, dt: float) -> None:
    """Make the frames of ``out`` continuable after ``step`` (see the module docstring); ``dt`` in s."""
    from hedgehog.io.vtk import frame_step, pvd_text

    out = Path(out)
    folder, pvd = out / FRAMES, out / PVD
    if folder.exists() and not folder.is_dir():
        os.replace(folder, _aside(folder))
    folder.mkdir(exist_ok=True)
    files = _frame_files(out)
    for s, f in list(files.items()):
        if s <= step and not _looks_like_vtk(f):
            os.replace(f, _aside(f))
            del files[s]
    if pvd.is_dir():
        os.replace(pvd, _aside(pvd))
    entries, _ = _entries(out) if pvd.exists() else ([], "")
    if entries is None:
        entries = _salvage(out)
        try:
            os.link(pvd, _aside(pvd))
        except OSError:
            shutil.copyfile(pvd, _aside(pvd))
    kept: dict[int, tuple[float, str]] = {}
    for t, f in entries:
        s = frame_step(f)
        if s is not None and (s > step or s in files):
            kept.setdefault(s, (t, f))
    for s, f in files.items():
        if s <= step and s not in kept:
            kept[s] = (s * dt, f.relative_to(out).as_posix())
    atomic_write_text(pvd, pvd_text([kept[s] for s in sorted(kept)]))
