"""The quasi-static integrator's cost per iteration against the explicit step, on the same dense state.

    python benchmarks/bench_quasistatic.py                 # 1,000 x 16 spikes, packing 0.8
    python benchmarks/bench_quasistatic.py --n 200 --increments 5
    python benchmarks/bench_quasistatic.py --start RUN/checkpoint.npz --increments 10 --rounds 2

With ``--start``, the state of a checkpoint of ``--config`` (default ``examples/die_1000.toml``)
instead: in each of ``--rounds`` interleaved rounds, ``--steps`` explicit steps of
``--explicit-config`` (default ``examples/die_1000_explicit.toml``) from that state, then
``--increments`` quasi-static increments from it, with a clock on the parts of an iteration
(the evaluations, the broad phase's builds inside them, Newton's linearisations and linear
solves; the rest is the solver's own vector work). Written to
``benchmarks/results/quasistatic_cost_checkpoint.json``.

On a dense die state of ``benchmarks/dense.py`` (every particle in contact), one thread
(``HEDGEHOG_THREADS=1``), in one process:

1. the explicit step (``overdamped_euler``, background ``die``): time per ``Simulation.step``;
2. one trial evaluation at that state (``Simulation.evaluate``, docs/model.md §2.1-§2.4,
   commits nothing): a relaxation iteration is one evaluation, a Newton iteration one
   evaluation, the exact Jacobian's triplets (``jacobian_split`` of the implementation
   ``QuasiStatic.TANGENT`` names) and the damped step's solve (SciPy's ``spsolve`` for the shifted
   step, QDLDL's augmented system for Levenberg-Marquardt), both timed in place while the solver runs;
3. after ``--warm`` untimed increments (the dense state, relaxed by the explicit scheme, is
   not in equilibrium: the first increment finds it), ``--increments`` quasi-static load
   increments (``quasi_static``, the punch moving a
   quarter of a spike's yield displacement per increment): iterations per increment, time
   per increment, and time per iteration (the increments' time over their evaluations).

The result is printed and written to ``benchmarks/results/quasistatic_cost.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("HEDGEHOG_THREADS", "1")

import numpy as np

import hedgehog as hh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dense  # noqa: E402


def _best(fn, repeat: int) -> float:
    """Median wall time (s) of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


