"""Atomic file replacement: a reader (or a kill) only ever meets the old file or the complete new one.

The new content goes to a temporary file in the same directory, is flushed and
``fsync``-ed, and is moved over the target with :func:`os.replace` (atomic on
POSIX and Windows for paths on one file system). The directory is then
``fsync``-ed where the platform allows it, so the rename itself survives a
power cut. A failure at any point removes the temporary file and leaves the
old target untouched. An ``OSError`` that names no file (a ``write`` on a full disk) is
raised again naming the target, so that the message says which file could not be written.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

TMP_SUFFIX = ".tmp"


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable; silently skipped where directories cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_path(path: str | os.PathLike[str]) -> None:
    """``fsync`` an existing file by name (used after a library wrote it)."""
    fd = os.open(path, os.O_RDWR | getattr(os, "O_BINARY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


_TEMP = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")


def target_of(path: str | os.PathLike[str]) -> Path:
    """The file a temporary file of :func:`atomic_path` stands in for (``path`` itself for any other name)."""
    p = Path(os.fsdecode(path))
    m = _TEMP.match(p.name)
    return p.with_name(m.group("name")) if m else p


def is_temporary(name: str) -> bool:
    """Whether ``name`` is that of a temporary file :func:`atomic_path` makes (``.<name>.XXXXXXXX.tmp``)."""
    return _TEMP.match(name) is not None


def _temp_name(target: Path) -> Path:
    """A fresh hidden file ``.<name>.XXXX.tmp`` beside ``target``, with ordinary permissions."""
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=TMP_SUFFIX, dir=target.parent)
    os.close(fd)
    os.chmod(name, _FILE_MODE)
    return Path(name)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on normal exit it replaces ``path`` atomically.

    For writers that insist on a file name (e.g. ``meshio.write``). If the body
    raises, the temporary file is deleted and ``path`` keeps its old content.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(target)
    try:
        yield tmp
        if fsync:
            fsync_path(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(target)) from exc
        raise
    if fsync:
        _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, fsync: bool = True) -> Path:
    """Replace ``path`` by ``data`` atomically; returns the path."""
    target = Path(path)
    with atomic_path(target, fsync=False) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
    if fsync:
        _fsync_dir(target.parent)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8",
                      fsync: bool = True) -> Path:
    """Replace ``path`` by ``text`` (encoded with ``encoding``) atomically; returns the path."""
    return atomic_write_bytes(path, text.encode(encoding), fsync=fsync)
