"""First-party broad phases: :class:`CellList`, the O(N) uniform grid with a Verlet skin."""

from hedgehog_plugins.broadphase.cell_list import CellList

__all__ = ["CellList"]
