"""Shared machinery of the quasi-static and friction studies (benchmarks/quasistatic_study.py,
benchmarks/friction_study.py): run a config with dotted-key overrides into a folder, time it,
read its compaction curve back, and compare curves.

A run is reused when its folder holds a finished run of the same resolved config (the
fingerprint of :mod:`hedgehog.sweeps.record`, as ``hedgehog sweep`` decides it), so a study
can be run again to redraw its figures without recomputing. Every timing records the wall
time, the CPU time of this process (the compiled step runs on one thread,
``HEDGEHOG_THREADS=1``) and the load average of the machine before and after.

Units: lengths m, forces per unit depth N/m, stresses Pa, times s.
"""

from __future__ import annotations

import json
import os
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("HEDGEHOG_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"
#: where the run folders go (outside the repository: they are large)
RUNS = Path(os.environ.get("HEDGEHOG_STUDY_RUNS", "/work/studies_runs"))


def load_document(path: Path | str) -> dict[str, Any]:
    """A TOML config file as a dict (relative paths: under examples/)."""
    p = Path(path)
    if not p.is_absolute() and not p.exists():
        p = EXAMPLES / p
    with open(p, "rb") as fh:
        return tomllib.load(fh)


def medium_die(count: int, *, seed: int = 1, spikes: int = 24, aspect: float | None = None,
               packing_fraction: float = 0.5) -> dict[str, Any]:
    """examples/die_1000.toml scaled to ``count`` particles (same particles, packing fraction, stages).

    The width keeps die_1000's aspect ratio (width 80 m for 1,000 particles, height ~78 m), or,
    with ``aspect`` (initial height over width), follows from the particle area.
    """
    doc = load_document("die_1000.toml")
    doc["particles"].update(count=int(count), seed=int(seed), spikes=int(spikes),
                            packing_fraction=float(packing_fraction))
    if aspect is None:
        width = 80.0 * (count / 1000.0) ** 0.5
    else:
        area = count * mean_particle_area(doc["particles"])
        width = (area / packing_fraction / aspect) ** 0.5
    doc["die"]["width"] = float(width)
    return doc


def mean_particle_area(particles: Mapping[str, Any]) -> float:
    """Expected area (m^2) of one particle of the random generator: ``1/2 sum l_i l_{i+1} sin(2 pi / n)``
    with lengths ``r (1 + u)``, ``u`` uniform in ``+-length_jitter``: ``pi r^2 (1 + j^2 / 3)`` to first order
    in the angle jitter (its effect is second order)."""
    r = float(particles.get("radius", 1.0))
    j = float(particles.get("length_jitter", 0.0))
    n = int(particles["spikes"])
    return 0.5 * n * np.sin(2 * np.pi / n) * r * r * (1.0 + j * j / 3.0)


def with_overrides(doc: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    from hedgehog.sweeps.overrides import apply

    return apply(doc, values)


def _loadavg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def run_case(name: str, doc: Mapping[str, Any], *, runs: Path = RUNS, reuse: bool = True,
             keep_sim: bool = False) -> dict[str, Any]:
    """Run ``doc`` into ``runs/name`` (reused when already finished with the same config).

    Returns a record: ``name``, ``dir``, ``status`` (``finished``, ``failed`` or ``stopped``),
    ``error``, ``wall_time`` and ``cpu_time`` (s), ``load_before`` and ``load_after`` (the 1, 5
    and 15 minute load averages), ``reused``, the run's ``diagnostics`` and, with ``keep_sim``, the
    final :class:`~hedgehog.simulation.Simulation` under ``sim`` (not for JSON).
    """
    from hedgehog.config import parse_config
    from hedgehog.errors import HedgehogError
    from hedgehog.runner import run
    from hedgehog.sweeps.record import fingerprint, is_done

    out = runs / name
    cfg = parse_config(doc, source=f"benchmarks study {name}")
    expected = fingerprint(cfg.to_dict())
    rec: dict[str, Any] = {"name": name, "dir": str(out)}
    timing_file = out / "study_timing.json"
    if reuse and not keep_sim and is_done(out, expected) and timing_file.exists():
        rec.update(json.loads(timing_file.read_text()))
        rec["reused"] = True
        rec["diagnostics"] = _read_json(out / "run.json").get("diagnostics")
        return rec
    out.parent.mkdir(parents=True, exist_ok=True)
    load0, t0, c0 = _loadavg(), time.perf_counter(), time.process_time()
    error, result = None, None
    try:
        result = run(cfg, out, progress=False, overwrite=True)
    except HedgehogError as exc:
        error = str(exc)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    info = _read_json(out / "run.json")
    timing = {"status": info.get("status", "failed") if error is None else "failed", "error": error,
              "wall_time": wall, "cpu_time": cpu, "load_before": load0, "load_after": _loadavg(),
              "started_utc": info.get("started"), "steps": info.get("steps")}
    timing_file.write_text(json.dumps(timing, indent=1))
    rec.update(timing)
    rec["reused"] = False
    rec["diagnostics"] = info.get("diagnostics")
    if keep_sim and result is not None:
        rec["sim"] = result.sim
    print(f"  {name}: {rec['status']} in {wall:.1f} s wall, {cpu:.1f} s CPU, load {load0} -> "
          f"{rec['load_after']}" + (f" ({error.splitlines()[0][:160]})" if error else ""), flush=True)
    return rec


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def history(run_dir: Path | str) -> dict[str, np.ndarray]:
    from hedgehog.io.history import read_history

    return read_history(Path(run_dir) / "history.csv")


def loading_curve(run_dir: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """The loading branch ``(D, sigma_a)`` of a run (relative density, axial stress in Pa)."""
    from hedgehog.analysis import read_curve

    d, s, _ = read_curve(run_dir).loading_branch()
    return d, s


def curve_distance(test: tuple[np.ndarray, np.ndarray], ref: tuple[np.ndarray, np.ndarray],
                   lo: float | None = None, hi: float | None = None, n: int = 400) -> dict[str, float]:
    """Distance of the compaction curve ``test`` from ``ref`` (each ``(D, sigma_a)``), relative to ``ref``.

    On ``n`` densities spanning the common range ``[lo, hi]`` (default: from where ``ref`` first
    exceeds 1 % of its final stress to the end of the shorter curve): ``max`` and ``rms`` of
    ``|sigma_test - sigma_ref|`` over the reference's largest stress in the range (a scale that
    stays finite below jamming, where the stress is ~0).
    """
    d_t, s_t = test
    d_r, s_r = ref
    if len(d_t) < 2 or len(d_r) < 2:
        return {"max": float("nan"), "rms": float("nan"), "lo": float("nan"), "hi": float("nan")}
    if lo is None:
        loaded = np.flatnonzero(s_r > 0.01 * s_r[-1])
        lo = float(d_r[loaded[0]]) if len(loaded) else float(d_r[0])
    lo = max(lo, float(d_t[0]), float(d_r[0]))
    hi = min(hi if hi is not None else np.inf, float(d_t[-1]), float(d_r[-1]))
    if not hi > lo:
        return {"max": float("nan"), "rms": float("nan"), "lo": lo, "hi": hi}
    grid = np.linspace(lo, hi, n)
    a, b = np.interp(grid, d_t, s_t), np.interp(grid, d_r, s_r)
    scale = float(np.max(np.abs(b)))
    diff = np.abs(a - b) / scale
    return {"max": float(np.max(diff)), "rms": float(np.sqrt(np.mean(diff ** 2))), "lo": lo, "hi": hi}


def stress_at(run_dir: Path | str, densities: Sequence[float]) -> list[float]:
    """Axial stress (Pa) on the loading branch at ``densities`` (NaN outside the curve)."""
    from hedgehog.analysis import read_curve, stress_at_density

    return [float(x) for x in stress_at_density(read_curve(run_dir), densities)]


def restore_state(checkpoint: Path | str, sim: Any) -> Any:
    """Load the state of ``checkpoint`` into ``sim``, built from another config (the same particles and
    walls; another integrator, friction or stage): the stored state is wanted, not its solver."""
    import hedgehog.io.checkpoint as ckm

    ck = ckm.load(checkpoint)
    own = ckm._integrator_params
    ckm._integrator_params = lambda s: ck.meta["integrator"]["params"]
    try:
        ckm.restore_into(ck, sim)
    finally:
        ckm._integrator_params = own
    return sim


def write_json(name: str, data: Any) -> Path:
    """``benchmarks/results/<name>.json`` (atomically), without the records' simulations."""
    from hedgehog.io.atomic import atomic_write_bytes

    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    atomic_write_bytes(path, json.dumps(_plain(data), indent=1, allow_nan=True).encode())
    return path


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items() if k != "sim"}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def stamp() -> str:
    """``YYYY-MM-DD HH:MM UTC, load average a b c``: the header of a timing table."""
    la = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"{time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC, load average {la}"
