"""Thread scaling of the step: one thread against every core, alternating, on the same dense dies.

    HHREF_DATA=/path/to/data python benchmarks/bench_threads.py
    python benchmarks/bench_threads.py --data DIR --sizes 10000,100000 --threads 1,2 --rounds 3

States as in ``bench_reference.py``: the C reference's dense ``n10000_s16`` (relative density
0.8) and, for 10^5, that die tiled 5 x 2 (:func:`scenario.tile`). Every run is a fresh process
(``HEDGEHOG_THREADS``), warms up on a throw-away simulation, then times ``--steps`` steps and
hashes the final state: the runs of one size must give the same hash whatever the threads
and the threading layer. ``--layers tbb,omp`` alternates numba's threading layers within each
round (``NUMBA_THREADING_LAYER``; each row records the layer that ran). Writes
``benchmarks/results/threads.md`` and ``threads.csv``.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import machine  # noqa: E402

TILES = {10_000: (1, 1), 100_000: (5, 2), 1_000_000: (10, 10)}


def state_hash(sim) -> str:
    """SHA-256 of every array the step writes, and of the energies."""
    s = sim.state
    h = hashlib.sha256()
    for a in (s.center, s.rotation, s.length, s.plastic_strain, s.force, s.strain, s.partner, s.wall,
              s.contact_point, sim.wall_force, sim.last_moment):
        h.update(a.tobytes())
    h.update(repr((s.plastic_work, s.elastic_energy)).encode())
    return h.hexdigest()[:16]


def run_case(data: Path, n: int, steps: int) -> dict:
    import numba
    import scenario

    base = scenario.load(data / "dense" / "n10000_s16.dense.txt")
    sc = base if TILES[n] == (1, 1) else scenario.tile(base, *TILES[n])
    warm = scenario.simulation(sc, threads=None)
    warm.run(2)
    del warm
    sim = scenario.simulation(sc, threads=None)
    sim.run(1)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.run(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"N": sim.n_particles, "threads": sim.threads, "steps": steps, "wall_s": wall, "cpu_s": cpu,
            "steps_per_s": steps / wall, "particle_steps_per_s": sim.n_particles * steps / wall,
            "layer": numba.threading_layer(), "hash": state_hash(sim)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", help="make_data.sh's output folder (default: $HHREF_DATA)")
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--threads", default=None, help="comma-separated counts (default: 1 and every core)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--layers", default=None,
                    help="comma-separated numba threading layers to alternate within each round (tbb, omp, "
                         "workqueue; default: numba's own choice)")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default: 1e6 particle-steps, >= 5)")
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--case", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    data = machine.hhref_data(a.data)
    if a.case:
        print(json.dumps(run_case(data, a.case, a.steps or max(5, int(1e6 // a.case)))))
        return
    from hedgehog import parallel

    counts = [int(x) for x in a.threads.split(",")] if a.threads else sorted({1, parallel.available()})
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
    layers = a.layers.split(",") if a.layers else [None]
    rows = []
    for n in (int(float(x)) for x in a.sizes.split(",")):
        for r in range(a.rounds):
            for layer in layers:
                for t in counts:
                    rows.append(_one(data, n, t, layer, r + 1, a.steps))
    meta["load_end"] = " ".join(f"{x:.1f}" for x in os.getloadavg())
    md = markdown(rows, counts, meta)
    print(md)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "threads.md").write_text(md)
    with open(a.out / "threads.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _one(data: Path, n: int, threads: int, layer: str | None, rd: int, steps: int | None) -> dict:
    """One case in a fresh process with ``threads`` threads and the threading layer ``layer``."""
    args = [sys.executable, __file__, "--case", str(n), "--data", str(data)]
    if steps:
        args += ["--steps", str(steps)]
    env = {**os.environ, "HEDGEHOG_THREADS": str(threads)}
    if layer:
        env["NUMBA_THREADING_LAYER"] = layer
    out = subprocess.run(args, capture_output=True, text=True, check=False, env=env)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    row = {"round": rd, **json.loads(out.stdout.strip().splitlines()[-1]),
           "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
    print(f"N={n} threads={threads} layer={row['layer']} round {rd}: {row['steps_per_s']:.3g} steps/s "
          f"({row['hash']}), load {row['load']}", file=sys.stderr)
    return row


def markdown(rows: list[dict], counts: list[int], meta: dict) -> str:
    lines = [f"{meta['date']}, load average {meta['load']} at the start, {meta['load_end']} at the end.", "",
             "| N | layer | round | "
             + " | ".join(f"{t} thread{'s' if t > 1 else ''} steps/s" for t in counts)
             + " | speed-up | same bits |", "|---|---|---|" + "---|" * (len(counts) + 2)]
    summary = []
    for n in sorted({r["N"] for r in rows}):
        hashes = {r["hash"] for r in rows if r["N"] == n}
        for layer in dict.fromkeys(r["layer"] for r in rows if r["N"] == n):
            speeds = []
            for rd in sorted({r["round"] for r in rows}):
                rs = {r["threads"]: r for r in rows
                      if r["N"] == n and r["round"] == rd and r["layer"] == layer}
                if len(rs) != len(counts):
                    continue
                speed = rs[counts[-1]]["steps_per_s"] / rs[counts[0]]["steps_per_s"]
                speeds.append(speed)
                lines.append(f"| {n:,} | {layer} | {rd} | "
                             + " | ".join(f"{rs[t]['steps_per_s']:.3g}" for t in counts)
                             + f" | {speed:.2f} | {'yes' if len(hashes) == 1 else 'NO'} |")
            if speeds:
                summary.append(f"- {n:,}, {layer}: speed-up {min(speeds):.2f}-{max(speeds):.2f} "
                               f"(median {statistics.median(speeds):.2f}) over {len(speeds)} rounds")
    return "\n".join([*lines, "", *summary]) + "\n"


if __name__ == "__main__":
    main()