class _Clock:
    """Wall time (s) and calls of functions timed in place while the solver runs."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, module: object, name: str) -> None:
        inner = getattr(module, name)
        self.total[name], self.calls[name] = 0.0, 0

        def timed(*args: object, **kw: object) -> object:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kw)
            finally:
                self.total[name] += time.perf_counter() - t0
                self.calls[name] += 1

        timed.__wrapped__ = inner  # type: ignore[attr-defined]
        setattr(module, name, timed)

    def zero(self) -> None:
        for name in self.total:
            self.total[name], self.calls[name] = 0.0, 0

    def mean(self, name: str) -> float:
        return self.total[name] / self.calls[name] if self.calls[name] else float("nan")


def _quasi_static(st: dense.DenseState, spikes: int, dt: float, velocity: float) -> hh.Simulation:
    parts = dense.particles(st, spikes)
    return (hh.SimulationBuilder().add_particles(parts)
            .add_die(hh.Die(float(st.die[0]), float(st.die[1]), punch_velocity=velocity, overhang=0.5))
            .integrator("quasi_static", dt=dt, background="die")
            .broad_phase("nsquared" if len(parts) <= 200 else "cell_list")
            .allow_overlaps().build())


def measure(n: int, spikes: int, increments: int, steps: int, warm_increments: int) -> dict:
    import scipy.sparse.linalg as spla

    from hedgehog import stiffness

    st = dense.dense_state(n, spikes, packing=0.8)
    yield_disp = dense.YIELD / dense.E * dense.RADIUS
    velocity = 1e-3
    explicit = dense.simulation(dense.particles(st, spikes), (float(st.die[0]), float(st.die[1])),
                                punch_velocity=velocity)
    explicit.run(5)
    t_step = _best(explicit.step, steps)

    qs = _quasi_static(st, spikes, dt=0.25 * yield_disp / velocity, velocity=velocity)
    t_eval = _best(lambda: qs.evaluate(), 10)
    warm = []
    for _ in range(warm_increments):
        t0 = time.perf_counter()
        qs.step()
        warm.append({"seconds": time.perf_counter() - t0, "iterations": int(qs.last_increment.iterations)})
    import hedgehog.integrators.quasistatic as qsm
    from hedgehog.stiffness import compiled

    clock = _Clock()
    clock.wrap(stiffness if qsm.QuasiStatic.TANGENT == "numpy" else compiled, "jacobian_split")
    clock.wrap(spla, "spsolve")
    clock.wrap(qsm._Linear, "least_squares")
    rows = []
    for _ in range(increments):
        t0 = time.perf_counter()
        qs.step()
        inc = qs.last_increment
        rows.append({"seconds": time.perf_counter() - t0, "iterations": int(inc.iterations),
                     "cuts": int(inc.cuts), "residual": float(inc.residual)})
    its = np.array([r["iterations"] for r in rows], dtype=float)
    secs = np.array([r["seconds"] for r in rows])
    jac, n_jac = clock.total["jacobian_split"], clock.calls["jacobian_split"]
    solve = clock.total["spsolve"] + clock.total["least_squares"]
    n_solve = clock.calls["spsolve"] + clock.calls["least_squares"]
    t_jac = jac / n_jac if n_jac else float("nan")
    t_solve = solve / n_solve if n_solve else float("nan")
    return {
        "N": n, "spikes": spikes, "packing": round(float(st.packing), 3), "threads": 1,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "explicit_step_s": t_step, "evaluation_s": t_eval,
        "jacobian_s": t_jac, "jacobian_calls": n_jac,
        "lu_solve_s": t_solve, "lu_solve_calls": n_solve,
        "newton_share": (jac + solve) / float(secs.sum()),
        "newton_iteration_s": t_eval + t_jac + t_solve,
        "relaxation_iteration_over_step": t_eval / t_step,
        "newton_iteration_over_step": (t_eval + t_jac + t_solve) / t_step,
        "warm_increments": warm, "increments": rows,
        "iterations_per_increment_median": float(np.median(its)),
        "iterations_per_increment_max": float(its.max()),
        "seconds_per_increment_median": float(np.median(secs)),
        "seconds_per_iteration": float(secs.sum() / its.sum()),
        "iteration_over_step": float(secs.sum() / its.sum()) / t_step,
    }


def _parts_clock() -> _Clock:
    """A clock on the parts of a quasi-static iteration (module attributes replaced in place)."""
    from hedgehog_plugins.broadphase.cell_list import CellList

    import hedgehog.integrators.quasistatic as qs
    from hedgehog.simulation import Simulation

    clock = _Clock()
    clock.wrap(Simulation, "evaluate")
    clock.wrap(CellList, "_build")
    clock.wrap(qs._Increment, "linearise")
    clock.wrap(qs._Linear, "least_squares")
    return clock


def measure_checkpoint(start: Path, config: Path, explicit_config: Path, increments: int, steps: int,
                       rounds: int) -> dict:
    """Explicit steps and quasi-static increments from one checkpoint's state, interleaved in rounds."""
    import studies

    from hedgehog import measures
    from hedgehog.config import load_config
    from hedgehog.runner import build_simulation

    out = []
    for r in range(rounds):
        ex = studies.restore_state(start, build_simulation(load_config(explicit_config)))
        ex.step()
        t0 = time.process_time()
        for _ in range(steps):
            ex.step()
        t_step = (time.process_time() - t0) / steps
        clock = _parts_clock()  # before the build: the integrator's problem binds ``evaluate`` there
        sim = studies.restore_state(start, build_simulation(load_config(config)))
        sim.step()  # compiles what the first increment needs; its evaluations are not counted
        clock.zero()
        t0, its, rows = time.process_time(), 0, []
        for _ in range(increments):
            sim.step()
            inc = sim.last_increment
            its += int(inc.iterations)
            rows.append({"iterations": int(inc.iterations), "cuts": int(inc.cuts)})
        total = time.process_time() - t0
        solver = clock.total["linearise"] + clock.total["least_squares"]
        out.append({
            "round": r, "explicit_step_s": t_step, "iterations": its, "increments": rows,
            "seconds": total, "iteration_s": total / its, "iteration_over_step": total / its / t_step,
            "evaluation_s": clock.total["evaluate"] / its, "builds": clock.calls["_build"],
            "build_s": clock.total["_build"] / its, "newton_algebra_s": solver / its,
            "linearisations": clock.calls["linearise"], "solves": clock.calls["least_squares"],
            "rest_s": (total - clock.total["evaluate"] - solver) / its,
            "relative_density": float(measures.relative_density(sim)),
        })
        del clock
        _unwrap()
    return {"start": str(start), "config": str(config), "explicit_config": str(explicit_config),
            "threads": 1, "load_average": [round(x, 2) for x in os.getloadavg()], "rounds": out}


