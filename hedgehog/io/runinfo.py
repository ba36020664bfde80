"""``run.json``: what a run was (resolved config, seed, version, times), written atomically.

The content is the caller's; this module only makes it JSON-safe and writes it
so that a kill leaves either the previous complete file or the new one.
"""

from __future__ import annotations

import datetime as _dt
import enum
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

import attrs
import numpy as np

from hedgehog.io.atomic import atomic_write_text


def to_jsonable(obj: Any) -> Any:
    """A copy of ``obj`` made of JSON types only.

    numpy scalars and arrays become Python numbers and lists, NaN and
    infinities become ``null`` (strict JSON has no such numbers), paths become
    strings, datetimes ISO 8601 strings, attrs instances dicts, tuples and sets
    lists, enums their value; mapping keys become strings. Anything else becomes
    its ``str``.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, set | frozenset):
        return [to_jsonable(v) for v in sorted(obj, key=repr)]
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, _dt.datetime | _dt.date | _dt.time):
        return obj.isoformat()
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if attrs.has(type(obj)):
        return to_jsonable(attrs.asdict(obj, recurse=False))
    return str(obj)


def write_run_json(path: str | os.PathLike[str], data: Mapping[str, Any], *, fsync: bool = True) -> Path:
    """Write ``data`` (made JSON-safe by :func:`to_jsonable`) to ``path`` atomically, indented."""
    text = json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text, fsync=fsync)


def read_run_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The content of a ``run.json``."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)
