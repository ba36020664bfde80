"""Parameter sweeps on Dask: a base config, axes over dotted config keys, one task per run.

``hedgehog sweep SWEEP.toml`` and :func:`hedgehog.sweep` (docs/sweeps.md). The modules:
:mod:`.overrides` (dotted keys), :mod:`.design` (grid, Latin hypercube, seeds), :mod:`.spec`
(the sweep file), :mod:`.record` (fingerprints, skipping finished runs), :mod:`.task` (one run
on a worker), :mod:`.execute` (Dask), :mod:`.table` (results), :mod:`.figure`, :mod:`.api`.
Dask, pandas and pyarrow are imported only when a sweep runs (the ``sweep`` extra).
"""

from __future__ import annotations

from typing import Any


def sweep(*args: Any, **kwargs: Any) -> Any:
    """:func:`hedgehog.sweeps.api.sweep` (imported on first use)."""
    from hedgehog.sweeps.api import sweep as _sweep

    return _sweep(*args, **kwargs)


__all__ = ["sweep"]
