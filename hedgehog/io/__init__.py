"""File formats of a run: ParaView frames (:mod:`.vtk`: the datasets of :mod:`.datasets` in the
``.vtu`` files of :mod:`.vtu`), ``history.csv`` (:mod:`.history`),
checkpoints (:mod:`.checkpoint`), ``run.json`` (:mod:`.runinfo`), all written so that a kill
leaves only complete files (:mod:`.atomic`). The writers of a run (:mod:`hedgehog.writers`)
drive them.

See ``docs/output.md`` for every file, column and unit.
"""

from hedgehog.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text
from hedgehog.io.datasets import frame_grids
from hedgehog.io.history import HistoryWriter, read_history
from hedgehog.io.runinfo import to_jsonable, write_run_json
from hedgehog.io.vtk import VTKWriter, write_frame
from hedgehog.io.vtu import Grid, read_pvd, read_vtu, write_vtu

__all__ = [
    "Grid",
    "HistoryWriter",
    "VTKWriter",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "frame_grids",
    "read_history",
    "read_pvd",
    "read_vtu",
    "to_jsonable",
    "write_frame",
    "write_run_json",
    "write_vtu",
]
