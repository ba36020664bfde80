"""How much of a quasi-static evaluation an exact incremental evaluation could skip.

    python benchmarks/qs_moved.py RUN/checkpoint.npz INCREMENTS

Runs ``INCREMENTS`` increments of ``examples/die_1000.toml`` from a checkpoint of it (one thread) and,
at every trial evaluation of the solver, compares the trial's centres and rotations with the
previous trial's, bit for bit: the share of particles that moved at all, and the share that moved or
has a partner that moved (the particles whose crossings an evaluation would have to recompute; the
spike lengths are not counted, so this is a lower bound). Also the share of particles whose relative
residual (docs/model.md section 6.4) is above the tolerance and above a tenth of it. Prints the
median, the 10th and 90th percentiles and the mean over the evaluations (docs/performance.md, "The
quasi-static integrator's cost per iteration").
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("HEDGEHOG_THREADS", "1")

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import studies  # noqa: E402

import hedgehog.integrators.quasistatic as qs  # noqa: E402
from hedgehog.config import load_config  # noqa: E402
from hedgehog.runner import build_simulation  # noqa: E402


def measure(start: Path, config: Path, increments: int) -> dict[str, list[float]]:
    """Per trial evaluation: the shares of particles above the tolerances, moved, moved or touched."""
    sim = studies.restore_state(start, build_simulation(load_config(config)))
    names = ("above tol", "above tol/10", "moved", "moved or a partner")
    rows: dict[str, list[float]] = {name: [] for name in names}
    inner = qs._Increment.trial
    last: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def trial(self: qs._Increment, center: np.ndarray, rotation: np.ndarray, length: np.ndarray) -> qs._Trial:
        tr = inner(self, center, rotation, length)
        r = qs.residuals(tr.ev, self.problem.reference_force)
        rows["above tol"].append(float(np.mean(r > self.integ.tolerance)))
        rows["above tol/10"].append(float(np.mean(r > 0.1 * self.integ.tolerance)))
        prev = last.get(id(self))
        if prev is not None:
            moved = (center != prev[0]).any(axis=1) | (rotation != prev[1])
            touched = moved.copy()
            pairs = np.asarray(tr.ev.pairs).reshape(-1, 2)
            touched[pairs[:, 0][moved[pairs[:, 1]]]] = True
            touched[pairs[:, 1][moved[pairs[:, 0]]]] = True
            rows["moved"].append(float(np.mean(moved)))
            rows["moved or a partner"].append(float(np.mean(touched)))
        last[id(self)] = (center.copy(), rotation.copy())
        return tr

    qs._Increment.trial = trial
    try:
        for _ in range(increments):
            sim.step()
    finally:
        qs._Increment.trial = inner
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("start", type=Path, help="a checkpoint of --config")
    ap.add_argument("increments", type=int)
    ap.add_argument("--config", type=Path, default=HERE.parent / "examples" / "die_1000.toml")
    a = ap.parse_args()
    rows = measure(a.start, a.config, a.increments)
    print(f"{a.start}: {len(rows['above tol'])} evaluations")
    for name, x in rows.items():
        v = np.asarray(x)
        print(f"  {name}: median {np.median(v):.3f}, 10-90 % {np.percentile(v, 10):.3f}-"
              f"{np.percentile(v, 90):.3f}, mean {v.mean():.3f}")


if __name__ == "__main__":
    main()
