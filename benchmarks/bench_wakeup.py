"""What one parallel region costs when its worker threads have been idle, per threading layer.

    python benchmarks/bench_wakeup.py                       # tbb and omp, 2 threads
    python benchmarks/bench_wakeup.py --layers tbb,omp,workqueue --gaps 0,50,200,1000

A step at 10^4 particles runs about ten parallel regions (geometry, the cell list's filter,
the narrow phase, the laws, the force assembly) separated by serial work of 0.05-0.3 ms. Each
region first has to get its workers running again. This measures that cost alone: an empty
``prange`` over one item per thread, timed after ``gap`` microseconds of serial busy work, in
a fresh process per layer (``NUMBA_THREADING_LAYER``; hedgehog is imported first, so OpenMP
runs with ``OMP_WAIT_POLICY=PASSIVE`` unless the environment sets it). Prints the median and
90th percentile per gap, in microseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def measure(gaps: list[int], threads: int, repeats: int) -> dict:
    import numba as nb
    import numpy as np

    import hedgehog  # noqa: F401  (its import sets the OpenMP wait policy)

    @nb.njit(parallel=True)
    def region(x: np.ndarray) -> None:
        for i in nb.prange(x.shape[0]):
            x[i] += 1.0

    x = np.zeros(threads)
    nb.set_num_threads(threads)
    region(x)
    out: dict = {"layer": nb.threading_layer(), "policy": os.environ.get("OMP_WAIT_POLICY", ""),
                 "threads": threads, "gaps": {}}
    for gap in gaps:
        ts = []
        for _ in range(repeats):
            until = time.perf_counter() + gap * 1e-6
            while time.perf_counter() < until:
                pass
            t0 = time.perf_counter()
            region(x)
            ts.append(time.perf_counter() - t0)
        us = np.array(ts) * 1e6
        out["gaps"][str(gap)] = [float(np.median(us)), float(np.percentile(us, 90))]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layers", default="tbb,omp")
    ap.add_argument("--gaps", default="0,50,200,1000", help="serial work before each region (us)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--case", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    gaps = [int(g) for g in a.gaps.split(",")]
    if a.case:
        print(json.dumps(measure(gaps, a.threads, a.repeats)))
        return
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}, {a.threads} threads, {a.repeats} regions a gap")
    print()
    print("| layer | " + " | ".join(f"after {g} us: median (p90) us" for g in gaps) + " |")
    print("|---|" + "---|" * len(gaps))
    for layer in a.layers.split(","):
        env = {**os.environ, "NUMBA_THREADING_LAYER": layer}
        cmd = [sys.executable, __file__, "--case", "--gaps", a.gaps, "--threads", str(a.threads),
               "--repeats", str(a.repeats)]
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
        if res.returncode != 0:
            print(f"| {layer} | not available: {res.stderr.strip().splitlines()[-1]} |")
            continue
        r = json.loads(res.stdout.strip().splitlines()[-1])
        name = r["layer"] + (f" ({r['policy']})" if r["layer"] == "omp" else "")
        print(f"| {name} | " + " | ".join(f"{m:.1f} ({p:.1f})" for m, p in r["gaps"].values()) + " |")


if __name__ == "__main__":
    main()
