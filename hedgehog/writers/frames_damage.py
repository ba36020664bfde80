"""Damage checks and repairs of the ``vtk`` writer's files before a resume (:meth:`Writer.check`).

The frames of a run folder (``docs/output.md``: one ``.pvd`` per series, ``particles``,
``centres``, ``spikes`` and ``walls``, listing ``frames/<series>_<step>.vtu``) continue after
a checkpoint at step ``k`` when ``frames/`` is a folder, every ``.pvd`` parses, every frame
it lists up to ``k`` exists and is a whole VTK file, every frame file up to ``k`` is listed,
and every series has a frame at every multiple of the period up to ``k`` (step 0 included:
a fresh run writes its initial state). The repair keeps every intact frame: it sets damaged
files aside as ``<name>.damaged``, drops entries of missing frames from a collection, lists
unlisted frames (at the time ``step * dt``) and rebuilds an unparsable or missing ``.pvd``
from what can be read of it and the frame files.
"""

from __future__ import annotations

import os
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

from hedgehog.io.atomic import atomic_write_text
from hedgehog.io.datasets import SERIES
from hedgehog.io.vtk import ORIGIN, first_centres, write_origin
from hedgehog.io.vtu import pvd_text
from hedgehog.writers import Damage

FRAMES = "frames"
_ENTRY = re.compile(r"<DataSet\b[^>]*?timestep=\"([^\"]*)\"[^>]*?file=\"([^\"]*)\"")
_FILE = re.compile(rf"^({'|'.join(SERIES)})_(\d+)\.vtu$")


def _aside(path: Path) -> Path:
    """A free name ``<name>.damaged`` (``.damaged1``, ... when taken) beside ``path``."""
    k, target = 0, path.with_name(path.name + ".damaged")
    while target.exists():
        k += 1
        target = path.with_name(f"{path.name}.damaged{k}")
    return target