def _unwrap() -> None:
    """Undo :func:`_parts_clock` (each wrapper keeps the original in its closure)."""
    from hedgehog_plugins.broadphase.cell_list import CellList

    import hedgehog.integrators.quasistatic as qs
    from hedgehog.simulation import Simulation

    for owner, name in ((Simulation, "evaluate"), (CellList, "_build"), (qs._Increment, "linearise"),
                        (qs._Linear, "least_squares")):
        fn = getattr(owner, name)
        setattr(owner, name, fn.__wrapped__)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--spikes", type=int, default=16)
    ap.add_argument("--increments", type=int, default=5)
    ap.add_argument("--warm", type=int, default=2,
                    help="increments first run untimed (the dense state is not in equilibrium)")
    ap.add_argument("--steps", type=int, default=50, help="explicit steps timed")
    ap.add_argument("--start", type=Path, help="a checkpoint of --config: measure on its state instead")
    ap.add_argument("--config", type=Path, default=HERE.parent / "examples" / "die_1000.toml")
    ap.add_argument("--explicit-config", type=Path,
                    default=HERE.parent / "examples" / "die_1000_explicit.toml")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    if args.start is not None:
        res = measure_checkpoint(args.start, args.config, args.explicit_config, args.increments,
                                 args.steps, args.rounds)
        out = HERE / "results" / "quasistatic_cost_checkpoint.json"
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(res, indent=1))
        print(f"{args.start} ({args.config.name}), one thread, load {res['load_average']}")
        for r in res["rounds"]:
            print(f"  round {r['round']}: D = {r['relative_density']:.3f}, explicit step "
                  f"{1e3 * r['explicit_step_s']:.3f} ms; {r['iterations']} quasi-static evaluations in "
                  f"{r['seconds']:.1f} s CPU: {1e3 * r['iteration_s']:.3f} ms each "
                  f"({r['iteration_over_step']:.2f} x step) = evaluation {1e3 * r['evaluation_s']:.3f} "
                  f"(builds {1e3 * r['build_s']:.3f}, {r['builds']}) + Newton algebra "
                  f"{1e3 * r['newton_algebra_s']:.3f} ({r['linearisations']} linearisations, "
                  f"{r['solves']} solves) + rest {1e3 * r['rest_s']:.3f}")
        return
    res = measure(args.n, args.spikes, args.increments, args.steps, args.warm)
    out = HERE / "results" / "quasistatic_cost.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"N = {res['N']} x {res['spikes']} spikes, packing {res['packing']}, one thread, "
          f"load {res['load_average']}")
    print(f"  explicit step            {1e3 * res['explicit_step_s']:9.2f} ms")
    print(f"  trial evaluation         {1e3 * res['evaluation_s']:9.2f} ms  "
          f"({res['relaxation_iteration_over_step']:.2f} x step)")
    print(f"  Jacobian (triplets)      {1e3 * res['jacobian_s']:9.2f} ms")
    print(f"  damped step's solve      {1e3 * res['lu_solve_s']:9.2f} ms")
    print(f"  Newton's share of the increments' time {100 * res['newton_share']:.0f} % "
          f"({res['jacobian_calls']} Jacobians, {res['lu_solve_calls']} solves)")
    print(f"  Newton iteration         {1e3 * res['newton_iteration_s']:9.2f} ms  "
          f"({res['newton_iteration_over_step']:.2f} x step)")
    print(f"  increments: median {res['iterations_per_increment_median']:.0f} iterations "
          f"(max {res['iterations_per_increment_max']:.0f}), "
          f"{res['seconds_per_increment_median']:.2f} s each, "
          f"{1e3 * res['seconds_per_iteration']:.2f} ms per iteration "
          f"({res['iteration_over_step']:.2f} x step)")


if __name__ == "__main__":
    main()
