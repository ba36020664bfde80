"""Time the hedgehog step on dense dies: throughput, tests, memory and where the time goes.

    python benchmarks/bench_step.py            # full table: N in {15, 1e3, 1e4, 1e5} x spikes {16, 32}
    python benchmarks/bench_step.py --quick    # N in {15, 1e3, 1e4}, fewer steps

Dense states come from ``benchmarks/dense.py`` (built once, cached in ``benchmarks/.cache/``).
Every configuration runs in its own subprocess pinned to one thread (``NUMBA_NUM_THREADS``,
``OMP_NUM_THREADS`` etc. = 1), so its peak resident memory (``ru_maxrss``) is its own. Each
subprocess (1) builds the simulation (CellList broad phase, NSquared for N = 15; the punch
compacts the die by 0.5 % over the whole measurement, background ``"die"``), (2) warms up,
(3) times ``Simulation.step`` for the throughput, then (4) times the same number of steps
phase by phase by calling the step's pieces in order (:func:`timed_step`) and (5) times one
VTK frame (``hedgehog.io.vtk.write_frame``), charged as a frame every 100 steps. Also timed:
the 15-particle proof of concept (16,277 steps, background ``"none"``, no output) in a fresh
process, and the first step with an empty numba cache (compilation). The table is printed
and written to ``benchmarks/results/step.md`` and ``step.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import machine  # noqa: E402

ONE_THREAD = {k: "1" for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")}
PHASES = ("geometry", "broad", "narrow", "laws", "constraint", "forces", "integration", "output")
POC_STEPS = 16_277
TIMED_STRAIN = 0.005  #: die height strain applied by the punch during one configuration's measurement


def timed_step(sim: Simulation, clock: dict[str, float]) -> None:
    """One explicit step through the same operations as ``Simulation.step``, each phase timed into ``clock``.

    Geometry, broad and narrow phase are called one by one (the fused small-N detection is not
    split), so the phase shares are those of the general path; the compiled calls are those of
    :meth:`CompiledDetection.detect <hedgehog.geometry.detection.CompiledDetection.detect>` (the
    default wall test inside the geometry's pass, the broad phase's lists), with the detection's
    own constants and output pool.
    """
    from hedgehog.constraints import ConstraintInput
    from hedgehog.geometry.crossing import compiled_crossings
    from hedgehog.geometry.narrowphase import binding_crossings
    from hedgehog.step import Evaluation, Increment

    t = time.perf_counter
    s, topo, det, b = sim.state, sim.topology, sim.detection, sim.boundary
    cfg = sim.configuration
    t0 = t()
    lists = walls_of = None
    if sim.compiled:
        from hedgehog.geometry import shape

        g, walls = shape.geometry_and_walls(
            cfg.center, cfg.rotation, topo.first, topo.owner, topo.angle, topo.sector_key, topo.next_spike,
            topo.ref_length, s.plastic_strain, cfg.length, topo.angle_trig, det.pool,
            *((cfg.wall_p0, cfg.wall_p1) if det.walls_in_geometry else (None, None)))
    else:
        g, walls = det.geometry(topo, cfg, s.plastic_strain), None
    t1 = t()
    if sim.compiled:
        if det._lists is not None:
            pairs, *rest = det._lists(g.center, g.radius)
            lists = tuple(rest)
        else:
            pairs = det._pairs(g.center, g.radius)
        if walls is not None:
            wall_pairs, *wl = walls
            walls_of = tuple(wl)
        else:
            wall_pairs = det._wall_pairs(g.center, g.radius, cfg.wall_p0, cfg.wall_p1)
    else:
        pairs = sim.broad_phase.particle_pairs(g.center, g.radius)
        wall_pairs = sim.broad_phase.wall_pairs(g.center, g.radius, cfg.wall_p0, cfg.wall_p1)
    t2 = t()
    if sim.compiled:
        pa, most = det.constants(topo)
        cr = compiled_crossings(g, pairs, wall_pairs, cfg.wall_p0, cfg.wall_p1, sector=det.sector,
                                pseudo_angles=pa, max_spikes=most, pool=det.pool, lists=lists,
                                walls_of=walls_of)
    else:
        cr = binding_crossings(g, pairs, wall_pairs, cfg.wall_p0, cfg.wall_p1, sector=det.sector)
    t3 = t()
    spikes = sim.laws.evaluate(cr.distance, s.plastic_strain, s.law_state, s.force, s.strain, sim.dt)
    t4 = t()
    adj = sim.constraint.adjust(ConstraintInput(topology=topo, geometry=g, crossings=cr, spikes=spikes))
    t5 = t()
    f = spikes.force if adj.spike_force is None else spikes.force + adj.spike_force
    forces = sim.assembly.assemble(topo, g.center, g.direction, f, cr, len(b),
                                   sim._no_force if adj.force is None else adj.force,
                                   sim._no_moment if adj.moment is None else adj.moment, sim.external_force)
    t6 = t()
    ev = Evaluation(configuration=cfg, geometry=g, pairs=pairs, wall_pairs=wall_pairs, crossings=cr,
                    spikes=spikes, adjustment=adj, force=f,
                    length=spikes.length if adj.length is None else adj.length,
                    plastic_strain=spikes.plastic_strain if adj.plastic_strain is None
                    else adj.plastic_strain,
                    forces=forces)
    center, rotation = sim.integrator.advance(cfg.center, cfg.rotation, forces.force, forces.moment, b)
    p0, p1 = b.moved(cfg.wall_p0, cfg.wall_p1, sim.dt)
    sim.commit(Increment(evaluation=ev, center=center, rotation=rotation, wall_p0=p0, wall_p1=p1, dt=sim.dt))
    t7 = t()
    for name, dt in zip(PHASES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6),
                        strict=False):
        clock[name] = clock.get(name, 0.0) + dt


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_case(n: int, spikes: int, steps: int, packing: float, narrow_phase: str) -> dict:
    """Measure one configuration in this process (called in a subprocess by :func:`main`)."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    import dense

    from hedgehog.io.vtk import write_frame

    st = dense.dense_state(n, spikes, packing=packing)
    warm = max(2, min(20, steps // 5))
    # The punch compacts the die by TIMED_STRAIN over the whole measurement, whatever its length,
    # so that every N is timed at the same density.
    v = TIMED_STRAIN * float(st.die[1]) / ((warm + 2 * steps) * dense.DT)
    sim = dense.simulation(dense.particles(st, spikes), (float(st.die[0]), float(st.die[1])),
                           punch_velocity=v, narrow_phase=narrow_phase)
    sim.run(warm)
    tests = []
    crossing = []
    active = []
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        d = sim.step()
        tests.append(d.crossings.n_tests)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    crossing.append(float(np.isfinite(sim.last.crossings.distance).mean()))
    active.append(float(sim.last.active.mean()))
    loaded = np.bincount(sim.state.owner, weights=sim.state.force > 0, minlength=n) > 0
    clock: dict[str, float] = {}
    t1 = time.perf_counter()
    for _ in range(steps):
        timed_step(sim, clock)
    phased = time.perf_counter() - t1
    with tempfile.TemporaryDirectory() as tmp:
        write_frame(Path(tmp) / "warm.vtu", sim)
        tf = time.perf_counter()
        write_frame(Path(tmp) / "frame.vtu", sim)
        frame = time.perf_counter() - tf
    per_step = wall / steps
    clock["output"] = frame / 100.0 * steps
    total = sum(clock.values())
    return {
        "N": n, "spikes": spikes, "steps": steps, "narrow_phase": narrow_phase,
        "packing": round(float(st.packing), 3),
        "steps_per_s": 1.0 / per_step, "particle_steps_per_s": n / per_step,
        "cpu_particle_steps_per_s": n * steps / cpu,
        "us_per_particle_step": 1e6 * per_step / n,
        "tests_per_step": float(np.mean(tests)), "tests_per_spike": float(np.mean(tests)) / (n * spikes),
        "crossing_frac": crossing[0], "active_frac": active[0],
        "particles_loaded": float(loaded.mean()),
        "peak_rss_mib": _peak_rss_mib(), "phased_vs_step": phased / wall,
        "frame_s": frame,
        **{f"share_{k}": clock.get(k, 0.0) / total for k in PHASES},
    }


def run_poc(narrow_phase: str) -> dict:
    """The 15-particle proof of concept: build and run 16,277 steps, no output (in this process)."""
    import numpy as np

    import hedgehog as hh

    t0 = time.perf_counter()
    rng = np.random.default_rng(2011)
    law = hh.Prandtl(E=1.0, yield_stress=0.02)
    b = (hh.SimulationBuilder().spike_law(law).narrow_phase(narrow_phase)
         .add_die(hh.Die(8.7, 10.5, punch_velocity=5.0 / (POC_STEPS * 0.08), overhang=0.5))
         .integrator("overdamped_euler", dt=0.08, translational_resistance=1.0,
                     rotational_resistance=1.0, background="none"))
    k = 0
    for r in range(4):
        for c in range(4):
            if k == 15:
                break
            center = (1.2 + 2.1 * c + rng.uniform(-0.1, 0.1), 1.2 + 2.6 * r + rng.uniform(-0.1, 0.1))
            b.add_particle(hh.Particle.random_star(16, 0.9, center, law, seed=rng))
            k += 1
    sim = b.build()
    t1, c1 = time.perf_counter(), time.process_time()
    sim.run(1)
    tf = time.perf_counter()
    sim.run(POC_STEPS - 1)
    t2, c2 = time.perf_counter(), time.process_time()
    bottom = sim.wall_force[sim.walls.index("bottom")]
    return {"build_s": t1 - t0, "run_s": t2 - t1, "run_cpu_s": c2 - c1, "total_s": t2 - t0,
            "us_per_step": 1e6 * (t2 - t1) / POC_STEPS, "first_step_s": tf - t1,
            "us_per_later_step": 1e6 * (t2 - tf) / (POC_STEPS - 1),
            "area_ratio": float(sim.area.sum() / sim.initial_area.sum()),
            "bottom_force_y": float(bottom[1]), "plastic_work": float(sim.state.plastic_work)}


def run_first_step() -> dict:
    """Seconds for ``import hedgehog`` and for building and stepping a small die once (compiles or loads)."""
    t0 = time.perf_counter()
    import hedgehog as hh

    t1 = time.perf_counter()
    law = hh.Prandtl(E=1.0, yield_stress=0.02)
    sim = (hh.SimulationBuilder().spike_law(law).add_die(hh.Die(6.0, 4.0, punch_velocity=0.01))
           .integrator("overdamped_euler", dt=0.08, translational_resistance=1.0, rotational_resistance=1.0)
           .add_particle(hh.Particle.regular(16, 1.0, (1.5, 1.5), law))
           .add_particle(hh.Particle.regular(16, 1.0, (3.6, 1.5), law)).build())
    sim.step()
    t2 = time.perf_counter()
    return {"import_s": t1 - t0, "first_step_s": t2 - t1}


def compile_cost() -> dict:
    """First-run cost of the compiled kernels: a fresh numba cache, then the warm cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold = _subprocess(["--first-step"], env)
        warm = _subprocess(["--first-step"], env)
    return {"cold_first_step_s": cold["first_step_s"], "warm_first_step_s": warm["first_step_s"],
            "import_s": warm["import_s"]}


def _subprocess(args: list[str], extra_env: dict[str, str] | None = None) -> dict:
    env = {**os.environ, **ONE_THREAD, **(extra_env or {})}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, __file__, *args], env=env, capture_output=True, text=True,
                         check=False)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark case {args} failed:\n{out.stderr}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = time.perf_counter() - t0
    return res


def _markdown(rows: list[dict], poc: list[dict], meta: dict) -> str:
    head = ("| N | spikes | steps/s | particle-steps/s | us/particle-step | tests/step | tests/spike "
            "| crossing % | loaded particles % | peak RSS MiB | "
            + " | ".join(f"{p} %" for p in PHASES) + " |")
    sep = "|" + "---|" * (11 + len(PHASES))
    lines = [f"Commit `{meta['commit']}`, {meta['cpu']}, {meta['date']}, one thread, "
             f"narrow phase `{meta['narrow_phase']}`, relative density {meta['packing']}, "
             f"load average at start {meta['load']}.", "", head, sep]
    for r in rows:
        lines.append(
            f"| {r['N']:,} | {r['spikes']} | {r['steps_per_s']:.4g} | {r['particle_steps_per_s']:.3g} | "
            f"{r['us_per_particle_step']:.3g} | {r['tests_per_step']:.4g} | {r['tests_per_spike']:.3g} | "
            f"{100 * r['crossing_frac']:.0f} | {100 * r['particles_loaded']:.0f} | {r['peak_rss_mib']:.0f} | "
            + " | ".join(f"{100 * r['share_' + p]:.1f}" for p in PHASES) + " |")
    by = {(r["N"], r["spikes"]): r for r in rows}
    ratios = []
    for sp in (16, 32):
        if (100_000, sp) in by and (1000, sp) in by:
            q = by[(100_000, sp)]["us_per_particle_step"] / by[(1000, sp)]["us_per_particle_step"]
            ratios.append(f"time per particle-step, N = 1e5 over N = 1e3, {sp} spikes: {q:.2f}")
        if (10_000, sp) in by and (1000, sp) in by:
            q = by[(10_000, sp)]["us_per_particle_step"] / by[(1000, sp)]["us_per_particle_step"]
            ratios.append(f"time per particle-step, N = 1e4 over N = 1e3, {sp} spikes: {q:.2f}")
    if (10_000, 16) in by and (10_000, 32) in by:
        q = by[(10_000, 16)]["particle_steps_per_s"] / by[(10_000, 32)]["particle_steps_per_s"]
        ratios.append(f"throughput at N = 1e4, 16 spikes over 32 spikes: {q:.2f}")
    ratios.append(f"first step in a fresh process: {meta['cold_first_step_s']:.1f} s with an empty numba "
                  f"cache (compilation), {meta['warm_first_step_s']:.2f} s with the cache filled; "
                  f"`import hedgehog` {meta['import_s']:.2f} s")
    lines += [""] + [f"- {x}" for x in ratios]
    for p in poc:
        lines.append(f"- proof of concept (15 particles, 16 spikes, {POC_STEPS:,} steps, `{p['mode']}`): "
                     f"run {p['run_s']:.2f} s ({p['us_per_step']:.0f} us/step; first step "
                     f"{p['first_step_s']:.2f} s (numba start), then {p['us_per_later_step']:.0f} us/step), "
                     f"build {p['build_s']:.2f} s, "
                     f"whole process incl. imports {p['process_s']:.2f} s")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N up to 1e4 and fewer steps")
    ap.add_argument("--packing", type=float, default=0.85, help="relative density of the dense states")
    ap.add_argument("--narrow-phase", default="numba", choices=("numba", "numpy"))
    ap.add_argument("--sizes", type=str, default=None, help="comma-separated N (overrides the default)")
    ap.add_argument("--spikes", type=str, default="16,32")
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--case", nargs=2, type=int, metavar=("N", "SPIKES"), help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--poc", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--first-step", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case:
        print(json.dumps(run_case(a.case[0], a.case[1], a.steps, a.packing, a.narrow_phase)))
        return
    if a.poc:
        print(json.dumps(run_poc(a.narrow_phase)))
        return
    if a.first_step:
        print(json.dumps(run_first_step()))
        return
    sizes = ([int(float(x)) for x in a.sizes.split(",")] if a.sizes
             else [15, 1000, 10_000] + ([] if a.quick else [100_000]))
    spikes = [int(x) for x in a.spikes.split(",")]
    budget = 2e5 if a.quick else 1e6  # particle-steps per timed pass
    rows = []
    poc = []
    meta = {"commit": machine.commit(), "cpu": machine.cpu_model(), "narrow_phase": a.narrow_phase,
            "packing": a.packing, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load": machine.load()}
    print(f"# {meta}", file=sys.stderr)
    meta.update(compile_cost())
    print(f"compile cost: {meta}", file=sys.stderr)
    p = _subprocess(["--poc", "--narrow-phase", a.narrow_phase])
    p["mode"] = a.narrow_phase
    poc.append(p)
    print(f"proof of concept: {p}", file=sys.stderr)
    for n in sizes:
        for sp in spikes:
            steps = int(min(2000, max(5, math.ceil(budget / n))))
            subprocess.run([sys.executable, str(HERE / "dense.py"), str(n), str(sp), "--packing",
                            str(a.packing)], env={**os.environ, **ONE_THREAD}, check=True,
                           capture_output=True)
            r = _subprocess(["--case", str(n), str(sp), "--steps", str(steps), "--packing", str(a.packing),
                             "--narrow-phase", a.narrow_phase])
            rows.append(r)
            print(f"N={n} spikes={sp}: {r['particle_steps_per_s']:.3g} particle-steps/s, "
                  f"{r['peak_rss_mib']:.0f} MiB", file=sys.stderr)
    md = _markdown(rows, poc, meta)
    print(md)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "step.md").write_text(md)
    with open(a.out / "step.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
