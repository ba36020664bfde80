"""The frames read by VTK's own reader and measured by its own filters (those ParaView runs): exact particle
areas, particle stresses that add up to the boundary's, every series with its arrays, units and field data;
and every array against the simulation it was written from."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import vtk
from vtk.util.numpy_support import vtk_to_numpy

import hedgehog as hh
from hedgehog import stress
from hedgehog.io import VTKWriter, read_pvd, read_vtu
from hedgehog.io.datasets import (
    FIELD_ARRAYS,
    SERIES,
    TABLES,
    TENSOR_COMPONENTS,
    FrameData,
    frame_grids,
    units,
)
from hedgehog.io.vtu import VTK_LINE, VTK_TRIANGLE, VTK_VERTEX, Grid, write_vtu
from tests.scenes import box_around, build, random_particles

DOCS = Path(__file__).resolve().parents[1] / "docs" / "output.md"
VTK_TYPES = {"Float64": vtk.VTK_DOUBLE, "Int64": vtk.VTK_LONG_LONG, "Int32": vtk.VTK_INT}


def read(path: Path) -> vtk.vtkUnstructuredGrid:
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    assert r.GetErrorCode() == 0, path
    return r.GetOutput()


def cell_array(g: vtk.vtkDataSet, name: str) -> np.ndarray:
    a = g.GetCellData().GetArray(name)
    assert a is not None, name
    return vtk_to_numpy(a)


def point_array(g: vtk.vtkDataSet, name: str) -> np.ndarray:
    a = g.GetPointData().GetArray(name)
    assert a is not None, name
    return vtk_to_numpy(a)


def field(g: vtk.vtkDataSet, name: str) -> list:
    a = g.GetFieldData().GetAbstractArray(name)
    assert a is not None, name
    return [a.GetVariantValue(k).ToString() if isinstance(a, vtk.vtkStringArray) else a.GetTuple1(k)
            for k in range(a.GetNumberOfValues())]


def cell_areas(g: vtk.vtkDataSet) -> np.ndarray:
    """Each cell's area by vtkCellSizeFilter (ParaView's Cell Size)."""
    f = vtk.vtkCellSizeFilter()
    f.SetInputData(g)
    f.ComputeAreaOn()
    f.Update()
    return vtk_to_numpy(f.GetOutput().GetCellData().GetArray("Area"))


def frames_of(run: Path, name: str) -> list[tuple[float, Path]]:
    entries = read_pvd(run / f"{name}.pvd")
    assert entries and all(f.exists() for _, f in entries)
    return entries


def test_every_series_loads_in_vtk_with_its_arrays_units_and_field_data(compaction_run: Path) -> None:
    steps = None
    for name in SERIES:
        entries = frames_of(compaction_run, name)
        frame_steps = [int(re.search(r"_(\d+)\.vtu$", f.name).group(1)) for _, f in entries]
        steps = steps or frame_steps
        assert frame_steps == steps, "every series has the same frames"
        arrays, where, extra = TABLES[name]
        for t, f in entries:
            g = read(f)
            data = g.GetPointData() if where == "point" else g.GetCellData()
            other = g.GetCellData() if where == "point" else g.GetPointData()
            got = [data.GetArrayName(k) for k in range(data.GetNumberOfArrays())]
            assert got == [a.name for a in arrays] and other.GetNumberOfArrays() == 0
            n = g.GetNumberOfPoints() if where == "point" else g.GetNumberOfCells()
            for a in arrays:
                arr = data.GetArray(a.name)
                assert arr.GetNumberOfTuples() == n
                assert arr.GetNumberOfComponents() == max(len(a.components), 1)
                assert [arr.GetComponentName(k) for k in range(len(a.components))] == list(a.components)
            fd = g.GetFieldData()
            names = [fd.GetAbstractArray(k).GetName() for k in range(fd.GetNumberOfArrays())]
            assert names == [a.name for a in (*FIELD_ARRAYS, *extra)] + ["array_names", "array_units"]
            assert dict(zip(field(g, "array_names"), field(g, "array_units"), strict=True)) == units(name)
            assert field(g, "TimeValue") == [t]
            assert field(g, "step") == [frame_steps[entries.index((t, f))]]
            types = {g.GetCellType(k) for k in range(g.GetNumberOfCells())}
            assert types == {{"particles": VTK_TRIANGLE, "centres": VTK_VERTEX}.get(name, VTK_LINE)}
        stages = {field(read(f), "stage")[0] for _, f in entries}
        assert {"compact", "unload"} <= stages <= {"compact", "hold", "unload"}


def test_vtk_measures_every_particle_area_exactly(compaction_run: Path) -> None:
    """vtkCellSizeFilter and vtkIntegrateAttributes (ParaView's Cell Size and Integrate Variables) give
    hedgehog's polygon area of every particle to 1e-12, in every frame."""
    for _, f in frames_of(compaction_run, "particles"):
        g = read(f)
        pid = cell_array(g, "particle_id")
        n = int(pid.max()) + 1
        measured = np.bincount(pid, weights=cell_areas(g), minlength=n)
        area = cell_array(g, "area")
        exact = np.zeros(n)
        exact[pid] = area
        np.testing.assert_allclose(measured, exact, rtol=1e-12)
        # the exact area of each polygon (the shoelace formula over its tips) is hedgehog's A_p
        pts = vtk_to_numpy(g.GetPoints().GetData())[:, :2]
        tips = read_vtu(f).connectivity.reshape(-1, 3)[:, 1]
        x, y = pts[tips, 0], pts[tips, 1]
        nxt = read_vtu(f).connectivity.reshape(-1, 3)[:, 2]
        shoelace = np.bincount(pid, weights=0.5 * (x * pts[nxt, 1] - pts[nxt, 0] * y), minlength=n)
        np.testing.assert_allclose(shoelace, exact, rtol=1e-12)
        integ = vtk.vtkIntegrateAttributes()
        integ.SetInputData(g)
        integ.Update()
        total = vtk_to_numpy(integ.GetOutput().GetCellData().GetArray("Area"))[0]
        assert total == pytest.approx(exact.sum(), rel=1e-12)


def test_polygon_cells_would_be_measured_wrong(compaction_run: Path) -> None:
    """Why the fan: the same particles as VTK polygon cells (the former frames) get a wrong area."""
    f = frames_of(compaction_run, "particles")[-1][1]
    g = read_vtu(f)
    tri = g.connectivity.reshape(-1, 3)
    pid = g.cell_data["particle_id"]
    cut = np.flatnonzero(np.diff(pid)) + 1
    polys = np.split(tri[:, 1], cut)
    ugrid = vtk.vtkUnstructuredGrid()
    points = vtk.vtkPoints()
    points.SetDataTypeToDouble()
    for p in g.points:
        points.InsertNextPoint(*p)
    ugrid.SetPoints(points)
    for poly in polys:
        ugrid.InsertNextCell(vtk.VTK_POLYGON, len(poly), [int(i) for i in poly])
    area = np.array([g.cell_data["area"][pid == p][0] for p in range(len(polys))])
    wrong = cell_areas(ugrid) / area - 1.0
    assert np.abs(wrong).max() > 1e-3


def test_particle_stresses_add_up_to_the_boundary(compaction_run: Path) -> None:
    """sum_p A_p sigma_p + sum_p c_p (x) F_p = - sum over wall contacts of X (x) F_wall, to 1e-9, in every
    frame of a real die compaction, from what VTK reads: areas by vtkCellSizeFilter, stresses, centres and
    net contact forces of the particles, contact points and forces of the spikes."""
    checked = 0
    series = [frames_of(compaction_run, name) for name in SERIES]
    for (_, fp), (_, fc), (_, fs), (_, fw) in zip(*series, strict=True):
        part, cent, spikes, walls = read(fp), read(fc), read(fs), read(fw)
        pid = cell_array(part, "particle_id")
        n = cent.GetNumberOfPoints()
        area = np.bincount(pid, weights=cell_areas(part), minlength=n)
        first = np.unique(pid, return_index=True)[1]
        sigma = cell_array(part, "stress")[first].reshape(n, 3, 3)
        np.testing.assert_array_equal(sigma, point_array(cent, "stress").reshape(n, 3, 3))
        assert np.all(sigma[:, 2, :] == 0) and np.all(sigma[:, :, 2] == 0)
        center = point_array(cent, "center")[:, :2]
        force = point_array(cent, "contact_force")[:, :2]
        moments = area[:, None, None] * sigma[:, :2, :2]
        lhs = moments.sum(axis=0) + np.einsum("pi,pj->ij", center, force)
        wall = cell_array(spikes, "wall")
        partner = cell_array(spikes, "partner")
        on = wall >= 0
        x = cell_array(spikes, "contact_point")[on, :2]
        f_wall = cell_array(spikes, "contact_force")[on, :2]
        rhs = -np.einsum("ki,kj->ij", x, f_wall)
        if not on.any():  # the contacts between particles cancel (to rounding)
            assert np.abs(lhs).max() <= 1e-12 * max(np.abs(moments).sum(), 1e-300)
            continue
        assert np.abs(lhs - rhs).max() <= 1e-9 * np.abs(rhs).max()
        # the walls record the sums of their spikes' contact forces
        per_wall = np.zeros((walls.GetNumberOfCells(), 2))
        np.add.at(per_wall, wall[on], f_wall)
        np.testing.assert_allclose(per_wall, cell_array(walls, "force")[:, :2], rtol=1e-12,
                                   atol=1e-14 * np.abs(per_wall).max())
        if set(wall[on].tolist()) == {0, 1, 2, 3} and (partner >= 0).sum() > n:
            checked += 1
    assert checked >= 3, "several frames with contacts between particles and with all four walls"


def test_compressed_frames_read_back_equal_in_vtk(tmp_path: Path) -> None:
    parts = random_particles(3, 6, spacing=1.6)
    sim = build(parts, box_around(parts, reach=1.0, speed=0.5))
    sim.run(5)
    frames = {}
    for comp in (None, "zlib", "lzma"):
        w = VTKWriter(tmp_path / str(comp), 1, compression=comp, fsync=False)
        w(sim)
        frames[comp] = {name: read(w.frame_path(sim.timestep, name)) for name in SERIES}
    assert (tmp_path / "zlib" / "frames" / "particles_00000005.vtu").stat().st_size < \
        (tmp_path / "None" / "frames" / "particles_00000005.vtu").stat().st_size
    for comp in ("zlib", "lzma"):
        for name in SERIES:
            a, b = frames[None][name], frames[comp][name]
            arrays, where, _ = TABLES[name]
            for arr in arrays:
                get = point_array if where == "point" else cell_array
                np.testing.assert_array_equal(get(a, arr.name), get(b, arr.name))
            np.testing.assert_array_equal(vtk_to_numpy(a.GetPoints().GetData()),
                                          vtk_to_numpy(b.GetPoints().GetData()))


def test_blocks_larger_than_one_compressed_block_and_empty_arrays(tmp_path: Path) -> None:
    big = np.arange(300_000, dtype=np.float64)  # 2.4 MB: three blocks of 1 MiB
    grid = Grid(points=np.zeros((300_000, 3)), connectivity=np.zeros(0, dtype=np.int64),
                offsets=np.zeros(0, dtype=np.int64), types=np.zeros(0, dtype=np.uint8),
                point_data={"x": big}, field_data={"none": np.zeros(0), "names": ["a", "é", ""]})
    for comp in (None, "zlib", "lzma"):
        path = write_vtu(tmp_path / f"{comp}.vtu", grid, compression=comp, fsync=False)
        g = read(path)
        np.testing.assert_array_equal(point_array(g, "x"), big)
        assert field(g, "names") == ["a", "é", ""]
        assert g.GetFieldData().GetArray("none").GetNumberOfTuples() == 0
        back = read_vtu(path)
        np.testing.assert_array_equal(back.point_data["x"], big)
        assert back.field_data["names"] == ["a", "é", ""]


def test_every_array_is_documented_with_its_unit() -> None:
    """docs/output.md has a table row for every array and field array, with the unit of the table."""
    text = DOCS.read_text()
    section = text[text.index("## VTK frames"):]
    section = section[:section.index("\n## ", 1)]
    rows = dict(re.findall(r"^\| `([A-Za-z_]+)` \| ([^|]+?) \|", section, flags=re.M))
    for name in SERIES:
        for array, unit in units(name).items():
            assert array in rows, f"docs/output.md has no row for {array}"
            assert rows[array].strip() == unit, f"{array}: docs say {rows[array]!r}, the frames {unit!r}"


# -- every array against the simulation -------------------------------------------------------
def test_every_array_matches_the_simulation() -> None:
    law = hh.Prandtl(E=100.0, yield_stress=0.5)
    parts = random_particles(11, 9, spacing=1.6, law=None)
    parts[4] = hh.Particle.random_star(9, 1.0, tuple(parts[4].center), law, seed=4)
    sim = build(parts, box_around(parts, reach=1.0, speed=0.5))
    sim.run(1)
    start = sim.state.center.copy()
    sim.run(6)
    before = sim.last.configuration.center.copy()
    g = frame_grids(sim, reference=start)
    s, n = sim.state, sim.n_particles
    part, cent, spikes, walls = (g[name] for name in SERIES)
    # one row per particle; the triangles carry their particle's values
    for a, _, _ in [TABLES["centres"]]:
        for arr in a:
            np.testing.assert_array_equal(part.cell_data[arr.name], cent.point_data[arr.name][s.owner])
    p = cent.point_data
    np.testing.assert_array_equal(p["particle_id"], np.arange(n))
    np.testing.assert_array_equal(p["center"][:, :2], s.center)
    np.testing.assert_array_equal(p["displacement"][:, :2], s.center - start)
    np.testing.assert_array_equal(p["rotation"], s.rotation)
    np.testing.assert_allclose(p["velocity"][:, :2], (s.center - before) / sim.dt, rtol=1e-12)
    np.testing.assert_allclose(p["contact_force"][:, :2], sim.last.particle_force, rtol=1e-12,
                               atol=1e-12 * np.abs(sim.last.particle_force).max())
    np.testing.assert_array_equal(p["net_force"][:, :2], sim.last.particle_force)
    np.testing.assert_array_equal(p["moment"], sim.last.moment)
    for vec in ("center", "displacement", "velocity", "contact_force", "net_force"):
        np.testing.assert_array_equal(p[vec][:, 2], 0.0)
    sigma = stress.particle_stress(stress.contacts(sim), s.center, sim.area)
    np.testing.assert_array_equal(p["stress"].reshape(n, 3, 3)[:, :2, :2], sigma)
    assert part.component_names["stress"] == TENSOR_COMPONENTS
    np.testing.assert_array_equal(p["pressure"], stress.pressure(sigma))
    np.testing.assert_array_equal(p["von_mises"], stress.von_mises(sigma))
    # contacts and coordination by brute force over the spikes
    loaded = np.flatnonzero(s.force > 0)
    touching = [set() for _ in range(n)]
    count = np.zeros(n, dtype=int)
    for i in loaded:
        a = s.owner[i]
        count[a] += 1
        if s.partner[i] >= 0:
            count[s.partner[i]] += 1
            touching[a].add(("p", int(s.partner[i])))
            touching[s.partner[i]].add(("p", int(a)))
        else:
            touching[a].add(("w", int(s.wall[i])))
    np.testing.assert_array_equal(p["contacts"], count)
    np.testing.assert_array_equal(p["coordination"], [len(t) for t in touching])
    assert p["coordination"].max() >= 2
    np.testing.assert_array_equal(p["area"], sim.area)
    np.testing.assert_array_equal(p["area_ratio"], sim.area / sim.initial_area)
    eps = [s.plastic_strain[s.first[k]:s.first[k + 1]] for k in range(n)]
    np.testing.assert_allclose(p["plastic_strain_mean"], [e.mean() for e in eps], rtol=1e-12)
    np.testing.assert_array_equal(p["plastic_strain_max"], [e.max() for e in eps])
    assert p["plastic_strain_max"].max() > 0
    # materials: two Prandtl parameter sets of random_particles and the one of particle 4
    names = cent.field_data["material_names"]
    assert sorted(names) == ["Prandtl(E=100, yield_stress=0.5)", "Prandtl(E=100, yield_stress=1)",
                             "Prandtl(E=60, yield_stress=2)"]
    laws = [parts[k].law for k in range(n)]
    for k in range(n):
        assert names[p["material"][k]] == f"Prandtl(E={laws[k].E:g}, yield_stress={laws[k].yield_stress:g})"
    # spikes
    c = spikes.cell_data
    np.testing.assert_array_equal(c["spike_id"], np.arange(s.n_spikes))
    np.testing.assert_array_equal(c["particle_id"], s.owner)
    np.testing.assert_array_equal(c["force"], s.force)
    u = sim.last.geometry.direction
    np.testing.assert_array_equal(c["contact_force"][:, :2],
                                  np.where(s.force[:, None] > 0, s.force[:, None] * u, 0.0))
    np.testing.assert_array_equal(c["contact_point"][:, :2], s.contact_point)
    np.testing.assert_array_equal(c["strain"], s.strain)
    np.testing.assert_array_equal(c["plastic_strain"], s.plastic_strain)
    np.testing.assert_array_equal(c["length"], s.length)
    np.testing.assert_array_equal(c["partner"], s.partner)
    np.testing.assert_array_equal(c["wall"], s.wall)
    seg = spikes.points[spikes.connectivity.reshape(-1, 2)]
    np.testing.assert_allclose(np.hypot(*(seg[:, 1, :2] - seg[:, 0, :2]).T), s.length, rtol=1e-12)
    # walls
    w = walls.cell_data
    np.testing.assert_array_equal(w["wall_id"], np.arange(4))
    np.testing.assert_array_equal(w["force"][:, :2], sim.boundary.force)
    np.testing.assert_array_equal(w["velocity"][:, :2], sim.boundary.velocity)
    assert walls.field_data["wall_names"] == ["bottom", "right", "top", "left"]
    f = part.field_data
    assert f["TimeValue"][0] == sim.time and f["step"][0] == 7 and f["dt"][0] == sim.dt
    assert f["stage"] == [""]


def test_velocity_before_the_first_step_and_without_a_known_step() -> None:
    parts = random_particles(2, 4, spacing=1.6)
    sim = build(parts, box_around(parts))
    np.testing.assert_array_equal(FrameData(sim).velocity, 0.0)
    sim.run(2)
    sim.last = None  # as after a restore: the step's start is not known
    assert np.isnan(FrameData(sim).velocity).all()


def test_a_truncated_frame_is_a_clear_error(tmp_path: Path) -> None:
    from hedgehog.io.vtu import VTUError

    parts = random_particles(1, 3, spacing=1.6)
    sim = build(parts, box_around(parts))
    for comp in (None, "zlib"):
        path = write_frame_of(sim, tmp_path / str(comp), comp)
        data = path.read_bytes()
        for cut in (len(data) // 3, len(data) - 40):
            path.write_bytes(data[:cut])
            with pytest.raises(VTUError, match=r"particles_00000000\.vtu"):
                read_vtu(path)


def write_frame_of(sim: hh.Simulation, folder: Path, compression: str | None) -> Path:
    w = VTKWriter(folder, 1, compression=compression, fsync=False)
    w(sim)
    return w.frame_path(sim.timestep, "particles")


def test_quasi_static_frames_carry_the_increment_and_balance_without_the_drag(tmp_path: Path) -> None:
    """With the quasi-static integrator (docs/model.md §6) every particle is in equilibrium: the frames'
    stresses alone add up to the boundary's (sum_p c_p (x) F_p vanishes to the tolerance); the field data
    give the increment's iterations and residual; the velocity is NaN (the start of an increment is not
    kept by the step)."""
    from hedgehog.integrators.quasistatic import QuasiStatic

    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    rng = np.random.default_rng(3)
    a = 1.9  # spacing of particles of radius 1: in contact from the start, with each other and the walls
    ps = [hh.Particle.random_star(16, 1.0, ((i + 0.5) * a, (j + 0.5) * a), law, seed=rng, angle_jitter=0.3,
                                  length_jitter=0.05) for j in range(3) for i in range(3)]
    b = hh.SimulationBuilder().add_particles(ps).add_die(hh.Die(3 * a, 3 * a, punch_velocity=0.01))
    sim = b.integrator(QuasiStatic(dt=1.0)).allow_overlaps().build()
    w = VTKWriter(tmp_path, 1, fsync=False)
    sim.run(3, callbacks=[w])
    cent = read(w.frame_path(3, "centres"))
    spikes = read(w.frame_path(3, "spikes"))
    assert field(cent, "iterations")[0] == sim.last_increment.iterations > 0
    assert field(cent, "residual")[0] == sim.last_increment.residual <= 1e-6
    assert np.isnan(point_array(cent, "velocity")[:, :2]).all()
    n = cent.GetNumberOfPoints()
    area = point_array(cent, "area")
    sigma = point_array(cent, "stress").reshape(n, 3, 3)[:, :2, :2]
    wall = cell_array(spikes, "wall")
    on = wall >= 0
    rhs = -np.einsum("ki,kj->ij", cell_array(spikes, "contact_point")[on, :2],
                     cell_array(spikes, "contact_force")[on, :2])
    assert set(wall[on].tolist()) == {0, 1, 2, 3} and (cell_array(spikes, "partner") >= 0).sum() > 10
    # |sum_p c_p (x) F_p| <= sum_p |c_p| |F_p|, and equilibrium means |F_p| <= tol f_ref (docs/model.md §6.4)
    center = point_array(cent, "center")[:, :2]
    bound = float(np.sum(np.hypot(*center.T) * 1e-6 * sim.problem.reference_force)) * 1.01
    drag_free = np.einsum("p,pij->ij", area, sigma)
    assert np.abs(rhs).max() > 1e3 * bound, "loaded well above the tolerance"
    assert np.abs(drag_free - rhs).max() <= bound


def test_a_frame_holds_one_dataset_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``write_frame`` builds each mesh after the previous one is written and released (a frame's
    memory is that of its largest dataset, not of the four together: 10^6 particles,
    docs/performance.md)."""
    import gc
    import weakref

    import hedgehog.io.vtk as vtk_io
    from hedgehog.io import write_frame

    parts = random_particles(3, 6, spacing=1.6)
    sim = build(parts, box_around(parts, reach=1.0, speed=0.5))
    sim.run(2)
    built: list[weakref.ref] = []
    inner = vtk_io.frame_grid

    def tracked(d: FrameData, name: str) -> Grid:
        gc.collect()
        assert all(ref() is None for ref in built), f"a dataset is still held while {name!r} is built"
        grid = inner(d, name)
        built.append(weakref.ref(grid))
        return grid

    monkeypatch.setattr(vtk_io, "frame_grid", tracked)
    paths = write_frame(tmp_path, sim)
    assert len(built) == len(SERIES) and sorted(paths) == sorted(SERIES)
    for name in SERIES:
        assert read(paths[name]).GetNumberOfPoints() > 0
