"""A dense die of 10^6 particles: build, steps, one frame, one checkpoint; memory; time per particle-step.

    HHREF_DATA=/path/to/data python benchmarks/bench_scale.py                   # 10^3 and 10^6, 16 spikes
    python benchmarks/bench_scale.py --data DIR --sizes 1000,1000000 --threads 2 --steps 20

The states come from the C reference's ``make_data.sh`` (``dense/n1000_s16.dense.txt`` and
``dense/n10000_s16.dense.txt``, relative density 0.8; see ``bench_reference.py``). 10^6 is the
10^4 die tiled 10 x 10 (:func:`scenario.tile`: the copies' dies tile the plane, so the
density is the same; particles pressed against a wall of one copy meet the next copy's). Each
size runs in its own process: build (the builder, from ``Particle`` objects), warm-up steps,
``--steps`` timed steps, one VTK frame and one checkpoint (timed), and the process's peak
resident memory (``ru_maxrss``). Writes ``benchmarks/results/scale.md`` and ``scale.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import machine  # noqa: E402


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_case(data: Path, n: int, steps: int, threads: int) -> dict:
    import scenario

    from hedgehog.io import checkpoint, vtk

    if n <= 10_000:
        sc = scenario.load(data / "dense" / f"n{n}_s16.dense.txt")
    else:
        base = scenario.load(data / "dense" / "n10000_s16.dense.txt")
        k = round((n / base.n) ** 0.5)
        sc = scenario.tile(base, k, k)
    rss_input = _rss_mib()
    t0 = time.perf_counter()
    sim = scenario.simulation(sc, threads=threads)
    build = time.perf_counter() - t0
    del sc
    rss_built = _rss_mib()
    warm = 2
    t0 = time.perf_counter()
    sim.run(warm)
    first = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    sim.run(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rss_steps = _rss_mib()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        frames = vtk.write_frame(Path(tmp), sim)
        frame = time.perf_counter() - t0
        frame_mib = sum(p.stat().st_size for p in frames.values()) / 2**20
        rss_frame = _rss_mib()
        t0 = time.perf_counter()
        checkpoint.save(Path(tmp) / "state.ckpt", sim)
        ckpt = time.perf_counter() - t0
        ckpt_mib = (Path(tmp) / "state.ckpt").stat().st_size / 2**20
    return {"N": sim.n_particles, "spikes": int(sim.topology.count[0]), "threads": sim.threads,
            "steps": steps,
            "build_s": build, "first_steps_s": first, "step_s": wall / steps, "steps_per_s": steps / wall,
            "particle_steps_per_s": sim.n_particles * steps / wall, "cpu_s_per_step": cpu / steps,
            "us_per_particle_step": 1e6 * wall / steps / sim.n_particles, "frame_s": frame,
            "frame_mib": frame_mib, "rss_after_steps_mib": rss_steps, "rss_after_frame_mib": rss_frame,
            "checkpoint_s": ckpt, "checkpoint_mib": ckpt_mib, "rss_input_mib": rss_input,
            "rss_built_mib": rss_built, "peak_rss_mib": _rss_mib(),
            "cell_list_builds": sim.broad_phase.n_builds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", help="make_data.sh's output folder (default: $HHREF_DATA)")
    ap.add_argument("--sizes", default="1000,1000000")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default: 2e6 particle-steps, >= 5)")
    ap.add_argument("--threads", type=int, default=None, help="default: every core")
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--case", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    data = machine.hhref_data(a.data)
    threads = a.threads
    if a.case:
        steps = a.steps or max(5, int(2e6 // a.case))
        print(json.dumps(run_case(data, a.case, steps, threads or _all())))
        return
    rows = []
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
    for n in (int(float(x)) for x in a.sizes.split(",")):
        args = [sys.executable, __file__, "--case", str(n), "--data", str(data)]
        if a.steps:
            args += ["--steps", str(a.steps)]
        if threads:
            args += ["--threads", str(threads)]
        out = subprocess.run(args, capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise RuntimeError(out.stderr)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        print(f"N={n}: {r['steps_per_s']:.3g} steps/s, {r['us_per_particle_step']:.3g} us/particle-step, "
              f"peak {r['peak_rss_mib']:.0f} MiB, build {r['build_s']:.1f} s", file=sys.stderr)
    meta["load_end"] = " ".join(f"{x:.1f}" for x in os.getloadavg())
    md = markdown(rows, meta)
    print(md)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "scale.md").write_text(md)
    with open(a.out / "scale.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _all() -> int:
    from hedgehog import parallel

    return parallel.available()


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"{meta['date']}, load average {meta['load']} at the start, {meta['load_end']} at the end.", "",
             "| N | spikes | threads | build s | steps/s | particle-steps/s | us/particle-step | "
             "frame s (MiB) | checkpoint s (MiB) | peak RSS MiB: built, steps, frame, end |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['N']:,} | {r['spikes']} | {r['threads']} | {r['build_s']:.1f} | "
                     f"{r['steps_per_s']:.3g} | {r['particle_steps_per_s']:.3g} | "
                     f"{r['us_per_particle_step']:.3g} | {r['frame_s']:.2f} ({r['frame_mib']:.0f}) | "
                     f"{r['checkpoint_s']:.2f} ({r['checkpoint_mib']:.0f}) | {r['rss_built_mib']:.0f}, "
                     f"{r['rss_after_steps_mib']:.0f}, {r['rss_after_frame_mib']:.0f}, "
                     f"{r['peak_rss_mib']:.0f} |")
    by = {r["N"]: r for r in rows}
    if len(by) > 1:
        lo, hi = min(by), max(by)
        lines += ["", f"- time per particle-step, N = {hi:,} over N = {lo:,}: "
                      f"{by[hi]['us_per_particle_step'] / by[lo]['us_per_particle_step']:.2f}"]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
