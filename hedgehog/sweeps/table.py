"""The results table of a sweep: one row per run, written atomically as Parquet and CSV after every run.

Columns: ``run`` (index), one column per swept key (the dotted name), ``seed``, ``status``
(``finished``, ``stopped``, ``failed``, ``pending``), ``error``, ``wall_time`` (s, of the run on
its worker), ``reused`` (finished by an earlier invocation), ``worker``, ``run_dir``,
``fingerprint`` and the summary quantities of :data:`hedgehog.analysis.SUMMARY_UNITS`.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hedgehog.io.atomic import atomic_path, atomic_write_text

LEAD = ("run",)
TAIL = ("seed", "status", "error", "wall_time", "reused", "worker", "run_dir", "fingerprint")


def frame(rows: Iterable[Mapping[str, Any]], axes: Sequence[str] = ()) -> Any:
    """The rows as a :class:`pandas.DataFrame` sorted by run, columns in the documented order."""
    import pandas as pd

    df = pd.DataFrame(list(rows))
    if df.empty:
        return pd.DataFrame(columns=[*LEAD, *axes, *TAIL])
    first = [c for c in (*LEAD, *axes, *TAIL) if c in df.columns]
    df = df[first + [c for c in df.columns if c not in first]]
    return df.sort_values("run", kind="stable").reset_index(drop=True)


def write(df: Any, out_dir: str | Path, stem: str = "results") -> tuple[Path, Path]:
    """Write ``df`` to ``<stem>.parquet`` and ``<stem>.csv`` in ``out_dir`` atomically; returns both paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parquet, csv = out / f"{stem}.parquet", out / f"{stem}.csv"
    with atomic_path(parquet) as tmp:
        df.to_parquet(tmp, index=False)
    buf = io.StringIO()
    df.to_csv(buf, index=False)
    atomic_write_text(csv, buf.getvalue())
    return parquet, csv
