"""What a ParaView frame holds: four datasets and, for each, a table of its arrays (name, unit, function).

A frame of a simulation is four VTK unstructured grids (``docs/output.md``), each a
``.pvd`` series of its own so that ParaView shows them as four sources:

``particles``
    every particle as the exact fan of triangles from its centre (a star-shaped polygon is
    exactly that, docs/model.md §1), so that every VTK filter fills and measures it right:
    triangle ``i`` is ``(c_p, T_i, T_next(i))``, the sector of spike ``i``, so cell ``i`` of
    the grid belongs to spike ``i``. Points: the ``N`` centres, then the ``S`` tips. The
    per-particle arrays of :data:`PARTICLE_ARRAYS` are cell data (each triangle carries its
    particle's values).
``centres``
    one point (a VTK vertex) per particle at its centre, with the same arrays as point
    data: what Plot Data Over Time, glyphs and probes of one particle want.
``spikes``
    one line per spike from its particle's centre to its tip (points: centres, then tips),
    the arrays of :data:`SPIKE_ARRAYS` as cell data.
``walls``
    one line per wall ``p0 -> p1``, the arrays of :data:`WALL_ARRAYS` as cell data.

Every frame carries the field data of :data:`FIELD_ARRAYS` (time, step, stage, punch
position, ...) and the units of every array of its dataset (``array_names`` and
``array_units``, aligned string arrays). Vectors have three components (z = 0), as VTK's
filters expect; the particle stress is a 3x3 VTK tensor (components ``XX``, ``XY``, ...,
``ZZ``, row-major, the z row and column zero).

A quantity is one :class:`Array` line of a table: its name, unit, meaning and the
function of :class:`FrameData` that computes it. New state is one line: friction's
per-spike tangential force, stick/slip state and tangential displacement ``xi``
(docs/model.md §7) belong in :data:`SPIKE_ARRAYS`, as the quasi-static integrator's
iterations, residual and cuts per increment are three lines of :data:`FIELD_ARRAYS`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from hedgehog import measures, stress
from hedgehog.io.vtu import VTK_LINE, VTK_TRIANGLE, VTK_VERTEX, Grid

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

#: The datasets of a frame, in the order they are written.
SERIES: tuple[str, ...] = ("particles", "centres", "spikes", "walls")
#: Component names of a 3x3 VTK tensor, row-major (``index 3 i + j`` holds ``sigma_ij``).
TENSOR_COMPONENTS = ("XX", "XY", "XZ", "YX", "YY", "YZ", "ZX", "ZY", "ZZ")
VECTOR_COMPONENTS = ("X", "Y", "Z")


@attrs.frozen
class Array:
    """One array of a dataset: ``name``, ``unit`` (``-`` for a pure number), meaning, and how it is computed.

    ``of`` maps the :class:`FrameData` of a frame to one row per particle (spike, wall) or,
    for field data, to the value(s).
    """

    name: str
    unit: str
    doc: str
    of: Callable[[FrameData], np.ndarray | list[str]]
    components: tuple[str, ...] = ()


def _vec3(a: np.ndarray) -> np.ndarray:
    """(n, 3) float64 of (n, 2) vectors with z = 0."""
    out = np.zeros((len(a), 3))
    out[:, :2] = a
    return out


def _tensor9(t: np.ndarray) -> np.ndarray:
    """(n, 9) row-major 3x3 tensors of (n, 2, 2) ones, the z row and column zero."""
    out = np.zeros((len(t), 3, 3))
    out[:, :2, :2] = t
    return out.reshape(len(t), 9)


def material_ids(sim: Simulation) -> tuple[np.ndarray, list[str]]:
    """(N,) int32 material of every particle and the name of each material.

    Particles share a material when their spike law is of one class with the same
    parameter values (those of the particle's first spike); the names list the law and
    its parameters, e.g. ``Prandtl(E=100, yield_stress=5)``. Numbered by law group, then by value.
    """
    t = sim.topology
    ids = np.zeros(t.n_particles, dtype=np.int32)
    names: list[str] = []
    for g in sim.groups:
        law = g.law
        params = law.broadcast(len(g.index))
        keys = [k for k in law.parameters if np.issubdtype(np.asarray(params[k]).dtype, np.number)]
        owners, first = np.unique(t.owner[g.index], return_index=True)
        rows = np.stack([np.asarray(params[k], dtype=float)[first] for k in keys], axis=1) if keys \
            else np.zeros((len(owners), 0))
        unique, inverse = np.unique(rows, axis=0, return_inverse=True)
        ids[owners] = len(names) + inverse.reshape(-1)
        names += [f"{type(law).__name__}(" + ", ".join(f"{k}={v:g}" for k, v in zip(keys, row, strict=True))
                  + ")" for row in unique]
    return ids, names


class FrameData:
    """The quantities of one frame of ``sim``, each computed once (from the committed state and ``sim.last``).

    ``reference``: the centres (N, 2) (m) displacements are measured from (the series'
    first frame); None: the current centres.
    """

    def __init__(self, sim: Simulation, reference: np.ndarray | None = None) -> None:
        self.sim = sim
        self.state = sim.state
        self.reference = sim.state.center if reference is None else reference

    @property
    def n(self) -> int:
        return self.state.n_particles

    @cached_property
    def contacts(self) -> stress.Contacts:
        return stress.contacts(self.sim)

    @cached_property
    def area(self) -> np.ndarray:
        """(N,) polygon areas (m^2), docs/model.md §1."""
        return self.sim.area

    @cached_property
    def contact_force(self) -> np.ndarray:
        return stress.contact_force(self.contacts, self.n)

    @cached_property
    def stress(self) -> np.ndarray:
        """(N, 2, 2) Love-Weber stress (Pa) about the committed centres (:mod:`hedgehog.stress`)."""
        return stress.particle_stress(self.contacts, self.state.center, self.area)

    @cached_property
    def spike_force_vector(self) -> np.ndarray:
        return stress.spike_contact_force(self.sim)

    @cached_property
    def velocity(self) -> np.ndarray:
        """(N, 2) displacement over the last step over its dt (m/s); 0 before the first step.

        NaN where the last step's start is not known: after a restore (no step kept) and for
        an integrator whose committed evaluation is not the start of the step (the quasi-static one).
        """
        from hedgehog.integrators import ExplicitIntegrator

        sim = self.sim
        if sim.last is None or sim.last_increment is None:
            return np.zeros((self.n, 2)) if self.state.timestep == 0 else np.full((self.n, 2), np.nan)
        if not isinstance(sim.integrator, ExplicitIntegrator):
            return np.full((self.n, 2), np.nan)
        return (self.state.center - sim.last.configuration.center) / sim.last_increment.dt

    @cached_property
    def net_force(self) -> np.ndarray:
        """(N, 2) net force of the last evaluation (N/m): contacts, a constraint's correction, body force."""
        sim = self.sim
        if sim.last is not None:
            return sim.last.particle_force
        body = sim.external_force if sim.external_force is not None else 0.0
        return self.contact_force + body

    @cached_property
    def moment(self) -> np.ndarray:
        sim = self.sim
        return sim.last.moment if sim.last is not None else np.zeros(self.n)

    @cached_property
    def plastic_strain_mean(self) -> np.ndarray:
        s = self.state
        return np.bincount(s.owner, weights=s.plastic_strain, minlength=self.n) / np.maximum(
            s.topology.count, 1)

    @cached_property
    def plastic_strain_max(self) -> np.ndarray:
        s = self.state
        if s.n_spikes == 0:
            return np.zeros(self.n)
        return np.maximum.reduceat(s.plastic_strain, s.first[:-1])

    @cached_property
    def materials(self) -> tuple[np.ndarray, list[str]]:
        return material_ids(self.sim)

    def increment(self, name: str, default: float) -> float:
        """Attribute ``name`` of the last increment (``default`` before the first step)."""
        inc = self.sim.last_increment
        return default if inc is None else getattr(inc, name)

    @cached_property
    def last_dt(self) -> float:
        """The last step's dt (s); the integrator's before the first step."""
        inc = self.sim.last_increment
        return float(inc.dt) if inc is not None else float(self.sim.dt)


# -- the tables ----------------------------------------------------------------------------
#: Per particle: cell data of ``particles`` (on each of its triangles) and point data of ``centres``.
PARTICLE_ARRAYS: tuple[Array, ...] = (
    Array("particle_id", "-", "particle index p", lambda d: np.arange(d.n, dtype=np.int64)),
    Array("center", "m", "centre c_p", lambda d: _vec3(d.state.center), VECTOR_COMPONENTS),
    Array("displacement", "m", "c_p minus its value in the series' first frame (the initial state of a run)",
          lambda d: _vec3(d.state.center - d.reference), VECTOR_COMPONENTS),
    Array("rotation", "rad", "rotation phi_p, counter-clockwise", lambda d: d.state.rotation.astype(float)),
    Array("velocity", "m/s", "displacement over the last step divided by its dt (NaN where unknown)",
          lambda d: _vec3(d.velocity), VECTOR_COMPONENTS),
    Array("contact_force", "N/m", "net contact force F_p: the sum of the contact forces acting on p",
          lambda d: _vec3(d.contact_force), VECTOR_COMPONENTS),
    Array("net_force", "N/m", "net force of the last step: contacts, a constraint's correction, body force",
          lambda d: _vec3(d.net_force), VECTOR_COMPONENTS),
    Array("moment", "N", "net moment m_p of the last step (counter-clockwise)", lambda d: d.moment),
    Array("stress", "Pa", "Love-Weber stress sigma_p = (1/A_p) sum (X - c_p) (x) F, tension positive",
          lambda d: _tensor9(d.stress), TENSOR_COMPONENTS),
    Array("pressure", "Pa", "-(sigma_xx + sigma_yy)/2, compression positive",
          lambda d: stress.pressure(d.stress)),
    Array("von_mises", "Pa", "von Mises stress sqrt(3 J2) of the in-plane deviator of sigma_p",
          lambda d: stress.von_mises(d.stress)),
    Array("contacts", "-", "loaded spike contacts acting on p (its spikes and its partners')",
          lambda d: stress.contact_count(d.contacts, d.n)),
    Array("coordination", "-", "distinct neighbours touching p (particles and walls)",
          lambda d: stress.coordination(d.contacts, d.n, len(d.sim.boundary))),
    Array("area", "m^2", "polygon area A_p", lambda d: d.area),
    Array("area_ratio", "-", "A_p over its initial value", lambda d: d.area / d.sim.initial_area),
    Array("plastic_strain_mean", "-", "mean plastic strain eps_p of its spikes (compression positive)",
          lambda d: d.plastic_strain_mean),
    Array("plastic_strain_max", "-", "largest plastic strain eps_p of its spikes",
          lambda d: d.plastic_strain_max),
    Array("material", "-", "material: index into the field array material_names", lambda d: d.materials[0]),
)

#: Per spike: cell data of ``spikes``.
SPIKE_ARRAYS: tuple[Array, ...] = (
    Array("spike_id", "-", "spike index i", lambda d: np.arange(d.state.n_spikes, dtype=np.int64)),
    Array("particle_id", "-", "particle owning the spike", lambda d: d.state.owner.astype(np.int64)),
    Array("force", "N/m", "axial force f_i >= 0 of the last step", lambda d: d.state.force),
    Array("contact_force", "N/m",
          "force F_i = f_i u_i - F_t t the spike exerts on its partner or wall (0 if free)",
          lambda d: _vec3(d.spike_force_vector), VECTOR_COMPONENTS),
    Array("contact_point", "m", "crossing point X_i of the last step (NaN if free)",
          lambda d: _vec3(d.state.contact_point), VECTOR_COMPONENTS),
    Array("strain", "-", "total strain eps of the last step where indented, else eps_p",
          lambda d: d.state.strain),
    Array("plastic_strain", "-", "plastic strain eps_p (compression positive)",
          lambda d: d.state.plastic_strain),
    Array("length", "m", "current length l_i", lambda d: d.state.length),
    Array("partner", "-", "particle whose edge the spike presses on, or -1",
          lambda d: d.state.partner.astype(np.int64)),
    Array("wall", "-", "wall the spike presses on, or -1", lambda d: d.state.wall.astype(np.int64)),
    Array("tangential_force", "N/m", "friction F_t along the crossed edge's tangent t on the spike's owner "
          "(0 without friction or contact, docs/model.md §7)", lambda d: _friction(d, "force", 0.0)),
    Array("tangential_displacement", "m", "tangential elastic displacement xi of the contact (§7)",
          lambda d: d.state.xi),
    Array("slip", "-", "1 where the contact slips (|k_t xi| reached mu N), 0 where it sticks or is free",
          lambda d: _friction(d, "slip", 0).astype(np.int64)),
)


def _friction(d: FrameData, name: str, default: float) -> np.ndarray:
    """A per-spike array of the last evaluation's friction, ``default`` everywhere without friction."""
    fr = d.sim.last.friction if d.sim.last is not None else None
    return np.asarray(getattr(fr, name)) if fr is not None else np.full(d.state.n_spikes, default)

#: Per wall: cell data of ``walls``.
WALL_ARRAYS: tuple[Array, ...] = (
    Array("wall_id", "-", "wall index (the order of history.csv; names in wall_names)",
          lambda d: np.arange(len(d.sim.boundary), dtype=np.int64)),
    Array("force", "N/m", "force the particles exert on the wall in the last step",
          lambda d: _vec3(d.sim.boundary.force), VECTOR_COMPONENTS),
    Array("velocity", "m/s", "prescribed velocity", lambda d: _vec3(d.sim.boundary.velocity),
          VECTOR_COMPONENTS),
)

#: Field data of every dataset of a frame.
FIELD_ARRAYS: tuple[Array, ...] = (
    Array("TimeValue", "s", "simulated time (VTK's name: ParaView reads it as the time of a lone .vtu)",
          lambda d: np.array([d.state.time])),
    Array("step", "-", "steps done", lambda d: np.array([d.state.timestep], dtype=np.int64)),
    Array("stage", "-", "current stage", lambda d: [measures.stage(d.sim)]),
    Array("dt", "s", "the last step's time step", lambda d: np.array([d.last_dt])),
    Array("punch_position", "m", "punch height above the bottom wall (NaN without a die)",
          lambda d: np.array([measures.punch_position(d.sim)])),
    Array("relative_density", "-", "particle area over die area (NaN without a die)",
          lambda d: np.array([measures.relative_density(d.sim)])),
    Array("axial_stress", "Pa", "punch force over die width (NaN without a die)",
          lambda d: np.array([measures.axial_stress(d.sim)])),
    Array("iterations", "-", "evaluations the last increment took (quasi-static; 0 for an explicit step)",
          lambda d: np.array([d.increment("iterations", 0)], dtype=np.int64)),
    Array("residual", "-", "final relative residual of the last increment in f_ref (NaN: explicit)",
          lambda d: np.array([d.increment("residual", np.nan)], dtype=np.float64)),
    Array("cuts", "-", "how often the last increment was halved before it converged",
          lambda d: np.array([d.increment("cuts", 0)], dtype=np.int64)),
)

#: Field data of one dataset only.
PARTICLE_FIELDS: tuple[Array, ...] = (
    Array("material_names", "-", "law and parameters of each material id",
          lambda d: d.materials[1]),
)
WALL_FIELDS: tuple[Array, ...] = (
    Array("wall_names", "-", "name of each wall id", lambda d: list(d.sim.boundary.names)),
)

#: The arrays of each dataset: (data arrays, their association "cell" or "point", extra field arrays).
TABLES: dict[str, tuple[tuple[Array, ...], str, tuple[Array, ...]]] = {
    "particles": (PARTICLE_ARRAYS, "cell", PARTICLE_FIELDS),
    "centres": (PARTICLE_ARRAYS, "point", PARTICLE_FIELDS),
    "spikes": (SPIKE_ARRAYS, "cell", ()),
    "walls": (WALL_ARRAYS, "cell", WALL_FIELDS),
}
#: Active attributes (ParaView colours a new display by the active scalars).
ACTIVE: dict[str, dict[str, str]] = {
    "particles": {"Scalars": "plastic_strain_mean", "Tensors": "stress"},
    "centres": {"Scalars": "plastic_strain_mean", "Vectors": "contact_force", "Tensors": "stress"},
    "spikes": {"Scalars": "plastic_strain", "Vectors": "contact_force"},
    "walls": {"Vectors": "force"},
}


def units(name: str) -> dict[str, str]:
    """``{array: unit}`` of every array of dataset ``name``, field data included."""
    arrays, _, extra = TABLES[name]
    return {a.name: a.unit for a in (*arrays, *FIELD_ARRAYS, *extra)}


def _field_data(d: FrameData, name: str) -> dict[str, np.ndarray | list[str]]:
    extra = TABLES[name][2]
    out = {a.name: a.of(d) for a in (*FIELD_ARRAYS, *extra)}
    u = units(name)
    out["array_names"] = list(u)
    out["array_units"] = list(u.values())
    return out


def _geometry(d: FrameData, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points (P, 3), connectivity, end offsets and cell types of dataset ``name``."""
    s, n, n_s = d.state, d.n, d.state.n_spikes
    b = d.sim.boundary
    if name == "walls":
        pts = _vec3(np.stack([b.p0, b.p1], axis=1).reshape(-1, 2))
        return pts, np.arange(2 * len(b), dtype=np.int64), 2 * np.arange(1, len(b) + 1, dtype=np.int64), \
            np.full(len(b), VTK_LINE, dtype=np.uint8)
    if name == "centres":
        return _vec3(s.center), np.arange(n, dtype=np.int64), np.arange(1, n + 1, dtype=np.int64), \
            np.full(n, VTK_VERTEX, dtype=np.uint8)
    pts = _vec3(np.concatenate([s.center, s.tips]))
    tips = n + np.arange(n_s, dtype=np.int64)
    if name == "spikes":
        conn = np.stack([s.owner, tips], axis=1).reshape(-1)
        return pts, conn, 2 * np.arange(1, n_s + 1, dtype=np.int64), np.full(n_s, VTK_LINE, dtype=np.uint8)
    conn = np.stack([s.owner, tips, n + s.topology.next_spike], axis=1).reshape(-1)
    return pts, conn, 3 * np.arange(1, n_s + 1, dtype=np.int64), np.full(n_s, VTK_TRIANGLE, dtype=np.uint8)


def frame_grid(d: FrameData, name: str) -> Grid:
    """Dataset ``name`` (one of :data:`SERIES`) of the frame ``d``."""
    arrays, where, _ = TABLES[name]
    points, conn, offsets, types = _geometry(d, name)
    values = {a.name: np.asarray(a.of(d)) for a in arrays}
    if name == "particles":
        owner = d.state.owner
        values = {k: v[owner] for k, v in values.items()}
    comps = {a.name: a.components for a in arrays if a.components}
    data: dict[str, Any] = {"point_data": values, "active_point": ACTIVE[name]} if where == "point" \
        else {"cell_data": values, "active_cell": ACTIVE[name]}
    return Grid(points=points, connectivity=conn, offsets=offsets, types=types,
                field_data=_field_data(d, name), component_names=comps, **data)


def frame_grids(sim: Simulation, reference: np.ndarray | None = None) -> dict[str, Grid]:
    """Every dataset of the current state of ``sim``, by series name (displacements from ``reference``)."""
    d = FrameData(sim, reference)
    return {name: frame_grid(d, name) for name in SERIES}
