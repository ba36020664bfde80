"""The run folder: checked before any work, owned by one run at a time, cleaned of what a kill left.

:func:`check_out_dir` refuses a folder that cannot hold a run (a file, a path under a
file, a name too long for the file system, no permission) naming the argument or key it
came from. :class:`RunFolder` claims a folder for one run or resume: a lock
(``.hedgehog.lock``, the :mod:`filelock` library: an OS lock that the kernel releases when
the process dies, so a killed run leaves no stale lock), then the removal of the temporary
files an earlier kill left (``.<name>.XXXXXXXX.tmp`` of :mod:`hedgehog.io.atomic`) and of
the folders of replaced outputs (``.hedgehog-replaced-*``), then a reserve file
(``.hedgehog.reserve``, for as long as the folder is claimed) that is deleted on a full
disk so that ``run.json`` can still be marked failed. :meth:`RunFolder.replace` moves an
earlier run's outputs aside before a new run writes (checkpoints first, so that no kill
leaves a folder that resumes the old run).
:func:`fingerprint` identifies a run's config and particle count (``run.json`` and every
checkpoint carry it).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hedgehog.errors import OutputError, RunFolderError
from hedgehog.io.atomic import is_temporary

LOCK = ".hedgehog.lock"
RESERVE = ".hedgehog.reserve"
#: Bytes kept free for the last ``run.json`` of a run on a full disk.
RESERVE_BYTES = 256 * 1024
REPLACED = ".hedgehog-replaced-"
RUN_JSON = "run.json"
#: The longest name a built-in writer makes below the folder (a frame's temporary file), with room.
LONGEST_TAIL = len("/frames/.particles_00000000.vtu.XXXXXXXX.tmp") + 16


def fingerprint(document: str, n_particles: int) -> str:
    """SHA-256 (first 16 hex digits) of a run's validated config document and its particle count."""
    return hashlib.sha256(f"{document}\n{int(n_particles)}".encode()).hexdigest()[:16]


def _reason(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno or 0, "")
    return f"{exc.strerror or exc}" + (f" ({name})" if name else "")


def _limit(path: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(path, name))
    except (OSError, ValueError):
        return default


def _exists(path: Path) -> bool:
    """Whether ``path`` exists; False for a name the file system refuses (too long, ...)."""
    try:
        os.lstat(path)
    except OSError:
        return False
    return True


def check_out_dir(path: str | os.PathLike[str], label: str) -> Path:
    """``path`` as a folder a run can use, or :class:`OutputError` naming ``label`` (``--out``, ...).

    Refuses a path that is a file or lies under one, a name longer than the file system
    allows (each component, and the longest file a run makes below it), and a folder that
    cannot be created.
    """
    if isinstance(path, bytes) or not isinstance(path, str | os.PathLike):
        raise OutputError(label, f"must be a folder path (a str or pathlib.Path), got {type(path).__name__}")
    p = Path(path)
    if str(p) == "" or "\x00" in str(p):
        raise OutputError(label, f"{str(p)!r} is not a usable folder name")
    where = f"{label} {p}"
    absolute = Path(os.path.abspath(p))
    anchor = absolute
    while anchor != anchor.parent and not _exists(anchor):
        anchor = anchor.parent
    if _exists(anchor) and not anchor.is_dir():
        if anchor == absolute:
            raise OutputError(where, "is a file, not a folder", suggestion="give a folder for the outputs")
        raise OutputError(where, f"lies under {anchor}, which is a file, not a folder")
    name_max = _limit(anchor, "PC_NAME_MAX", 255)
    path_max = _limit(anchor, "PC_PATH_MAX", 4096)
    long = next((c for c in absolute.parts if len(os.fsencode(c)) > name_max), None)
    if long is not None:
        raise OutputError(
            where,
            f"has a name of {len(os.fsencode(long))} bytes; this file system allows {name_max}",
            suggestion="give a shorter folder name",
        )
    total = len(os.fsencode(str(absolute))) + LONGEST_TAIL
    if total > path_max:
        raise OutputError(
            where,
            "is too long: the files a run makes in it would have paths of "
            f"{total} bytes; "
            f"this file system allows {path_max}",
            suggestion="give a shorter folder path",
        )
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(where, f"cannot be created: {_reason(exc)}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(
            where, "is not writable (permission denied)", suggestion="give a folder you can write to"
        )
    return p


