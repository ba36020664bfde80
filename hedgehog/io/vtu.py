"""The VTK XML UnstructuredGrid file (``.vtu``) with appended data, and ParaView's ``.pvd`` collection.

One :class:`Grid` (points, cells, point, cell and field data) is one ``.vtu``: an XML head
followed by every array in one ``<AppendedData encoding="raw">`` block, raw (each array a
``UInt64`` byte count and its bytes, the VTK format's "appended raw") or compressed
(``vtkZLibDataCompressor`` or ``vtkLZMADataCompressor``: each array in blocks of
:data:`BLOCK` bytes behind the block table of the VTK format). Field data may hold strings
(VTK ``String`` arrays); arrays may name their components (``ComponentName<k>``).

Why not a library: meshio (the former writer) writes inline base64 only (a third larger
than raw, and slower) and no string field data; pyevtk writes no compressed data; the
``vtk`` wheel itself is a 100 MB dependency. The format is VTK's documented XML format
(https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html), and the tests read
every file hedgehog writes with VTK's own reader. :func:`read_vtu` reads the files
:func:`write_vtu` writes (hedgehog's figures and restarts use it; ParaView needs neither).
"""

from __future__ import annotations

import lzma
import os
import sys
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO
from xml.sax.saxutils import quoteattr

import attrs
import numpy as np

from hedgehog.errors import HedgehogError
from hedgehog.io.atomic import atomic_path

#: VTK cell types used by hedgehog.
VTK_VERTEX, VTK_LINE, VTK_TRIANGLE = 1, 3, 5
#: Compressors of the VTK XML format by hedgehog's name (None: raw).
COMPRESSORS = {"zlib": "vtkZLibDataCompressor", "lzma": "vtkLZMADataCompressor"}
#: Uncompressed size of a compressed block (bytes).
BLOCK = 1 << 20
#: zlib's level: 1 compresses these frames almost as well as the default 6, several times faster.
ZLIB_LEVEL = 1

_TYPES: dict[np.dtype[Any], str] = {
    np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32", np.dtype(np.int64): "Int64",
    np.dtype(np.int32): "Int32", np.dtype(np.int8): "Int8", np.dtype(np.uint8): "UInt8"}
_DTYPES = {v: k for k, v in _TYPES.items()}
_HEADER = np.dtype("<u8")
_MARK = b'<AppendedData encoding="raw">'


class VTUError(HedgehogError):
    """A ``.vtu`` file that :func:`read_vtu` cannot read (not hedgehog's layout, or truncated)."""


Field = np.ndarray | Sequence[str]


@attrs.frozen(eq=False)
class Grid:
    """One unstructured grid: what one ``.vtu`` holds.

    Cell ``k`` has the points ``connectivity[offsets[k-1]:offsets[k]]`` (``offsets`` are the
    end offsets, as VTK stores them) and the VTK type ``types[k]``. Data arrays have one
    row per point (cell) and one or more columns; field data arrays are numbers or lists of
    strings of any length. ``scalars``, ``vectors`` and ``tensors`` name the active arrays
    (ParaView colours a new display by its active scalars).
    """

    points: np.ndarray                          #: (P, 3) float64
    connectivity: np.ndarray                    #: (C,) integer point indices
    offsets: np.ndarray                         #: (M,) integer end offsets into connectivity
    types: np.ndarray                           #: (M,) uint8 VTK cell types
    point_data: Mapping[str, np.ndarray] = attrs.field(factory=dict)
    cell_data: Mapping[str, np.ndarray] = attrs.field(factory=dict)
    field_data: Mapping[str, Field] = attrs.field(factory=dict)
    component_names: Mapping[str, Sequence[str]] = attrs.field(factory=dict)
    active_point: Mapping[str, str] = attrs.field(factory=dict)  #: {"Scalars": name, "Vectors": ..., ...}
    active_cell: Mapping[str, str] = attrs.field(factory=dict)

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_cells(self) -> int:
        return len(self.types)


