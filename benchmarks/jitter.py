"""The explicit step's jitter on a dense state: how many contact-steps get a strain increment above
0.1 eps_y, and how many of them reverse the step before's (a period-2 oscillation), docs/model.md §5.

    python benchmarks/jitter.py $HHREF_DATA/dense/n1000_s16.dense.txt --steps 1000 --dt-factor 1 0.5 0.25
    python benchmarks/jitter.py $HHREF_DATA/dense/n1000_s16.dense.txt --length-mixing 1 0.5

Each run loads the state (hhref's scenario format, ``benchmarks/scenario.py``) afresh, runs ``--steps``
explicit steps (one thread) with the run summary's :class:`~hedgehog.diagnostics.Monitor`, then counts over
six more steps the spike lengths and particle coordinates that alternate in sign from step to step.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("HEDGEHOG_THREADS", "1")

import attrs
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenario

from hedgehog.diagnostics import Monitor


def alternating(rows: list[np.ndarray], floor: float) -> int:
    """Entries whose step-to-step change alternates in sign over ``rows`` and stays above ``floor``."""
    d = np.diff(np.array(rows), axis=0)
    return int(np.sum(np.all(d[1:] * d[:-1] < 0, axis=0) & (np.abs(d).min(axis=0) > floor)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path, help="a scenario file (make_data.sh's dense/n1000_s16.dense.txt)")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--dt-factor", type=float, nargs="+", default=[1.0], help="the scenario's dt times these")
    ap.add_argument("--length-mixing", type=float, nargs="+", default=[1.0],
                    help="OverdampedEuler.length_mixing values (1: the paper's frozen step)")
    args = ap.parse_args()
    for factor, alpha in ((f, a) for f in args.dt_factor for a in args.length_mixing):
        sim = scenario.simulation(scenario.load(args.state))
        sim.integrator = attrs.evolve(sim.integrator, dt=sim.integrator.dt * factor, length_mixing=alpha)
        mon = Monitor()
        sim.run(args.steps, [mon])
        lengths, coords = [], []
        for _ in range(6):
            sim.step()
            lengths.append(sim.state.length.copy())
            coords.append(np.column_stack([sim.state.center, sim.state.rotation]).ravel())
        steps = max(mon.contact_steps, 1)
        above, reversing = 100 * mon.jitter_steps / steps, 100 * mon.alternating_steps / steps
        print(f"{args.state.name}, dt x {factor:g}, length_mixing {alpha:g}: {above:.3g} % of "
              f"{mon.contact_steps} contact-steps above 0.1 eps_y, {reversing:.3g} % "
              f"reversing the step before's; alternating over 6 steps: {alternating(lengths, 1e-4)} spike "
              f"lengths (by > 1e-4 m), {alternating(coords, 1e-6)} of {coords[0].size} particle coordinates")


if __name__ == "__main__":
    main()