class RunFolder:
    """A run folder claimed by this process (:meth:`claim`); :meth:`release` (or ``with``) gives it up."""

    def __init__(self, path: Path, label: str) -> None:
        self.path = path
        self.label = label
        self._lock: Any = None

    @classmethod
    def claim(cls, path: str | os.PathLike[str], label: str, *, create: bool = True) -> RunFolder:
        """Check (and with ``create`` make) the folder, lock it, clean what a kill left, make the reserve.

        :class:`RunFolderError` when another run holds the folder.
        """
        p = check_out_dir(path, label) if create else Path(path)
        folder = cls(p, label)
        folder._acquire()
        try:
            folder.clean_stale()
            folder.make_reserve()
        except BaseException:
            folder.release()
            raise
        return folder

    def _acquire(self) -> None:
        from filelock import FileLock, Timeout

        lock = FileLock(str(self.path / LOCK), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise RunFolderError(
                f"{self.label} {self.path}",
                f"is in use by another hedgehog run{self._owner()}; a run folder has one run at a time",
                suggestion="wait for that run to end, or give another folder",
            ) from None
        except OSError as exc:
            raise OutputError(f"{self.label} {self.path}", f"cannot be locked: {_reason(exc)}") from None
        self._lock = lock

    def _owner(self) -> str:
        from hedgehog.io.runinfo import read_run_json

        try:
            owner = read_run_json(self.path / RUN_JSON).get("owner") or {}
        except (OSError, ValueError, AttributeError):
            return ""
        if not isinstance(owner, dict) or "pid" not in owner:
            return ""
        return f" (pid {owner.get('pid')} on {owner.get('host', '?')}, since {owner.get('since', '?')})"

    def release(self) -> None:
        """Give the folder up: the reserve is deleted (it is needed only while a run writes); the
        lock file stays (it is not an output)."""
        if self._lock is not None:
            self.free_reserve()
            self._lock.release()
            self._lock = None

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def clean_stale(self) -> list[Path]:
        """Delete the temporary files and replaced outputs an earlier, killed run left; returns them."""
        removed: list[Path] = []
        for entry in list(self.path.iterdir()):
            if entry.name.startswith(REPLACED) and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
        for root, dirs, names in os.walk(self.path):
            dirs[:] = [d for d in dirs if not d.startswith(REPLACED)]
            for name in names:
                if is_temporary(name):
                    f = Path(root) / name
                    with contextlib.suppress(OSError):
                        f.unlink()
                        removed.append(f)
        return removed

    def make_reserve(self) -> None:
        """Write the reserve file (real blocks, not a sparse file); silently skipped where it does not fit."""
        target = self.path / RESERVE
        if target.is_file() and target.stat().st_size >= RESERVE_BYTES:
            return
        try:
            with open(target, "wb") as fh:
                fh.write(b"\xa5" * RESERVE_BYTES)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError:
            with contextlib.suppress(OSError):
                target.unlink()

    def free_reserve(self) -> bool:
        """Delete the reserve (on a full disk, before the last ``run.json``); whether there was one."""
        try:
            (self.path / RESERVE).unlink()
        except OSError:
            return False
        return True

    def earlier_outputs(self, names: Iterable[str]) -> list[Path]:
        """Which of ``names`` (relative to the folder) exist: an earlier run's outputs."""
        return [self.path / n for n in dict.fromkeys(names) if os.path.lexists(self.path / n)]

    def replace(self, entries: list[Path]) -> None:
        """Move ``entries`` into a hidden ``.hedgehog-replaced-*`` folder, in order, then delete it.

        One rename per entry (a folder of frames moves whole), so a kill leaves each entry
        either in place or aside; the caller lists the checkpoints first. What a kill leaves
        aside is deleted by the next :meth:`claim`.
        """
        if not entries:
            return
        aside = Path(tempfile.mkdtemp(prefix=REPLACED, dir=self.path))
        for entry in entries:
            os.replace(entry, aside / entry.name)
        shutil.rmtree(aside, ignore_errors=True)


__all__ = ["LOCK", "RESERVE", "RUN_JSON", "RunFolder", "check_out_dir", "fingerprint"]
