"""Area loss during die compaction with and without the area constraints (issue 6, the paper's Fig. 6).

For a 15-particle die (the paper's proof of concept) and a 1,000-particle die, run the
same compaction three times: no constraint, ``area_plastic`` and ``area_pressure``.
Records every particle's current polygon area ``A`` and stress-free area ``A_free``
(lengths ``L (1 - eps_p)``) over their initial values against time, the axial stress
(punch force / die width, Pa) and the relative density (particle area / die area).
Writes ``docs/figures/area_loss_<case>.png`` (Fig. 6: total area ratio against time,
the three runs on one plot, plus the worst particle), ``docs/figures/compaction_<case>.png``
(axial stress against relative density) and a JSON summary next to them.

Units: lengths in m (particle radius 1 mm), stresses in Pa, forces per unit depth.
Dimensionless numbers (docs/model.md §5): ``kappa = 0.5``; the 1,000 case uses the
die's affine background flow so that the compaction is homogeneous.

The ``poc`` case is ``examples/paper_poc.toml`` (the paper's 15 particles against a fixed
background) with the punch driven for the travel that its first stage would need without
area loss; ``small`` and ``large`` are built here (15 and 1,000 particles, affine background).

Run: ``python benchmarks/area_loss.py [--case poc|small|large|all] [--steps N]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hedgehog as hh

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"

RADIUS = 1e-3          #: particle radius r (m)
N_SPIKES = 24
E = 1e9                #: Young's modulus (Pa)
SIGMA_Y = 1e7          #: yield stress (Pa), eps_y = 1 %
KAPPA = 0.5
DT = 1e-4              #: time step (s)
SPACING = 2.6          #: lattice spacing / r (longest spike is 1.2 r)
BULK_MODULUS = 1e9     #: K of area_pressure (Pa), = E

CONSTRAINTS: dict[str, tuple[str, dict[str, Any]]] = {
    "none": ("none", {}),
    "plastic": ("area_plastic", {}),
    "plastic_current": ("area_plastic", {"measure": "current"}),
    "pressure": ("area_pressure", {"bulk_modulus": BULK_MODULUS}),
}

POC_CONFIG = ROOT / "examples" / "paper_poc.toml"

CASES: dict[str, dict[str, Any]] = {
    "poc": {"config": POC_CONFIG},
    "small": {"nx": 5, "ny": 3, "steps": 3000, "density": 0.95, "background": "die",
              "broad_phase": "nsquared"},
    "large": {"nx": 40, "ny": 25, "steps": 1500, "density": 0.95, "background": "die",
              "broad_phase": "cell_list"},
}


def _star_area(p: hh.Particle) -> float:
    """Stress-free polygon area (m^2), docs/model.md §1."""
    gaps = np.diff(np.append(p.angles, p.angles[0] + 2.0 * np.pi))
    return float(0.5 * np.sum(p.ref_lengths * np.roll(p.ref_lengths, -1) * np.sin(gaps)))


def build(nx: int, ny: int, constraint: str, steps: int, density: float, background: str,
          broad_phase: str, seed: int = 6) -> hh.Simulation:
    """A die of ``nx * ny`` random stars on a jittered square lattice.

    The punch travels in ``steps`` steps to where the initial particle area fills the fraction
    ``density`` of the die (the nominal relative density, reached only without area loss).
    """
    rng = np.random.default_rng(seed)
    law = hh.Prandtl(E=E, yield_stress=SIGMA_Y)
    a = SPACING * RADIUS
    width, height = nx * a, ny * a
    jitter = 0.5 * (a - 2.4 * RADIUS)
    particles = []
    for j in range(ny):
        for i in range(nx):
            c = ((i + 0.5) * a + rng.uniform(-jitter, jitter), (j + 0.5) * a + rng.uniform(-jitter, jitter))
            particles.append(hh.Particle.random_star(N_SPIKES, RADIUS, c, law, seed=rng,
                                                     angle_jitter=0.3, length_jitter=0.2))
    cross = 2.0 * np.pi * RADIUS / N_SPIKES
    area0 = sum(_star_area(p) for p in particles)
    strain = 1.0 - area0 / (width * height * density)
    r_t = N_SPIKES * E * cross * DT / (KAPPA * RADIUS)
    v = strain * height / (steps * DT)
    name, params = CONSTRAINTS[constraint]
    b = hh.SimulationBuilder().add_particles(particles)
    b.add_die(hh.Die(width=width, height=height, punch_velocity=v, overhang=0.5))
    b.integrator("overdamped_euler", dt=DT, translational_resistance=r_t,
                 rotational_resistance=r_t * RADIUS**2, background=background)
    b.broad_phase(broad_phase)
    b.constraint(name, **params)
    sim = b.build()
    sim.metadata.update(width=width, height=height, r_t=r_t, v_punch=v,
                        Lambda=r_t * v / (SIGMA_Y * cross))
    return sim


def build_poc(constraint: str, path: Path = POC_CONFIG) -> tuple[hh.Simulation, int]:
    """The paper's proof of concept from its config; the punch moves at the first stage's speed.

    Returns the simulation and the number of steps that bring the nominal relative density
    (initial particle area over die area) to the first stage's ``until_density``: the same
    punch travel for every constraint.
    """
    import attrs

    from hedgehog.config import OperationConfig, load_config
    from hedgehog.runner import build_simulation

    cfg = load_config(path)
    name, params = CONSTRAINTS[constraint]
    cfg = attrs.evolve(cfg, constraint=OperationConfig(name, params))
    sim = build_simulation(cfg)
    stage = cfg.die.stages[0]
    top, bottom = sim.walls.index("top"), sim.walls.index("bottom")
    sim.walls.velocity[top] = (0.0, -float(stage.velocity))
    width = cfg.die.width
    height = float(sim.walls.p0[top, 1] - sim.walls.p0[bottom, 1])
    travel = height - float(sim.initial_area.sum()) / (float(stage.until_density) * width)
    sim.metadata.update(width=width, height=height, v_punch=float(stage.velocity), Lambda=float("nan"))
    return sim, int(np.ceil(travel / (float(stage.velocity) * sim.dt)))


def run(case: str, constraint: str, steps: int | None = None, record_every: int = 10) -> dict[str, Any]:
    cfg = dict(CASES[case])
    if case == "poc":
        sim, cfg["steps"] = build_poc(constraint, cfg["config"])
        record_every = max(1, cfg["steps"] // 1000)
    else:
        sim = build(cfg["nx"], cfg["ny"], constraint, cfg["steps"], cfg["density"], cfg["background"],
                    cfg["broad_phase"])
    if steps is not None:
        cfg["steps"] = steps
    a0 = sim.initial_area.copy()
    f0 = sim.free_area.copy()
    width = sim.metadata["width"]
    top, bottom = sim.walls.index("top"), sim.walls.index("bottom")
    rec: dict[str, list[Any]] = {k: [] for k in ("t", "total", "total_free", "worst", "worst_free",
                                                  "density", "stress", "stress_bottom")}
    worst_with_free = 0.0
    worst_free_with_free = 0.0
    worst_open = [0.0, 0.0]
    t0 = time.perf_counter()
    for k in range(cfg["steps"]):
        data = sim.step()
        ratio = sim.area / a0
        has_free = np.bincount(sim.state.owner, weights=(~data.active).astype(float),
                               minlength=sim.n_particles) > 0
        if has_free.any():
            worst_with_free = max(worst_with_free, float(np.max(np.abs(ratio[has_free] - 1.0))))
            fr = sim.free_area[has_free] / f0[has_free]
            worst_free_with_free = max(worst_free_with_free, float(np.max(np.abs(fr - 1.0))))
        has_open = np.bincount(sim.state.owner, weights=(~np.isfinite(data.crossings.distance)).astype(float),
                               minlength=sim.n_particles) > 0
        if has_open.any():
            worst_open[0] = max(worst_open[0], float(np.max(np.abs(ratio[has_open] - 1.0))))
            fr = sim.free_area[has_open] / f0[has_open]
            worst_open[1] = max(worst_open[1], float(np.max(np.abs(fr - 1.0))))
        if (k + 1) % record_every == 0 or k + 1 == cfg["steps"]:
            gap = sim.walls.p0[top, 1] - sim.walls.p0[bottom, 1]
            free_ratio = sim.free_area / f0
            rec["t"].append(sim.time)
            rec["total"].append(float(sim.area.sum() / a0.sum()))
            rec["total_free"].append(float(sim.free_area.sum() / f0.sum()))
            rec["worst"].append(float(ratio.min()))
            rec["worst_free"].append(float(free_ratio.min()))
            rec["density"].append(float(sim.area.sum() / (width * gap)))
            rec["stress"].append(float(sim.wall_force[top, 1] / width))
            rec["stress_bottom"].append(float(-sim.wall_force[bottom, 1] / width))
    wall = time.perf_counter() - t0
    c = sim.state.center
    outside = int(np.sum((c[:, 0] < 0) | (c[:, 0] > width) | (c[:, 1] < sim.walls.p0[bottom, 1])
                         | (c[:, 1] > sim.walls.p0[top, 1])))
    ratio = sim.area / a0
    con = sim.constraint
    summary = {
        "case": case, "constraint": constraint, "n_particles": sim.n_particles, "steps": cfg["steps"],
        "seconds": wall, "Lambda": sim.metadata["Lambda"],
        "final_total_area_ratio": rec["total"][-1], "final_total_free_area_ratio": rec["total_free"][-1],
        "final_worst_particle_ratio": float(ratio.min()), "final_best_particle_ratio": float(ratio.max()),
        "final_worst_free_ratio": float((sim.free_area / f0).min()),
        "max_deviation_while_free_spike": worst_with_free,
        "max_free_area_deviation_while_free_spike": worst_free_with_free,
        "max_deviation_while_open_spike": worst_open[0],
        "max_free_area_deviation_while_open_spike": worst_open[1],
        "final_relative_density": rec["density"][-1],
        "final_axial_stress": rec["stress"][-1], "final_bottom_stress": rec["stress_bottom"][-1],
        "particles_outside": outside,
        "confined_particles_end": int(np.sum(np.bincount(sim.state.owner, weights=data.active.astype(float),
                                                          minlength=sim.n_particles)
                                              == np.diff(sim.state.first))),
        "max_carried_deficit": float(np.max(getattr(con, "deficit", np.zeros(1)) / a0)),
        "max_pressure": float(np.max(getattr(con, "pressure", np.zeros(1)))),
        "min_plastic_strain": float(sim.state.plastic_strain.min()),
        "max_plastic_strain": float(sim.state.plastic_strain.max()),
    }
    return {"summary": summary, "record": rec}


def _smooth(y: np.ndarray, w: int) -> np.ndarray:
    if w <= 1 or len(y) < w:
        return y
    return np.convolve(y, np.ones(w), mode="same") / np.convolve(np.ones_like(y), np.ones(w), mode="same")


def figures(case: str, results: dict[str, dict[str, Any]]) -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    colors = {"none": "k", "plastic": "tab:blue", "plastic_current": "tab:green", "pressure": "tab:red"}
    width = {"plastic_current": 3.5}
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for name, res in results.items():
        r = res["record"]
        t = np.array(r["t"])
        lw = width.get(name, 1.5)
        ax[0].plot(t, r["total"], color=colors[name], lw=lw, label=f"{name}: current area")
        ax[0].plot(t, r["total_free"], color=colors[name], lw=lw, ls="--", label=f"{name}: stress-free area")
        ax[1].plot(t, r["worst"], color=colors[name], lw=lw, label=name)
    ax[0].set(xlabel="time (s)", ylabel="total particle area / initial",
              title=f"Fig. 6, {results['none']['summary']['n_particles']} particles")
    ax[1].set(xlabel="time (s)", ylabel="smallest particle area / its initial")
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURES / f"area_loss_{case}.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, res in results.items():
        r = res["record"]
        ax.plot(r["density"], _smooth(np.array(r["stress"]), 5), color=colors[name], lw=width.get(name, 1.5),
                label=name)
    ax.set(xlabel="relative density (particle area / die area)", ylabel="axial stress on punch (Pa)",
           title=f"Compaction, {results['none']['summary']['n_particles']} particles")
    ax.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / f"compaction_{case}.png", dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=["poc", "small", "large", "all"], default="all")
    ap.add_argument("--steps", type=int, default=None, help="override the number of steps")
    ap.add_argument("--constraints", nargs="+", default=list(CONSTRAINTS), choices=list(CONSTRAINTS))
    ap.add_argument("--density", type=float, default=None,
                    help="override the nominal final relative density of small/large (figures get a suffix)")
    args = ap.parse_args()
    cases = ["poc", "small", "large"] if args.case == "all" else [args.case]
    for case in cases:
        tag = case
        if args.density is not None and case != "poc":
            CASES[case]["density"] = args.density
            tag = f"{case}_density{args.density:g}"
        results = {}
        for name in args.constraints:
            res = run(case, name, args.steps)
            results[name] = res
            print(json.dumps(res["summary"]), flush=True)
        if set(results) == set(CONSTRAINTS):
            figures(tag, results)
            FIGURES.mkdir(parents=True, exist_ok=True)
            (FIGURES / f"area_loss_{tag}.json").write_text(
                json.dumps({k: v["summary"] for k, v in results.items()}, indent=2) + "\n")


if __name__ == "__main__":
    main()