class _Appended:
    """The appended block being built: every array's encoded bytes and its offset in the block."""

    def __init__(self, compression: str | None) -> None:
        self.compression = compression
        self.chunks: list[bytes | memoryview] = []
        self.size = 0

    def add(self, data: bytes | memoryview) -> int:
        """Append one array's bytes (encoded as the compression says); returns its offset."""
        offset = self.size
        n = len(data)
        if self.compression is None:
            parts = [np.array([n], dtype=_HEADER).tobytes(), data]
        else:
            raw = memoryview(data).cast("B")
            blocks = [self._compress(raw[k:k + BLOCK]) for k in range(0, n, BLOCK)]
            table = np.array([len(blocks), BLOCK, n % BLOCK, *map(len, blocks)], dtype=_HEADER)
            parts = [table.tobytes(), *blocks]
        for p in parts:
            self.chunks.append(p)
            self.size += len(p)
        return offset

    def _compress(self, block: memoryview) -> bytes:
        if self.compression == "zlib":
            return zlib.compress(block, ZLIB_LEVEL)
        return lzma.compress(block)


def _bytes(a: np.ndarray) -> memoryview:
    """The little-endian bytes of ``a`` (no copy for a contiguous little-endian array)."""
    a = np.ascontiguousarray(a)
    if a.dtype.byteorder == ">" or (a.dtype.byteorder == "=" and sys.byteorder == "big"):
        a = a.astype(a.dtype.newbyteorder("<"))
    return memoryview(a).cast("B")  # type: ignore[arg-type]


def _strings(values: Sequence[str]) -> bytes:
    """VTK's encoding of a string array: every value UTF-8, each ended by a NUL byte."""
    return b"".join(v.encode() + b"\0" for v in values)


def _array_tag(tag: str, name: str, a: np.ndarray, offset: int, components: Sequence[str] = (),
               tuples: bool = False) -> str:
    dtype = _TYPES.get(a.dtype)
    if dtype is None:
        raise TypeError(f"array {name!r}: dtype {a.dtype} has no VTK type (use one of {list(_TYPES)})")
    attrs_ = [f"type={quoteattr(dtype)}", f"Name={quoteattr(name)}"]
    if a.ndim == 2:
        attrs_.append(f'NumberOfComponents="{a.shape[1]}"')
        attrs_ += [f"ComponentName{k}={quoteattr(c)}" for k, c in enumerate(components)]
    if tuples:
        attrs_.append(f'NumberOfTuples="{len(a)}"')
    return f'<{tag} {" ".join(attrs_)} format="appended" offset="{offset}"/>'


def _data_section(tag: str, arrays: Mapping[str, np.ndarray], active: Mapping[str, str],
                  names: Mapping[str, Sequence[str]], block: _Appended, n: int) -> list[str]:
    act = "".join(f" {k}={quoteattr(v)}" for k, v in active.items())
    lines = [f"      <{tag}{act}>"]
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.shape[:1] != (n,) or a.ndim > 2:
            raise ValueError(f"{tag} array {name!r} has shape {a.shape}; expected ({n},) or ({n}, k)")
        lines.append("        " + _array_tag("DataArray", name, a, block.add(_bytes(a)), names.get(name, ())))
    lines.append(f"      </{tag}>")
    return lines


def _field_section(fields: Mapping[str, Field], block: _Appended) -> list[str]:
    lines = ["    <FieldData>"]
    for name, v in fields.items():
        if isinstance(v, np.ndarray):
            a = v.reshape(-1) if v.ndim == 0 else v
            lines.append("      " + _array_tag("DataArray", name, a, block.add(_bytes(a)), tuples=True))
        else:
            values = [str(x) for x in v]
            offset = block.add(_strings(values))
            lines.append(f'      <Array type="String" Name={quoteattr(name)} NumberOfTuples="{len(values)}" '
                         f'format="appended" offset="{offset}"/>')
    lines.append("    </FieldData>")
    return lines