def _whole_vtk(path: Path) -> bool:
    """The file starts as XML and ends with ``</VTKFile>`` (what a kill or a full disk cannot leave)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
            fh.seek(max(os.fstat(fh.fileno()).st_size - 64, 0))
            tail = fh.read()
    except OSError:
        return False
    return head.lstrip().startswith(b"<") and tail.rstrip().endswith(b"</VTKFile>")


def _frame_files(out: Path, series: str) -> dict[int, Path]:
    folder = out / FRAMES
    if not folder.is_dir():
        return {}
    found = {}
    for f in folder.iterdir():
        m = _FILE.match(f.name)
        if m and m.group(1) == series:
            found[int(m.group(2))] = f
    return found


def _step(file: str, series: str) -> int | None:
    m = _FILE.match(Path(file).name)
    return int(m.group(2)) if m and m.group(1) == series else None


def _entries(pvd: Path) -> tuple[list[tuple[float, str]] | None, str]:
    """The ``(time, file)`` entries of ``pvd`` (None when it does not parse) and the parse error."""
    try:
        root = ET.parse(pvd).getroot()
        return [(float(d.get("timestep", "nan")), str(d.get("file"))) for d in root.iter("DataSet")], ""
    except (ET.ParseError, ValueError, OSError) as exc:
        return None, str(exc)


def _salvage(pvd: Path) -> list[tuple[float, str]]:
    """The entries that can be read from a damaged ``.pvd``, line by line."""
    try:
        text = pvd.read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return []
    found = []
    for t, f in _ENTRY.findall(text):
        try:
            found.append((float(t), f))
        except ValueError:
            continue
    return found


def _series_damage(out: Path, series: str, period: int, step: int) -> list[Damage]:
    pvd = out / f"{series}.pvd"
    damage: list[Damage] = []
    upto = {s: f for s, f in _frame_files(out, series).items() if s <= step}
    for _, f in sorted(upto.items()):
        if not _whole_vtk(f):
            damage.append(Damage(f, "is empty, truncated or not a VTK file",
                                 f"sets it aside as {f.name}.damaged"))
    listed: set[int] = set()
    if not pvd.exists():
        damage.append(Damage(pvd, "is missing", f"rebuilds it from the {len(upto)} frame file(s) up to "
                                                f"step {step} (times step x dt)"))
    elif pvd.is_dir():
        damage.append(Damage(pvd, "is a folder, not the frame collection",
                             f"sets it aside as {_aside(pvd).name} and rebuilds the collection"))
    else:
        entries, error = _entries(pvd)
        if entries is None:
            damage.append(Damage(pvd, f"cannot be parsed ({error})",
                                 f"rebuilds it from the {len(_salvage(pvd))} entries that can be read "
                                 f"and the frame files (the original is kept as {pvd.name}.damaged)"))
            entries = _salvage(pvd)
        gone = []
        for _, f in entries:  # type: ignore[assignment]
            s = _step(f, series)  # type: ignore[arg-type]
            if s is None or s > step:
                continue
            listed.add(s)
            if not (out / f).is_file():
                gone.append(f)
        if gone:
            damage.append(Damage(pvd, f"lists {len(gone)} frame(s) up to step {step} that do not exist "
                                      f"(first: {gone[0]})", "drops them from the collection"))
        unlisted = sorted(s for s in upto if s not in listed)
        if unlisted:
            damage.append(Damage(pvd, f"does not list {len(unlisted)} frame file(s) up to step {step} "
                                      f"(first: step {unlisted[0]})", "lists them (times step x dt)"))
    missing = [s for s in range(0, step + 1, period) if s not in upto]
    if missing:
        first = ", ".join(str(s) for s in missing[:3]) + (", ..." if len(missing) > 3 else "")
        damage.append(Damage(out / FRAMES, f"has no {series} frame for {len(missing)} step(s) of the period "
                                           f"up to step {step} ({first})",
                             f"continues after step {step} without them"))
    return damage


def frames_damage(out: Path, period: int, step: int) -> list[Damage]:
    """What keeps the frames of ``out`` from continuing after a checkpoint at ``step``."""
    out = Path(out)
    folder = out / FRAMES
    damage: list[Damage] = []
    if folder.exists() and not folder.is_dir():
        damage.append(Damage(folder, "is a file, not the folder of the frames",
                             f"sets it aside as {_aside(folder).name}"))
    for series in SERIES:
        damage += _series_damage(out, series, period, step)
    if not (out / ORIGIN).is_file() and _frame_files(out, "centres"):
        damage.append(Damage(out / ORIGIN, "is missing (the origin of the displacements)",
                             "writes it from the first centres frame listed"))
    return damage


def _repair_series(out: Path, series: str, step: int, dt: float) -> None:
    pvd = out / f"{series}.pvd"
    files = _frame_files(out, series)
    for s, f in list(files.items()):
        if s <= step and not _whole_vtk(f):
            os.replace(f, _aside(f))
            del files[s]
    if pvd.is_dir():
        os.replace(pvd, _aside(pvd))
    entries, _ = _entries(pvd) if pvd.exists() else ([], "")
    if entries is None:
        entries = _salvage(pvd)
        try:
            os.link(pvd, _aside(pvd))
        except OSError:
            shutil.copyfile(pvd, _aside(pvd))
    kept: dict[int, tuple[float, str]] = {}
    for t, f in entries:  # type: ignore[assignment]
        s = _step(f, series)  # type: ignore[assignment, arg-type]
        if s is not None and (s > step or s in files):
            kept.setdefault(s, (t, f))  # type: ignore[arg-type]
    for s, f in files.items():
        if s <= step and s not in kept:
            kept[s] = (s * dt, f.relative_to(out).as_posix())
    atomic_write_text(pvd, pvd_text([kept[s] for s in sorted(kept)]))


def repair_frames(out: Path, period: int, step: int, dt: float) -> None:
    """Make the frames of ``out`` continuable after ``step`` (see the module docstring); ``dt`` in s."""
    out = Path(out)
    folder = out / FRAMES
    if folder.exists() and not folder.is_dir():
        os.replace(folder, _aside(folder))
    folder.mkdir(exist_ok=True)
    for series in SERIES:
        _repair_series(out, series, step, dt)
    if not (out / ORIGIN).is_file():
        origin = first_centres(out)
        if origin is not None:
            write_origin(out, origin)
