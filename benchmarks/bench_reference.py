"""hedgehog side by side with the C reference (hhref) on the same dense states, in one run.

    HHREF=/path/to/hhref HHREF_DATA=/path/to/data python benchmarks/bench_reference.py
    python benchmarks/bench_reference.py --hhref /path/to/hhref --data /path/to/data --rounds 3

The C reference is not part of the repository: build it in a copy
(``cp -r ../shared/reference/hhref "$TMPDIR/hhref" && make -C "$TMPDIR/hhref"``) and write
its dense states with its ``make_data.sh`` (``DATA=... bash make_data.sh``; relative density
0.8). ``--hhref`` (or ``HHREF``) is the built binary or its folder; ``--data`` (or
``HHREF_DATA``) the folder ``make_data.sh`` wrote (``dense/<state>.dense.txt``).

For every state and round, alternating: hhref runs ``--steps`` steps (its ``timing:`` line:
wall clock of its step loop), then hedgehog runs the same steps from the same state in a fresh
process (one thread; kernels warmed on a throw-away copy of the simulation, then a new one
built and every step timed, its first included), recording the wall forces of every step.
The wall forces are compared with the reference's CSV step by step (relative to the largest
punch force). Both clocks cover the steps only. The table goes to
``benchmarks/results/reference.md`` and ``reference.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import machine  # noqa: E402

STATES = ("n10000_s16", "n10000_s32")


def locate_hhref(arg: str | None) -> Path:
    """The hhref binary from ``--hhref`` or ``HHREF`` (the binary, or the folder holding it)."""
    value = arg or os.environ.get("HHREF")
    if not value:
        raise SystemExit("give the C reference with --hhref PATH or HHREF=PATH (see the module docstring)")
    p = Path(value)
    if p.is_dir():
        p = p / "hhref"
    if not (p.is_file() and os.access(p, os.X_OK)):
        raise SystemExit(f"{p} is not an executable hhref (build it with make in a copy of its folder)")
    return p


def locate_data(arg: str | None) -> Path:
    value = arg or os.environ.get("HHREF_DATA")
    if not value:
        raise SystemExit("give the folder of make_data.sh's states with --data DIR or HHREF_DATA=DIR")
    return Path(value)


def run_reference(hhref: Path, state: Path, steps: int, out_csv: Path) -> dict:
    """One hhref run: its ``timing:`` and ``phases:`` lines as numbers."""
    cmd = [str(hhref), str(state), "-steps", str(steps), "-every", "1", "-q", "-o", str(out_csv),
           "-f", os.devnull]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    info: dict[str, float] = {}
    for line in res.stderr.splitlines():
        if line.startswith(("timing:", "phases:")):
            tok = line.split()[1:]
            for k, v in zip(tok[::2], tok[1::2], strict=False):
                try:
                    info[k] = float(v)
                except ValueError:
                    pass
    return info


def reference_wall_forces(path: Path) -> tuple[list[str], list[list[float]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    cols = [i for i, h in enumerate(head) if h.startswith(("Fx_", "Fy_"))]
    return [head[i] for i in cols], [[float(r[i]) for i in cols] for r in rows[1:]]


def run_case(state: str, steps: int, threads: int) -> dict:
    """hedgehog on one scenario file (in this process): build, warm up, time ``steps`` steps."""
    import numpy as np
    import scenario

    sc = scenario.load(state)
    warm = scenario.simulation(sc, threads=threads)
    warm.run(2)
    del warm
    t0 = time.perf_counter()
    sim = scenario.simulation(sc, threads=threads)
    build = time.perf_counter() - t0
    forces = np.empty((steps, len(sim.walls), 2))
    tests = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        ev = sim.step()
        forces[k] = ev.forces.wall_force
        tests += ev.crossings.n_tests
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    from bench_step import PHASES, timed_step

    clock: dict[str, float] = {}
    for _ in range(steps):
        timed_step(sim, clock)
    phases = {f"phase_{k}_ms": 1e3 * clock.get(k, 0.0) / steps for k in PHASES if k != "output"}
    return {"state": Path(state).stem.replace(".dense", ""), "N": sim.n_particles, **phases,
            "spikes": int(sim.topology.count[0]), "steps": steps, "threads": sim.threads, "wall_s": wall,
            "cpu_s": cpu, "build_s": build, "particle_steps_per_s": sim.n_particles * steps / wall,
            "tests_per_step": tests / steps, "wall_forces": forces.reshape(steps, -1).tolist()}


def _subprocess(args: list[str], threads: int) -> dict:
    env = {**os.environ, "HEDGEHOG_THREADS": str(threads)}
    out = subprocess.run([sys.executable, __file__, *args], env=env, capture_output=True, text=True,
                         check=False)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark case {args} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare(names: list[str], ref: list[list[float]], ours: list[list[float]]) -> tuple[float, float]:
    """Largest |F_hedgehog - F_hhref| over the first step and over all steps, relative to the largest |F|."""
    import numpy as np

    r = np.array(ref)[: len(ours)]
    o = np.array(ours)[: len(r)]
    scale = float(np.abs(r).max()) or 1.0
    d = np.abs(o - r) / scale
    return float(d[0].max()), float(d.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hhref", help="the built hhref binary or its folder (default: $HHREF)")
    ap.add_argument("--data", help="make_data.sh's output folder (default: $HHREF_DATA)")
    ap.add_argument("--states", default=",".join(STATES), help="comma-separated states of DATA/dense")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "results")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case:
        print(json.dumps(run_case(a.case, a.steps, a.threads)))
        return
    hhref, data = locate_hhref(a.hhref), locate_data(a.data)
    meta = {"commit": machine.commit(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load": machine.load()}
    print(f"# {meta}", file=sys.stderr)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for name in a.states.split(","):
                state = data / "dense" / f"{name}.dense.txt"
                out_csv = Path(tmp) / f"{name}.csv"
                ref = run_reference(hhref, state, a.steps, out_csv)
                ours = _subprocess(["--case", str(state), "--steps", str(a.steps), "--threads", "1"], 1)
                names, ref_f = reference_wall_forces(out_csv)
                first, worst = compare(names, ref_f, ours.pop("wall_forces"))
                row = {"round": r + 1, "state": name, "N": ours["N"], "spikes": ours["spikes"],
                       "steps": a.steps,
                       "ref_particle_steps_per_s": ref["particle_steps_per_s"], "ref_wall_s": ref["wall_s"],
                       "ref_cpu_s": ref["cpu_s"], "ref_tests_per_step": ref["tests"] / a.steps,
                       "hh_particle_steps_per_s": ours["particle_steps_per_s"], "hh_wall_s": ours["wall_s"],
                       "hh_cpu_s": ours["cpu_s"], "hh_tests_per_step": ours["tests_per_step"],
                       "ratio": ours["particle_steps_per_s"] / ref["particle_steps_per_s"],
                       "cpu_ratio": ref["cpu_s"] / ours["cpu_s"], "force_diff_first": first,
                       "force_diff_all": worst, "load": machine.load(),
                       "ref_geometry_ms": 1e3 * ref["geometry_s"] / a.steps,
                       "ref_narrow_ms": 1e3 * (ref["pp_broad_narrow_s"] + ref["wall_narrow_s"]) / a.steps,
                       "ref_other_ms": 1e3 * ref["other_s"] / a.steps,
                       **{k: v for k, v in ours.items() if k.startswith("phase_")}}
                rows.append(row)
                print(f"round {r + 1} {name}: hhref {row['ref_particle_steps_per_s']:.3g}, hedgehog "
                      f"{row['hh_particle_steps_per_s']:.3g} particle-steps/s, ratio {row['ratio']:.2f} "
                      f"(cpu {row['cpu_ratio']:.2f}); wall forces {first:.1e} (step 0), {worst:.1e} (all); "
                      f"load {row['load']}", file=sys.stderr)
    meta["load_end"] = machine.load()
    md = markdown(rows, meta)
    print(md)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "reference.md").write_text(md)
    with open(a.out / "reference.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"Commit `{meta['commit']}`, {meta['date']}, one thread each, load average {meta['load']} "
             f"at the start and {meta['load_end']} at the end.", "",
             "| round | state | N | spikes | hhref particle-steps/s | hedgehog particle-steps/s | ratio | "
             "CPU-time ratio | spike-edge tests/step hhref / hedgehog | wall-force difference step 0 / all |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['round']} | {r['state']} | {r['N']:,} | {r['spikes']} | "
                     f"{r['ref_particle_steps_per_s']:.3g} | {r['hh_particle_steps_per_s']:.3g} | "
                     f"{r['ratio']:.2f} | {r['cpu_ratio']:.2f} | {r['ref_tests_per_step']:.3g} / "
                     f"{r['hh_tests_per_step']:.3g} | {r['force_diff_first']:.1e} / "
                     f"{r['force_diff_all']:.1e} |")
    states = sorted({r["state"] for r in rows})
    lines += ["", "Phases (ms per step, the last round; hedgehog's from a second pass of the same number of "
              "steps with a clock around each operation, hhref's from its `phases:` line; wall clock):", "",
              "| state | hhref geometry | hhref broad + narrow | hhref rest | hedgehog geometry | broad | "
              "narrow | laws | constraint | forces | integration |", "|---|" + "---|" * 10]
    names = ("geometry", "broad", "narrow", "laws", "constraint", "forces", "integration")
    for s in states:
        r = [x for x in rows if x["state"] == s][-1]
        ours = " | ".join(f"{r['phase_' + k + '_ms']:.2f}" for k in names)
        ref = f"{r['ref_geometry_ms']:.2f} | {r['ref_narrow_ms']:.2f} | {r['ref_other_ms']:.2f}"
        lines.append(f"| {s} | {ref} | {ours} |")
    lines.append("")
    for s in states:
        rs = [r["ratio"] for r in rows if r["state"] == s]
        cs = [r["cpu_ratio"] for r in rows if r["state"] == s]
        lines.append(f"- {s}: ratio {min(rs):.2f}-{max(rs):.2f} (median {sorted(rs)[len(rs) // 2]:.2f}); "
                     f"CPU-time ratio {min(cs):.2f}-{max(cs):.2f}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