def encode_vtu(grid: Grid, compression: str | None = None) -> tuple[bytes, list[bytes | memoryview]]:
    """The XML head (through ``_``) and the appended chunks of ``grid``: the file is their concatenation."""
    if compression is not None and compression not in COMPRESSORS:
        raise ValueError(f"compression must be None or one of {sorted(COMPRESSORS)}, got {compression!r}")
    block = _Appended(compression)
    comp = f' compressor="{COMPRESSORS[compression]}"' if compression else ""
    head = ['<?xml version="1.0"?>',
            f'<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt64"{comp}>',
            "  <UnstructuredGrid>"]
    head += _field_section(grid.field_data, block)
    head.append(f'    <Piece NumberOfPoints="{grid.n_points}" NumberOfCells="{grid.n_cells}">')
    head += _data_section("PointData", grid.point_data, grid.active_point, grid.component_names, block,
                          grid.n_points)
    head += _data_section("CellData", grid.cell_data, grid.active_cell, grid.component_names, block,
                          grid.n_cells)
    pts = np.asarray(grid.points, dtype=np.float64)
    head += ["      <Points>",
             "        " + _array_tag("DataArray", "Points", pts, block.add(_bytes(pts))),
             "      </Points>",
             "      <Cells>"]
    for name, a in (("connectivity", grid.connectivity), ("offsets", grid.offsets),
                    ("types", np.asarray(grid.types, dtype=np.uint8))):
        a = np.asarray(a)
        head.append("        " + _array_tag("DataArray", name, a, block.add(_bytes(a))))
    head += ["      </Cells>", "    </Piece>", "  </UnstructuredGrid>", "  " + _MARK.decode(), "   _"]
    return "\n".join(head).encode(), block.chunks


def write_vtu(path: str | os.PathLike[str], grid: Grid, *, compression: str | None = None,
              fsync: bool = True) -> Path:
    """Write ``grid`` to the ``.vtu`` file ``path`` atomically (``hedgehog.io.atomic``); returns the path.

    ``compression``: None (raw), ``"zlib"`` or ``"lzma"``.
    """
    head, chunks = encode_vtu(grid, compression)
    with atomic_path(path, fsync=fsync) as tmp, open(tmp, "wb") as fh:
        try:
            _write_all(fh, [head, *chunks, b"\n  </AppendedData>\n</VTKFile>\n"])
        except OSError as exc:
            if exc.filename is not None:
                raise
            raise OSError(exc.errno, exc.strerror, str(tmp)) from exc  # a full disk names its file
    return Path(path)


def _write_all(fh: BinaryIO, chunks: Iterable[bytes | memoryview]) -> None:
    for c in chunks:
        fh.write(c)


# -- reading --------------------------------------------------------------------------------
def _decode(raw: bytes, start: int, compressor: str | None) -> tuple[bytes, int]:
    """The decoded bytes of the array at ``raw[start:]`` and the offset after it."""
    if compressor is None:
        (n,) = np.frombuffer(raw, dtype=_HEADER, count=1, offset=start)
        begin = start + _HEADER.itemsize
        if begin + int(n) > len(raw):
            raise ValueError(f"an array of {int(n)} bytes at offset {start} runs past the end")
        return raw[begin:begin + int(n)], begin + int(n)
    (nb,) = np.frombuffer(raw, dtype=_HEADER, count=1, offset=start)
    table = np.frombuffer(raw, dtype=_HEADER, count=3 + int(nb), offset=start)
    pos = start + _HEADER.itemsize * (3 + int(nb))
    out = []
    unpack = zlib.decompress if compressor == COMPRESSORS["zlib"] else lzma.decompress
    for size in table[3:]:
        if pos + int(size) > len(raw):
            raise ValueError(f"a compressed block at offset {pos} runs past the end")
        out.append(unpack(raw[pos:pos + int(size)]))
        pos += int(size)
    return b"".join(out), pos


