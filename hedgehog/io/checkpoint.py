"""Checkpoints: the complete mutable state of a run in one file, for an exact restart.

What is stored (``docs/reliability.md``): every :class:`~hedgehog.state.State` array and
scalar (time, step, plastic work, elastic energy), each law group's state, the boundary
(positions, velocities, forces, the background override a stage may set),
``sim.initial_area``, ``sim.metadata``, the integrator's parameters (for the record), the constraint's
:meth:`~hedgehog.constraints.Constraint.get_state`, the stage controller's and the
diagnostics monitor's state, every writer's parameters and the validated config document. No
random numbers are drawn after the placement (which the config's seed reproduces), so
there is no generator state to keep.

The static parts (laws, integrator, broad phase, constraint objects) are rebuilt from the
stored config (:func:`restore`); the rebuilt topology is compared with the stored one,
then the state is loaded and the broad phase :meth:`~hedgehog.broadphase.BroadPhase.reset`.

Format: an uncompressed ``.npz`` (readable with :func:`numpy.load`) holding the arrays, a
JSON document ``meta`` (as uint8 bytes) and a JSON ``header`` with ``format_version``, the
hedgehog version, the step, the time and the SHA-256 of every other entry (name, dtype,
shape and bytes, in name order). Written atomically (:mod:`hedgehog.io.atomic`); the
previous checkpoint is kept as ``checkpoint.prev.npz``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from hedgehog.errors import CheckpointError

if TYPE_CHECKING:
    from hedgehog.config import Config
    from hedgehog.diagnostics import Monitor
    from hedgehog.simulation import Simulation
    from hedgehog.stages import StageController

FORMAT_VERSION = 3
CHECKPOINT = "checkpoint.npz"
PREVIOUS = "checkpoint.prev.npz"
MAGIC = "hedgehog-checkpoint"

#: State fields fixed at build time: compared with the rebuilt simulation, not overwritten.
STATIC_FIELDS = ("first", "owner", "angle", "ref_length", "cross_section", "next_spike", "sector_key")
#: State scalars.
SCALARS = ("time", "timestep", "plastic_work", "elastic_energy", "friction_work", "increment_level",
           "increment_streak")


def _array_fields() -> list[str]:
    """The per-particle and per-spike arrays of :class:`~hedgehog.state.State`."""
    from hedgehog.state import State

    return [f.name for f in attrs.fields(State) if f.name not in (*SCALARS, "topology", "law_state")]


def _digest(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _scalar_or_array(prefix: str, d: Mapping[str, Any], arrays: dict[str, np.ndarray]) -> list[str]:
    """Store ``d`` under ``prefix.<key>`` as arrays (scalars as 0-d arrays); returns the keys."""
    keys = []
    for k, v in d.items():
        if isinstance(v, str):
            arrays[f"{prefix}.{k}"] = np.frombuffer(v.encode(), dtype=np.uint8).copy()
            keys.append(f"s:{k}")
        else:
            arrays[f"{prefix}.{k}"] = np.array(v, copy=True)
            keys.append(f"a:{k}")
    return keys


def _unpack(prefix: str, keys: list[str], arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for tagged in keys:
        tag, k = tagged.split(":", 1)
        a = arrays[f"{prefix}.{k}"]
        if tag == "s":
            out[k] = a.tobytes().decode()
        elif a.ndim == 0:
            out[k] = a.item()
        else:
            out[k] = a.copy()
    return out


def _monitor_state(monitor: Monitor | None) -> dict[str, Any]:
    if monitor is None:
        return {}
    return {f.name: (np.asarray(getattr(monitor, f.name), dtype=float) if isinstance(getattr(monitor, f.name),
                                                                                     list)
                     else getattr(monitor, f.name)) for f in attrs.fields(type(monitor))}


def _set_monitor_state(monitor: Monitor, state: Mapping[str, Any]) -> None:
    for f in attrs.fields(type(monitor)):
        if f.name not in state:
            continue
        v = state[f.name]
        cur = getattr(monitor, f.name)
        if isinstance(cur, list):
            v = [float(x) for x in np.asarray(v)]
        elif isinstance(cur, np.ndarray):
            v = np.asarray(v, dtype=cur.dtype)
        elif isinstance(cur, bool):
            v = bool(v)
        elif isinstance(cur, int):
            v = int(v)
        elif isinstance(cur, float):
            v = float(v)
        object.__setattr__(monitor, f.name, v)


def _integrator_params(sim: Simulation) -> dict[str, Any]:
    integ = sim.integrator
    if not attrs.has(type(integ)):
        return {}
    out = {}
    for f in attrs.fields(type(integ)):  # type: ignore[arg-type]
        v = getattr(integ, f.name)
        if f.init and isinstance(v, bool | int | float | str):
            out[f.alias] = v
    return out


def _same_params(stored: dict[str, Any], sim: Simulation) -> bool:
    """The stored integrator parameters are the rebuilt ones; a parameter the checkpoint predates
    (absent from ``stored``) must be at its default, which the resumed run then uses."""
    rebuilt = _integrator_params(sim)
    if any(rebuilt.get(k) != v for k, v in stored.items()):
        return False
    if not rebuilt:
        return True
    fields = attrs.fields(type(sim.integrator))  # type: ignore[arg-type]
    defaults = {f.alias: f.default for f in fields}
    return all(rebuilt[k] == defaults.get(k) for k in rebuilt.keys() - stored.keys())


def capture(sim: Simulation, controller: StageController | None = None, monitor: Monitor | None = None,
            *, config: Config | None = None, writers: Mapping[str, Any] | None = None,
            extra: Mapping[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Copies of the mutable state of ``sim`` (and the controller and monitor): ``(arrays, meta)``.

    ``meta`` is JSON-able; ``arrays`` are fresh copies, so a capture is a snapshot that the
    following steps do not change.
    """
    from hedgehog.io.runinfo import to_jsonable

    s = sim.state
    arrays: dict[str, np.ndarray] = {}
    for name in (*STATIC_FIELDS, *_array_fields()):
        arrays[f"state.{name}"] = np.array(getattr(s, name), copy=True)
    for name in SCALARS:
        arrays[f"state.{name}"] = np.array(getattr(s, name))
    w = sim.boundary
    for name in ("p0", "p1", "velocity", "force"):
        arrays[f"walls.{name}"] = np.array(getattr(w, name), dtype=float, copy=True)
    arrays["sim.initial_area"] = np.array(sim.initial_area, copy=True)
    groups = []
    for i, (g, law_extra) in enumerate(zip(sim.groups, s.law_state, strict=True)):
        arrays[f"group{i}.index"] = np.array(g.index, copy=True)
        for k, v in law_extra.items():
            arrays[f"group{i}.extra.{k}"] = np.array(v, copy=True)
        groups.append({"law": type(g.law).__name__, "extra": sorted(law_extra)})
    meta: dict[str, Any] = {
        "groups": groups, "wall_names": list(w.names), "background": w.background,
        "metadata": to_jsonable(dict(sim.metadata)),
        "integrator": {"class": type(sim.integrator).__name__, "params": _integrator_params(sim)},
        "constraint": {"class": type(sim.constraint).__name__,
                       "keys": _scalar_or_array("constraint", sim.constraint.get_state(), arrays)},
        "broad_phase": type(sim.broad_phase).__name__, "narrow_phase": sim.narrow_phase,
        "rng": None,
    }
    if controller is not None:
        meta["controller"] = _scalar_or_array("controller", controller.get_state(), arrays)
    if monitor is not None:
        meta["monitor"] = _scalar_or_array("monitor", _monitor_state(monitor), arrays)
    if config is not None:
        meta["config_document"] = config.document
        meta["config_source"] = config.source
        meta["config"] = to_jsonable(config.to_dict())
    if writers is not None:
        meta["writers"] = to_jsonable(dict(writers))
    if extra is not None:
        meta.update(to_jsonable(dict(extra)))
    return arrays, meta