def _read_array(el: ET.Element, data: bytes, compressor: str | None) -> np.ndarray | list[str]:
    buf, _ = _decode(data, int(el.get("offset", "0")), compressor)
    if el.get("type") == "String":
        return [s.decode() for s in buf.split(b"\0")[:-1]]
    a = np.frombuffer(buf, dtype=_DTYPES[str(el.get("type"))].newbyteorder("<"))
    k = int(el.get("NumberOfComponents", "1"))
    return a.reshape(-1, k) if k > 1 else a


def read_vtu(path: str | os.PathLike[str], *, arrays: Iterable[str] | None = None,
             geometry: bool = True) -> Grid:
    """Read a ``.vtu`` written by :func:`write_vtu` (raw or compressed appended data).

    ``arrays`` limits the point, cell and field arrays read to those names (default: all);
    ``geometry=False`` skips the points and cells (empty arrays instead).
    """
    try:
        return _read(Path(path), arrays, geometry)
    except (KeyError, ValueError, IndexError, zlib.error, lzma.LZMAError) as exc:
        raise VTUError(f"{path}: truncated or damaged ({exc})") from None


def _read(path: Path, arrays: Iterable[str] | None, geometry: bool) -> Grid:
    raw = path.read_bytes()
    mark = raw.find(_MARK)
    start = raw.find(b"_", mark + len(_MARK)) + 1
    if mark < 0 or start <= 0:
        raise VTUError(f"{path}: not a .vtu with raw appended data")
    if not raw.rstrip().endswith(b"</VTKFile>"):
        raise VTUError(f"{path}: truncated (no closing </VTKFile>)")
    try:
        root = ET.fromstring(raw[:mark] + b"</VTKFile>")
    except ET.ParseError as exc:
        raise VTUError(f"{path}: damaged XML head ({exc})") from None
    compressor = root.get("compressor")
    data = raw[start:]
    wanted = None if arrays is None else set(arrays)

    def section(el: ET.Element | None) -> dict:
        out: dict = {}
        for a in (el if el is not None else []):
            name = str(a.get("Name"))
            if wanted is None or name in wanted:
                out[name] = _read_array(a, data, compressor)
        return out

    grid_el = root.find("UnstructuredGrid")
    piece = grid_el.find("Piece") if grid_el is not None else None
    if grid_el is None or piece is None:
        raise VTUError(f"{path}: no UnstructuredGrid piece")
    names = {str(a.get("Name")): tuple(a.get(f"ComponentName{k}", "") for k in
                                       range(int(a.get("NumberOfComponents", "1"))))
             for a in piece.iter("DataArray") if a.get("ComponentName0") is not None}
    empty = np.zeros(0)
    points: np.ndarray | list[str]
    connectivity: np.ndarray | list[str]
    offsets: np.ndarray | list[str]
    types: np.ndarray | list[str]
    points = connectivity = offsets = types = empty
    if geometry:
        points = _read_array(piece.find("Points/DataArray"), data, compressor)  # type: ignore[arg-type]
        cells = {str(a.get("Name")): _read_array(a, data, compressor) for a in piece.find("Cells")}  # type: ignore[union-attr]
        connectivity, offsets, types = cells["connectivity"], cells["offsets"], cells["types"]
    pd, cd = piece.find("PointData"), piece.find("CellData")
    return Grid(points=np.asarray(points), connectivity=np.asarray(connectivity), offsets=np.asarray(offsets),
                types=np.asarray(types), point_data=section(pd), cell_data=section(cd),
                field_data=section(grid_el.find("FieldData")), component_names=names,
                active_point=dict(pd.attrib) if pd is not None else {},
                active_cell=dict(cd.attrib) if cd is not None else {})


# -- the .pvd collection -------------------------------------------------------------------
def pvd_text(entries: Sequence[tuple[float, str]]) -> str:
    """A ParaView collection listing ``(time in s, file relative to the .pvd)`` entries."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def read_pvd(path: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """The ``(time in s, absolute file path)`` entries of a ``.pvd`` collection, in file order."""
    p = Path(path)
    root = ET.parse(p).getroot()
    return [(float(d.get("timestep", "nan")), p.parent / str(d.get("file")))
            for d in root.iter("DataSet")]