def _encode(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> bytes:
    import hedgehog

    payload = dict(arrays)
    payload["meta"] = np.frombuffer(json.dumps(meta, allow_nan=False).encode(), dtype=np.uint8).copy()
    header = {"magic": MAGIC, "format_version": FORMAT_VERSION, "hedgehog_version": hedgehog.__version__,
              "step": int(arrays["state.timestep"]), "time": float(arrays["state.time"]),
              "sha256": _digest(payload)}
    payload["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8).copy()
    buf = io.BytesIO()
    np.savez(buf, **payload)  # type: ignore[arg-type]
    return buf.getvalue()


def write(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], *,
          keep_previous: bool = True, fsync: bool = True) -> Path:
    """Write a checkpoint atomically; an existing one becomes ``checkpoint.prev.npz``.

    The new file is written in full (temporary file, flush, fsync) first; then the old one is
    hard-linked to the previous name (an atomic replace) and the new one renamed over the
    target, so ``path`` always exists and a kill at any moment leaves complete checkpoints only.
    """
    from hedgehog.io.atomic import _fsync_dir, _temp_name, atomic_path

    target = Path(path)
    data = _encode(arrays, meta)
    with atomic_path(target, fsync=False) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        if keep_previous and target.exists():
            prev = previous_path(target)
            link = _temp_name(prev)
            link.unlink()
            try:
                os.link(target, link)
            except OSError:  # no hard links here: a plain rename (the target is briefly absent)
                os.replace(target, prev)
            else:
                os.replace(link, prev)
    if fsync:
        _fsync_dir(target.parent)
    return target


def save(path: str | os.PathLike[str], sim: Simulation, controller: StageController | None = None,
         monitor: Monitor | None = None, *, config: Config | None = None,
         writers: Mapping[str, Any] | None = None, keep_previous: bool = True, fsync: bool = True) -> Path:
    """Capture ``sim`` (and the controller, monitor, config) and :func:`write` it to ``path``."""
    arrays, meta = capture(sim, controller, monitor, config=config, writers=writers)
    return write(path, arrays, meta, keep_previous=keep_previous, fsync=fsync)


def previous_path(path: str | os.PathLike[str]) -> Path:
    """``checkpoint.prev.npz`` beside ``checkpoint.npz`` (``<stem>.prev<suffix>`` in general)."""
    p = Path(path)
    return p.with_name(f"{p.stem}.prev{p.suffix}")


@attrs.define
class Checkpoint:
    """A checkpoint read and verified by :func:`load`."""

    path: Path
    header: dict[str, Any]
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def step(self) -> int:
        return int(self.header["step"])

    def config(self) -> Config:
        """The validated config the run was started with."""
        from hedgehog.config import parse_config

        doc = self.meta.get("config_document")
        if not doc:
            raise CheckpointError(str(self.path), "holds no config (written without one): it cannot be "
                                                  "resumed from the command line; use restore_into()")
        return parse_config(json.loads(doc), source=self.meta.get("config_source"))


def _refuse(path: Path, why: str) -> CheckpointError:
    """The refusal of a damaged checkpoint; the suggestion offers ``checkpoint.prev.npz`` when it "
      "is intact."""
    prev = previous_path(path)
    hint, note = "", ""
    if path.name != prev.name and prev.exists():
        try:
            ok = load(prev, _check_previous=False)
            hint = (f"the previous checkpoint {prev} (step {ok.step}) is intact: resume from it with "
                    f"`hedgehog resume {path.parent} --previous`")
        except CheckpointError:
            note = f"; the previous checkpoint {prev} is unusable too"
    return CheckpointError(str(path), f"{why}; refusing to resume from it{note}", suggestion=hint)


def _read_arrays(p: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` ``p``, each member's CRC-32 verified before its header is parsed.

    A damaged zip directory or ``.npy`` header raises (anything: BadZipFile, ValueError,
    NotImplementedError, tokenize errors); a member that claims more bytes than the file has,
    or an array larger than its member, is refused before anything is allocated.
    """
    size = p.stat().st_size
    arrays: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(p) as z:
        for info in z.infolist():
            if info.file_size > size or info.compress_size > size:
                raise ValueError(f"member {info.filename!r} claims {info.file_size} bytes in a file "
                                 f"of {size}")
            data = z.read(info)  # verifies the CRC-32
            buf = io.BytesIO(data)
            version = np.lib.format.read_magic(buf)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read_header(buf, max_header_size=10_000)
            if dtype.hasobject:
                raise ValueError(f"member {info.filename!r} holds Python objects")
            count = int(np.prod(shape, dtype=object))
            if count * dtype.itemsize > len(data):
                raise ValueError(f"member {info.filename!r}: shape {shape} does not fit its "
                                 f"{len(data)} bytes")
            buf.seek(0)
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            arrays[name] = np.lib.format.read_array(buf, allow_pickle=False)
    return arrays


def load(path: str | os.PathLike[str], *, _check_previous: bool = True) -> Checkpoint:
    """Read and verify a checkpoint: format, version and checksum; :class:`CheckpointError` otherwise.

    The error names the file and, when ``checkpoint.prev.npz`` beside it is intact, offers it.
    """
    p = Path(path)

    def refuse(why: str) -> CheckpointError:
        return _refuse(p, why) if _check_previous else CheckpointError(str(p), why)

    if not p.is_file():
        err = refuse("no such checkpoint file")
        if not err.suggestion and p.name == CHECKPOINT:
            err.suggestion = ("a run stopped before its first checkpoint has nothing to resume: "
                              "start it again "
                              f"with `hedgehog run CONFIG --out {p.parent} --overwrite`")
        raise err
    try:
        arrays = _read_arrays(p)
    except OSError as exc:
        raise refuse(f"cannot be read: {exc.strerror or exc}") from None
    except Exception as exc:
        why = f"{type(exc).__name__}: {str(exc)[:120]}"
        raise refuse(f"truncated or corrupted (cannot be read: {why})") from None
    try:
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (KeyError, ValueError, UnicodeDecodeError):
        raise refuse("not a hedgehog checkpoint (no header)") from None
    if header.get("magic") != MAGIC:
        raise refuse("not a hedgehog checkpoint (wrong magic)")
    if header.get("format_version") != FORMAT_VERSION:
        raise refuse(f"checkpoint format {header.get('format_version')!r}; this hedgehog reads "
                     f"format {FORMAT_VERSION}")
    if _digest(arrays) != header.get("sha256"):
        raise refuse("corrupted: the SHA-256 checksum of its content does not match its header")
    try:
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (KeyError, ValueError, UnicodeDecodeError):
        raise refuse("corrupted: its metadata cannot be read") from None
    return Checkpoint(path=p, header=header, meta=meta, arrays=arrays)


def restore_into(ck: Checkpoint, sim: Simulation, controller: StageController | None = None,
                 monitor: Monitor | None = None) -> None:
    """Load the checkpoint's state into ``sim`` (built from the same config), controller and monitor.

    The rebuilt topology (spike layout, walls, law groups) must match the stored one, else
    :class:`CheckpointError`. The broad phase is reset (a cached neighbour list is rebuilt).
    """
    a = ck.arrays
    m = ck.meta
    s = sim.state
    where = str(ck.path)
    for name in STATIC_FIELDS:
        stored = a.get(f"state.{name}")
        if stored is None or not np.array_equal(stored, getattr(s, name)):
            raise CheckpointError(where, f"state.{name} differs from the simulation rebuilt from its config "
                                         "(another hedgehog version or config?); cannot restore")
    if list(m["wall_names"]) != list(sim.walls.names):
        raise CheckpointError(where, f"walls {m['wall_names']} differ from the rebuilt {sim.walls.names}")
    if len(m["groups"]) != len(sim.groups):
        raise CheckpointError(where, f"{len(m['groups'])} law groups stored, {len(sim.groups)} rebuilt")
    for i, (g, extra, gm) in enumerate(zip(sim.groups, s.law_state, m["groups"], strict=True)):
        if gm["law"] != type(g.law).__name__ or sorted(extra) != gm["extra"] \
                or not np.array_equal(a[f"group{i}.index"], g.index):
            raise CheckpointError(where, f"law group {i} ({gm['law']}) differs from the rebuilt one")
    if m["constraint"]["class"] != type(sim.constraint).__name__:
        raise CheckpointError(where, f"constraint {m['constraint']['class']} stored, "
                                     f"{type(sim.constraint).__name__} rebuilt")
    for name in _array_fields():
        setattr(s, name, a[f"state.{name}"].copy())
    s.time = float(a["state.time"])
    s.timestep = int(a["state.timestep"])
    s.plastic_work = float(a["state.plastic_work"])
    s.elastic_energy = float(a["state.elastic_energy"])
    s.friction_work = float(a["state.friction_work"])
    # checkpoints written before the adaptive increment have no level: they start at dt
    s.increment_level = int(a.get("state.increment_level", 0))
    s.increment_streak = int(a.get("state.increment_streak", 0))
    s.law_state = tuple({k: a[f"group{i}.extra.{k}"].copy() for k in extra}
                        for i, extra in enumerate(s.law_state))
    w = sim.boundary
    for name in ("p0", "p1", "velocity", "force"):
        setattr(w, name, a[f"walls.{name}"].copy())
    w.override_background(m.get("background"))
    sim.initial_area = a["sim.initial_area"].copy()
    sim.metadata.clear()
    sim.metadata.update(m["metadata"])
    if not _same_params(m["integrator"]["params"], sim):
        raise CheckpointError(where, f"integrator parameters {m['integrator']['params']} stored, "
                                     f"{_integrator_params(sim)} rebuilt")
    sim.constraint.set_state(_unpack("constraint", m["constraint"]["keys"], a))
    if controller is not None and "controller" in m:
        controller.set_state(_unpack("controller", m["controller"], a))
    if monitor is not None and "monitor" in m:
        _set_monitor_state(monitor, _unpack("monitor", m["monitor"], a))
    sim.last = None
    sim.last_increment = None
    sim.broad_phase.reset()


def restore_snapshot(snapshot: tuple[dict[str, np.ndarray], dict[str, Any]], sim: Simulation,
                     controller: StageController | None = None, monitor: Monitor | None = None) -> None:
    """Load an in-memory :func:`capture` back into the simulation it was taken from."""
    arrays, meta = snapshot
    restore_into(Checkpoint(path=Path("<memory snapshot>"), header={"step": int(arrays["state.timestep"])},
                            meta=json.loads(json.dumps(meta)), arrays=arrays), sim, controller, monitor)


def restore(ck: Checkpoint, *, force: bool = False) -> tuple[Config, Simulation, StageController, Monitor]:
    """Rebuild the run of a checkpoint from its config and load its state (``force``: build it even if
    the memory estimate exceeds the memory available)."""
    from hedgehog.diagnostics import Monitor
    from hedgehog.runner import build_simulation
    from hedgehog.stages import StageController

    cfg = ck.config()
    sim = build_simulation(cfg, force=force)
    controller = StageController(cfg.die.stages)
    monitor = Monitor()
    restore_into(ck, sim, controller, monitor)
    return cfg, sim, controller, monitor


def find(out_dir: str | os.PathLike[str], *, previous: bool = False) -> Path:
    """The checkpoint of a run folder (``checkpoint.prev.npz`` with ``previous``)."""
    d = Path(out_dir)
    return d / (PREVIOUS if previous else CHECKPOINT)


__all__ = ["CHECKPOINT", "FORMAT_VERSION", "PREVIOUS", "Checkpoint", "capture", "find", "load",
           "previous_path", "restore", "restore_into", "restore_snapshot", "save", "write"]
