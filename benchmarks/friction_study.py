"""The measurements of docs/friction.md (issue 12): global equilibrium with friction, Janssen's
wall-friction law, the density gradient, and the explicit scheme's contact jitter.

    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py equilibrium [--count 40]
    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py janssen [--count 40] [--aspects 0.5 1 2] \
        [--mus 0 0.1 0.3]
    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py profile   # from the janssen runs' final states
    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py gradient [--mus 0 0.3] [--mus-wall 0 0.3] \
        [--widths 80 40] [--layers 8 6 10] [--jobs 2]   # 1,000 particles, explicit scheme
    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py jitter [--mus 0 0.05 0.1] [--length-mixing 1 0.5]
    HEDGEHOG_THREADS=1 python benchmarks/friction_study.py switch [--grow-after 4] [--start CKPT]

Results go to benchmarks/results/friction_<name>.json, the figures to
docs/figures/friction_density_profile.png (``profile``) and friction_density_gradient.png
(``gradient``); run folders to /work/studies_runs (reused when
finished with the same config, benchmarks/studies.py).

Conventions (forces per unit depth, N/m; the history's ``F_<wall>_y`` is the force the
particles exert on the wall): punch force ``P = F_top_y``, bottom force ``B = -F_bottom_y``,
side walls' vertical (friction) force ``F_left_y + F_right_y``; global balance
``|F_top_y + F_bottom_y + F_left_y + F_right_y| / |F_top_y|``. Janssen in 2D with two rough
side walls: ``B / P = exp(-2 mu_wall K H / W)``, ``K`` the lateral over the axial stress,
``sigma_h = (|F_left_x| + |F_right_x|) / 2 / H`` over ``sigma_v = P / W`` (``K_mean`` uses
the mean axial stress ``(P + B) / 2 / W`` instead), ``H`` the punch height, ``W`` the width.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import studies as S

#: the density at which the Janssen table is read (the end of the compaction stage)
UNTIL = 0.78
#: the quasi-static tolerance (relative to f_ref = sigma_y A); the default 1e-6 costs tens of
#: thousands of evaluations per increment in the floppy packings before jamming
TOLERANCE = 1e-5


def die_case(
    count: int,
    aspect: float,
    mu: float,
    mu_wall: float,
    *,
    until: float = UNTIL,
    tolerance: float = TOLERANCE,
    seed: int = 1,
    grow_after: int = 0,
) -> dict[str, Any]:
    """die_1000 scaled to ``count`` particles and initial height/width ``aspect``, quasi-static,
    compacted to ``until`` only, with friction ``mu`` (particles) and ``mu_wall`` (every wall)."""
    doc = S.medium_die(count, aspect=aspect, seed=seed)
    doc["die"]["stages"] = [{"kind": "compact", "velocity": 0.01, "until_density": float(until)}]
    doc["friction"] = {"particle": float(mu), "wall": float(mu_wall), "stiffness_ratio": 0.5}
    doc["integrator"] = {**doc["integrator"], "tolerance": float(tolerance)}
    if grow_after:
        doc["integrator"]["grow_after"] = int(grow_after)
    doc["output"] = {"frame_period": 1_000_000, "history_period": 1, "formats": ["history"]}
    return doc


def case_name(count: int, aspect: float, mu: float, mu_wall: float, until: float = UNTIL,
              grow_after: int = 0, seed: int = 1) -> str:
    grow = f"_g{grow_after}" if grow_after else ""
    other = f"_s{seed}" if seed != 1 else ""
    return f"fric_n{count}_a{aspect:g}_mu{mu:g}_mw{mu_wall:g}_D{until:g}{grow}{other}"


def wall_analysis(run_dir: Path | str, width: float, mu_wall: float) -> dict[str, Any]:
    """Balance per increment and Janssen at the last increment of a die run (module docstring)."""
    h = S.history(run_dir)
    P = np.asarray(h["F_top_y"], float)
    B = -np.asarray(h["F_bottom_y"], float)
    side = np.asarray(h["F_left_y"], float) + np.asarray(h["F_right_y"], float)
    total = np.asarray(h["F_top_y"], float) + np.asarray(h["F_bottom_y"], float) + side
    out: dict[str, Any] = {"increments": len(P)}
    if len(P) == 0 or not P[-1] > 0:
        out["error"] = "no punch force"
        return out
    loaded = P > 0.01 * P[-1]
    imbalance = np.abs(total[loaded]) / np.abs(P[loaded])
    H = float(h["punch_position"][-1])
    lateral = 0.5 * (abs(float(h["F_left_x"][-1])) + abs(float(h["F_right_x"][-1]))) / H
    sv = float(P[-1]) / width
    sv_mean = 0.5 * (float(P[-1]) + float(B[-1])) / width
    K, K_mean = lateral / sv, lateral / sv_mean
    out.update(
        loaded_increments=int(loaded.sum()),
        max_imbalance=float(imbalance.max()),
        median_imbalance=float(np.median(imbalance)),
        density=float(h["relative_density"][-1]),
        axial_stress=float(h["axial_stress"][-1]),
        H=H,
        W=float(width),
        H_over_W=H / width,
        P=float(P[-1]),
        B=float(B[-1]),
        side_y=float(side[-1]),
        ratio=float(B[-1] / P[-1]),
        K=K,
        K_mean=K_mean,
        janssen=float(np.exp(-2.0 * mu_wall * K * H / width)),
        janssen_K_mean=float(np.exp(-2.0 * mu_wall * K_mean * H / width)),
        max_residual=float(np.nanmax(np.asarray(h["residual"], float))) if "residual" in h else None,
        max_cuts=int(np.nanmax(np.asarray(h["cuts"], float))) if "cuts" in h else None,
        total_iterations=int(np.nansum(np.asarray(h["iterations"], float))) if "iterations" in h else None,
    )
    # the last increments: how steady the ratio is where it is read
    tail = slice(max(0, len(P) - 10), len(P))
    out["ratio_last10"] = [
        float(b / p) if p > 0 else float("nan") for b, p in zip(B[tail], P[tail], strict=True)
    ]
    # the same quantities per increment, averaged over the last 10 (the ratio of a small compact
    # jumps as force chains form and break): B/P and Janssen with each increment's own K and H
    Hs = np.asarray(h["punch_position"], float)[tail]
    lat = 0.5 * (np.abs(np.asarray(h["F_left_x"], float)) + np.abs(np.asarray(h["F_right_x"], float)))[tail]
    with np.errstate(divide="ignore", invalid="ignore"):
        Ks = (lat / Hs) / (P[tail] / width)
        ratios = B[tail] / P[tail]
        jans = np.exp(-2.0 * mu_wall * Ks * Hs / width)
    out.update(
        ratio_mean10=float(np.mean(ratios)),
        ratio_std10=float(np.std(ratios)),
        K_mean10=float(np.mean(Ks)),
        janssen_mean10=float(np.mean(jans)),
        stress_min10=float(np.min(np.asarray(h["axial_stress"], float)[tail])),
        density_first10=float(np.asarray(h["relative_density"], float)[tail][0]),
    )
    return out


def run_die(
    count: int, aspect: float, mu: float, mu_wall: float, until: float = UNTIL, analyse_only: bool = False,
    grow_after: int = 0, seed: int = 1,
) -> dict[str, Any]:
    """Run (or reuse) one die case and analyse it; ``analyse_only``: read what its folder holds
    (a run stopped before ``until`` is analysed at its last recorded increment)."""
    import json

    doc = die_case(count, aspect, mu, mu_wall, until=until, grow_after=grow_after, seed=seed)
    name = case_name(count, aspect, mu, mu_wall, until, grow_after, seed)
    if analyse_only:
        rd = S.RUNS / name
        rec = {"name": name, "dir": str(rd), "reused": True}
        for f in ("run.json", "study_timing.json"):
            try:
                info = json.loads((rd / f).read_text())
            except (OSError, ValueError):
                continue
            if "is in use by another hedgehog run" in str(info.get("error")):
                continue  # a second process found the folder locked: not this run's record
            rec.setdefault("status", info.get("status"))
            for k in ("wall_time", "cpu_time", "load_before", "load_after", "started_utc", "error"):
                if k in info:
                    rec.setdefault(k, info[k])
    else:
        rec = S.run_case(name, doc)
    rec.update(count=count, aspect=aspect, mu=mu, mu_wall=mu_wall, until=until, tolerance=TOLERANCE,
               grow_after=grow_after, seed=seed)
    if Path(rec["dir"], "history.csv").exists():
        rec.update(wall_analysis(rec["dir"], doc["die"]["width"], mu_wall))
    if Path(rec["dir"], "checkpoint.npz").exists() and rec.get("status") != "running":
        try:
            dec = wall_decomposition(rec["dir"])
        except Exception as exc:  # a checkpoint being written: no decomposition
            dec = {"error": str(exc)}
        rec["walls_final"] = dec
    return rec


# -- 1. global equilibrium -------------------------------------------------------------------
def equilibrium(args: argparse.Namespace) -> None:
    rec = run_die(args.count, 1.0, 0.3, 0.2, analyse_only=args.analyse_only, grow_after=args.grow_after)
    print(
        f"equilibrium: max |sum F_y| / F_top = {rec.get('max_imbalance')}, "
        f"over {rec.get('loaded_increments')} "
        f"loaded increments",
        flush=True,
    )
    # the same measure in every run of the Janssen table with wall friction
    import json

    jp = S.RESULTS / "friction_janssen.json"
    rows = json.loads(jp.read_text()).get("rows", []) if jp.exists() else []
    janssen_rows = [
        {
            k: r.get(k)
            for k in (
                "name",
                "status",
                "mu",
                "mu_wall",
                "aspect",
                "density",
                "axial_stress",
                "loaded_increments",
                "max_imbalance",
                "median_imbalance",
                "max_residual",
            )
        }
        for r in rows
        if r.get("mu_wall", 0) > 0 and r.get("max_imbalance") is not None
    ]
    S.write_json(
        "friction_equilibrium" + (f"_g{args.grow_after}" if args.grow_after else ""),
        {"stamp": S.stamp(), "record": rec, "janssen_runs": janssen_rows, "command": " ".join(sys.argv)},
    )


# -- 2. Janssen --------------------------------------------------------------------------------
def janssen(args: argparse.Namespace) -> None:
    path = S.RESULTS / "friction_janssen.json"
    rows: list[dict[str, Any]] = []
    if path.exists():
        import json

        rows = json.loads(path.read_text()).get("rows", [])
    for aspect, mw, seed in itertools.product(args.aspects, args.mus, args.seeds):
        rec = run_die(args.count, aspect, args.mu, mw, analyse_only=args.analyse_only, seed=seed)
        rows = [r for r in rows if r.get("name") != rec["name"]] + [rec]
        print(
            f"  a={aspect:g} mu_wall={mw:g}: ratio {rec.get('ratio')}, janssen {rec.get('janssen')}, "
            f"K {rec.get('K')}, H/W {rec.get('H_over_W')}, imbalance {rec.get('max_imbalance')}",
            flush=True,
        )
        S.write_json(
            "friction_janssen",
            {
                "stamp": S.stamp(),
                "count": args.count,
                "mu": args.mu,
                "until": UNTIL,
                "tolerance": TOLERANCE,
                "rows": rows,
            },
        )


# -- 3. density profile ------------------------------------------------------------------------
def layer_profile(run_dir: Path | str, layers: int, *, previous: bool = False) -> dict[str, Any]:
    """Per-layer density of a run's final state: the particle area inside the layer (each polygon
    clipped to the layer) over the layer's area, ``layers`` equal slices between the bottom wall and
    the punch; ``density_by_centre`` counts each particle's whole area in the layer of its centre.
    ``previous``: the run's previous checkpoint (``checkpoint.prev.npz``) instead of the last."""
    from hedgehog import measures
    from hedgehog.io import checkpoint as ckpt

    _, sim, _, _ = ckpt.restore(ckpt.load(ckpt.find(run_dir, previous=previous)))
    y = sim.centers[:, 1]
    area = sim.area
    b = sim.boundary
    names = list(b.names)
    y0 = float(b.p0[names.index("bottom"), 1])
    H = float(measures.punch_position(sim))
    x = np.concatenate([b.p0[:, 0], b.p1[:, 0]])
    W = float(x.max() - x.min())
    edges = y0 + np.linspace(0.0, H, layers + 1)
    idx = np.clip(np.searchsorted(edges, y, side="right") - 1, 0, layers - 1)
    counts = [int((idx == k).sum()) for k in range(layers)]
    # each particle's polygon (its tips, counter-clockwise) clipped to every layer: exact areas
    tip = sim.geometry().tip
    first = sim.topology.first
    clipped = np.zeros(layers)
    for p in range(sim.n_particles):
        poly = tip[first[p] : first[p + 1]]
        for k in range(layers):
            clipped[k] += _slab_area(poly, edges[k], edges[k + 1])
    dens = [float(a / (W * H / layers)) for a in clipped]
    by_centre = [float(area[idx == k].sum() / (W * H / layers)) for k in range(layers)]
    return {
        "layers": layers,
        "H": H,
        "W": W,
        "density": dens,
        "particles": counts,
        "density_by_centre": by_centre,
        "mid_height": [float(0.5 * (edges[k] + edges[k + 1]) - y0) for k in range(layers)],
        "top_minus_bottom": dens[-1] - dens[0],
        "mean": float(area.sum() / (W * H)),
    }


def wall_decomposition(run_dir: Path | str) -> dict[str, Any]:
    """The side walls' vertical force of a run's final state split into its two parts: the spikes'
    axial forces ``f u`` (a spike meeting a wall at an angle pushes along its own axis) and the
    friction ``-F_t t = k_t xi t`` (``F_t = -k_t xi`` holds after a slip too, ``xi`` clamped), both as
    forces on the walls (N/m), with the punch force for scale; ``check`` is the sum's difference
    from the walls' recorded forces."""
    from hedgehog.io import checkpoint as ckpt

    _, sim, _, _ = ckpt.restore(ckpt.load(ckpt.find(run_dir)))
    st = sim.state
    b = sim.boundary
    names = list(b.names)
    g = sim.geometry()
    out: dict[str, Any] = {}
    k_t = sim.friction.k_t if sim.friction is not None else np.zeros(len(st.force))
    for name in names:
        k = names.index(name)
        on = st.wall == k
        d = b.p1[k] - b.p0[k]
        t = d / np.hypot(*d)
        axial = (st.force[on, None] * g.direction[on]).sum(axis=0)
        fric = (k_t[on, None] * st.xi[on, None] * t[None, :]).sum(axis=0)
        normal = st.force[on] * np.abs(g.direction[on] @ np.array([-t[1], t[0]]))
        mu_w = float(sim.friction.wall_mu[k]) if sim.friction is not None else 0.0
        slipping = np.isclose(np.abs(k_t[on] * st.xi[on]), mu_w * normal, rtol=1e-9) & (normal > 0)
        out[name] = {
            "mu_N": float(mu_w * normal.sum()),
            "abs_F_t": float(np.abs(k_t[on] * st.xi[on]).sum()),
            "slipping": int(slipping.sum()),
            "axial": axial.tolist(),
            "friction": fric.tolist(),
            "check": float(np.abs(axial + fric - b.force[k]).max()),
            "spikes": int(on.sum()),
        }
    out["side_y_axial"] = out["left"]["axial"][1] + out["right"]["axial"][1]
    out["side_y_friction"] = out["left"]["friction"][1] + out["right"]["friction"][1]
    out["punch"] = float(b.force[names.index("top")][1])
    out["side_spikes"] = out["left"]["spikes"] + out["right"]["spikes"]
    mun = out["left"]["mu_N"] + out["right"]["mu_N"]
    out["mobilised"] = (out["left"]["abs_F_t"] + out["right"]["abs_F_t"]) / mun if mun > 0 else float("nan")
    out["side_slipping"] = out["left"]["slipping"] + out["right"]["slipping"]
    absft = out["left"]["abs_F_t"] + out["right"]["abs_F_t"]
    # 1 where all the wall friction holds the compact up (-y on the walls), 0 where it cancels
    out["net_over_abs"] = -out["side_y_friction"] / absft if absft > 0 else float("nan")
    out["timestep"] = int(st.timestep)
    return out


def _clip(poly: np.ndarray, y: float, keep_above: bool) -> np.ndarray:
    """Sutherland-Hodgman: the part of polygon ``poly`` (K, 2) above (or below) the line ``y``."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina = (a[1] >= y) if keep_above else (a[1] <= y)
        inb = (b[1] >= y) if keep_above else (b[1] <= y)
        if ina:
            out.append(a)
        if ina != inb:
            t = (y - a[1]) / (b[1] - a[1])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 2))


def _slab_area(poly: np.ndarray, lo: float, hi: float) -> float:
    """Area (m^2) of the part of a simple polygon between the heights ``lo`` and ``hi``."""
    q = _clip(_clip(poly, lo, True), hi, False)
    if len(q) < 3:
        return 0.0
    x, y = q[:, 0], q[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def profile(args: argparse.Namespace) -> None:
    """Layer densities of the final states of the Janssen runs, ``mu_wall`` 0.3 against 0, for each
    aspect asked (the first is the figure's main panel)."""
    import json

    out: dict[str, Any] = {
        "stamp": S.stamp(),
        "count": args.count,
        "aspects": args.aspects,
        "mu": args.mu,
        "layers": args.layers,
        "cases": {},
    }
    for aspect in args.aspects:
        for mw in (0.0, 0.3):
            name = case_name(args.count, aspect, args.mu, mw)
            rd = S.RUNS / name
            if not (rd / "checkpoint.npz").exists():
                print(f"  {name}: not run (run janssen first)")
                continue
            try:
                status = json.loads((rd / "run.json").read_text()).get("status")
            except (OSError, ValueError):
                status = None
            c = {
                "name": name,
                "aspect": aspect,
                "mu_wall": mw,
                "status": status,
                **layer_profile(rd, args.layers),
            }
            out["cases"][f"a{aspect:g}_mw{mw:g}"] = c
            print(
                f"  H0/W={aspect:g} mu_wall={mw:g} ({status}, D {c['mean']:.3f}): layers "
                f"{np.round(c['density'], 3)}, top-bottom {c['top_minus_bottom']:+.3f}"
            )
    S.write_json("friction_profile", out)
    _figure(out)


def _figure(out: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    aspects = [a for a in out["aspects"] if any(c["aspect"] == a for c in out["cases"].values())]
    fig, axes = plt.subplots(1, len(aspects), figsize=(3.3 * len(aspects), 3.8), sharey=True, squeeze=False)
    for ax, aspect in zip(axes[0], aspects, strict=True):
        for c in out["cases"].values():
            if c["aspect"] != aspect:
                continue
            z = np.asarray(c["mid_height"]) / c["H"]
            extra = "" if c["status"] == "finished" else f", stopped at D {c['mean']:.3f}"
            ax.plot(
                c["density"],
                z,
                "o-",
                label=f"mu_wall = {c['mu_wall']:g}: top-bottom {c['top_minus_bottom']:+.3f}{extra}",
            )
        ax.set_xlabel("layer density")
        ax.set_title(f"H0/W = {aspect:g}", fontsize=9)
        ax.legend(fontsize=6, loc="best")
        ax.set_ylim(0.0, 1.0)
    axes[0][0].set_ylabel("height / compact height (punch at 1)")
    fig.suptitle(
        f"{out['count']} particles, mu = {out['mu']:g}, {out['layers']} layers, end of compaction", fontsize=9
    )
    fig.tight_layout()
    S.FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(S.FIGURES / "friction_density_profile.png", dpi=120)
    plt.close(fig)


# -- 3b. density gradient in the 1,000-particle explicit die -----------------------------------
#: the states the gradient is read at: the end of the first compaction stage and of the second
GRADIENT_DENSITIES = (0.80, 0.85)


def gradient_case(
    mu: float, mu_wall: float, width: float = 80.0, seed: int = 1, background: str = "die", walls: str = "all"
) -> dict[str, Any]:
    """examples/die_1000_explicit.toml, compaction only, in two stages (to ``D = 0.80``, then to
    ``0.85``; with ``checkpoint_period = 0`` the run's checkpoints are then the two stage ends:
    ``checkpoint.prev.npz`` at 0.80, ``checkpoint.npz`` at 0.85), die ``width`` (80 m: initial
    height/width ~1; 40 m: ~2, the same 1,000 particles), friction ``mu`` and ``mu_wall``;
    ``background`` ``"none"`` instead of the die's affine flow: the drag resists all motion;
    ``walls`` ``"sides"``: ``mu_wall`` on the left and right walls only (punch and bottom smooth)."""
    doc = S.load_document("die_1000_explicit.toml")
    doc["particles"]["seed"] = int(seed)
    doc["die"]["width"] = float(width)
    doc["die"]["stages"] = [
        {"kind": "compact", "velocity": 0.01, "until_density": float(d)} for d in GRADIENT_DENSITIES
    ]
    doc["friction"] = {"particle": float(mu), "wall": float(mu_wall), "stiffness_ratio": 0.5}
    if walls == "sides" and mu_wall > 0:
        doc["friction"].update(wall=0.0, walls={"left": float(mu_wall), "right": float(mu_wall)})
    doc["integrator"] = {**doc["integrator"], "background": background}
    doc["output"] = {"frame_period": 1_000_000, "history_period": 20, "checkpoint_period": 0,
                     "formats": ["history"]}
    return doc


def gradient_name(
    mu: float, mu_wall: float, width: float = 80.0, seed: int = 1, background: str = "die", walls: str = "all"
) -> str:
    bg = "" if background == "die" else f"_bg{background}"
    sides = "_sides" if walls == "sides" and mu_wall > 0 else ""
    return f"grad1000_w{width:g}_mu{mu:g}_mw{mu_wall:g}{sides}_s{seed}{bg}"


def _run_gradient(args: tuple[float, float, float, int, str, str]) -> dict[str, Any]:
    return S.run_case(gradient_name(*args), gradient_case(*args))


def fit_slope(z: np.ndarray, d: np.ndarray) -> dict[str, float]:
    """Least-squares line ``d = a + b z`` (``z`` height over the compact's height, 0 bottom, 1 punch):
    the slope ``b`` (density per compact height) and its standard error from the residuals."""
    z, d = np.asarray(z, float), np.asarray(d, float)
    n = len(z)
    zc = z - z.mean()
    sxx = float(zc @ zc)
    b = float(zc @ (d - d.mean()) / sxx)
    res = d - d.mean() - b * zc
    se = float(np.sqrt(res @ res / (n - 2) / sxx)) if n > 2 else float("nan")
    return {"slope": b, "se": se, "n": n}


def gradient_numbers(prof: dict[str, Any]) -> dict[str, Any]:
    """From :func:`layer_profile`: the wall layers (first, last) apart; on the interior layers the
    top-minus-bottom difference (last interior layer minus first) and the fitted slope."""
    d = np.asarray(prof["density"])
    z = np.asarray(prof["mid_height"]) / prof["H"]
    inner = slice(1, len(d) - 1)
    fit = fit_slope(z[inner], d[inner])
    return {
        "bottom_layer": float(d[0]),
        "punch_layer": float(d[-1]),
        "interior_mean": float(d[inner].mean()),
        "interior_top_minus_bottom": float(d[-2] - d[1]),
        "slope": fit["slope"],
        "slope_se": fit["se"],
    }


def force_ratio(run_dir: Path | str, density: float, width: float, window: int = 10) -> dict[str, float]:
    """Bottom over punch force ``B / P`` in history.csv at the first row with ``D >= density``: that
    row's and the mean (std) over the ``window`` rows ending there (the explicit scheme's forces
    fluctuate), with the side walls' vertical force over ``P`` (negative: the walls hold the compact
    up), the share of ``P`` the drag carries (``(P - B + F_side_y) / P``, 0 in equilibrium) and ``K``, the
    lateral over the axial stress at the punch."""
    h = S.history(run_dir)
    D = np.asarray(h["relative_density"], float)
    P = np.asarray(h["F_top_y"], float)
    B = -np.asarray(h["F_bottom_y"], float)
    side = np.asarray(h["F_left_y"], float) + np.asarray(h["F_right_y"], float)
    hits = np.flatnonzero(D >= density - 1e-9)
    k = int(hits[0]) if len(hits) else len(D) - 1
    sl = slice(max(0, k - window + 1), k + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = B[sl] / P[sl]
    H = float(h["punch_position"][k])
    lateral = 0.5 * (abs(float(h["F_left_x"][k])) + abs(float(h["F_right_x"][k]))) / H
    return {
        "row_density": float(D[k]),
        "step": int(h["step"][k]),
        "ratio": float(B[k] / P[k]),
        "ratio_mean": float(np.mean(r)),
        "ratio_std": float(np.std(r)),
        "side_over_P": float(side[k] / P[k]),
        # the particles' balance: P = B + (-side) + drag, the explicit scheme's drag carrying the rest
        "drag_over_P": float((P[k] - B[k] + side[k]) / P[k]),
        "axial_stress": float(h["axial_stress"][k]),
        "H": H,
        "K": float(lateral / (P[k] / width)) if P[k] > 0 else float("nan"),
    }


def gradient(args: argparse.Namespace) -> None:
    """Run (or read) the 1,000-particle explicit dies and measure the per-layer density profiles."""
    import json
    from concurrent.futures import ProcessPoolExecutor

    combos = [
        (mu, mw, w, sd, bg, wl)
        for wl in args.walls
        for bg in args.backgrounds
        for w in args.widths
        for sd in args.seeds
        for mu in args.mus
        for mw in args.mus_wall
    ]
    # without wall friction "all" and "sides" are the same run
    combos = list(dict.fromkeys((*c[:5], c[5] if c[1] > 0 else "all") for c in combos))
    if not args.analyse_only:
        if args.jobs > 1:
            with ProcessPoolExecutor(args.jobs) as ex:
                recs = list(ex.map(_run_gradient, combos))
        else:
            recs = [_run_gradient(c) for c in combos]
    else:
        combos = [c for c in combos if (S.RUNS / gradient_name(*c)).exists()]  # the runs made only
        recs = []
        for c in combos:
            rd = S.RUNS / gradient_name(*c)
            rec = {"name": rd.name, "dir": str(rd), "reused": True}
            try:
                rec.update(json.loads((rd / "study_timing.json").read_text()))
            except (OSError, ValueError):
                pass
            recs.append(rec)
    out: dict[str, Any] = {"stamp": S.stamp(), "command": " ".join(sys.argv), "layers": args.layers,
                           "densities": list(GRADIENT_DENSITIES), "cases": []}
    for (mu, mw, w, sd, bg, wl), rec in zip(combos, recs, strict=True):
        rd = Path(rec["dir"])
        try:
            status = json.loads((rd / "run.json").read_text()).get("status")
        except (OSError, ValueError):
            status = None
        case: dict[str, Any] = {
            "name": rec["name"], "mu": mu, "mu_wall": mw, "width": w, "seed": sd, "background": bg,
            "walls": wl if mw > 0 else "all", "status": status,
            **{k: rec.get(k) for k in ("wall_time", "cpu_time", "load_before", "load_after", "steps")},
            "reused": rec.get("reused"),
            "states": {},
        }
        for d, previous in zip(GRADIENT_DENSITIES, (True, False), strict=True):
            path = rd / ("checkpoint.prev.npz" if previous else "checkpoint.npz")
            if not path.exists():
                continue
            if status != "finished":
                # a run still going (or stopped): its last checkpoint is the end of the first stage
                # (D = 0.80) once that stage has ended, the only checkpoints being the stage ends
                if previous or status is None:
                    continue
                prof = layer_profile(rd, args.layers[0])
                if not abs(prof["mean"] - GRADIENT_DENSITIES[0]) < 2e-3:
                    continue
                d, previous = GRADIENT_DENSITIES[0], False
            st: dict[str, Any] = {"forces": force_ratio(rd, d, w), "profiles": {}}
            for n in args.layers:
                prof = layer_profile(rd, n, previous=previous)
                st["profiles"][str(n)] = {**prof, **gradient_numbers(prof)}
            st["mean"] = st["profiles"][str(args.layers[0])]["mean"]
            case["states"][f"{d:g}"] = st
            p = st["profiles"][str(args.layers[0])]
            print(
                f"  {rec['name']} D={d:g} (D {st['mean']:.3f}): B/P {st['forces']['ratio_mean']:.3f}; "
                f"{args.layers[0]} layers {np.round(p['density'], 3)}; interior top-bottom "
                + ", ".join(
                    f"{n}: {st['profiles'][str(n)]['interior_top_minus_bottom']:+.4f}" for n in args.layers
                )
                + "; slope "
                + ", ".join(
                    f"{n}: {st['profiles'][str(n)]['slope']:+.4f}+-{st['profiles'][str(n)]['slope_se']:.4f}"
                    for n in args.layers
                ),
                flush=True,
            )
        out["cases"].append(case)
    out["pairs"] = gradient_pairs(out["cases"], args.layers)
    for pr in out["pairs"]:
        p = pr["profiles"][str(args.layers[0])]
        print(
            f"  pair width {pr['width']:g} mu {pr['mu']:g} seed {pr['seed']} D={pr['density']}: mu_wall "
            f"{pr['mu_wall']:g} - 0 per layer {np.round(p['difference'], 4)}; interior slope "
            + ", ".join(
                f"{n}: {pr['profiles'][str(n)]['slope']:+.4f}+-{pr['profiles'][str(n)]['slope_se']:.4f}"
                for n in args.layers
            )
            + f"; B/P {pr['ratio_0']:.3f} -> {pr['ratio']:.3f}",
            flush=True,
        )
    S.write_json("friction_gradient", out)
    _gradient_figure(out)


def gradient_pairs(cases: list[dict[str, Any]], layers: list[int]) -> list[dict[str, Any]]:
    """Each case with wall friction against the case without it of the same particle friction, die
    and seed (the same initial packing, scheme, drag and background): the per-layer difference of
    the densities, its interior top-minus-bottom and its fitted slope (wall layers excluded), and the
    wall layers' top-minus-bottom (the layer at the punch minus the layer on the bottom)."""
    rows = []
    for c in cases:
        if c["mu_wall"] == 0:
            continue
        same = ("mu", "width", "seed", "background")
        ref = next((r for r in cases if r["mu_wall"] == 0 and all(r[k] == c[k] for k in same)), None)
        if ref is None:
            continue
        for d, st in c["states"].items():
            st0 = ref["states"].get(d)
            if st0 is None:
                continue
            row: dict[str, Any] = {
                "mu": c["mu"], "mu_wall": c["mu_wall"], "width": c["width"], "seed": c["seed"],
                "background": c["background"], "walls": c["walls"], "density": d,
                "ratio": st["forces"]["ratio_mean"], "ratio_0": st0["forces"]["ratio_mean"], "profiles": {},
            }
            for n in layers:
                a, b = st["profiles"][str(n)], st0["profiles"][str(n)]
                diff = np.asarray(a["density"]) - np.asarray(b["density"])
                z = np.asarray(a["mid_height"]) / a["H"]
                fit = fit_slope(z[1:-1], diff[1:-1])
                row["profiles"][str(n)] = {
                    "difference": diff.tolist(),
                    "mid_height_over_H": z.tolist(),
                    "interior_top_minus_bottom": float(diff[-2] - diff[1]),
                    "wall_layers_top_minus_bottom": float(diff[-1] - diff[0]),
                    "slope": fit["slope"],
                    "slope_se": fit["se"],
                }
            rows.append(row)
    return rows


def _case_label(c: dict[str, Any]) -> str:
    walls = " (side walls only)" if c.get("walls") == "sides" else ""
    return f"mu {c['mu']:g}, mu_wall {c['mu_wall']:g}{walls}, seed {c['seed']}"


def _gradient_figure(out: dict[str, Any]) -> None:
    """Top row: the per-layer density at ``D = 0.85`` of every case, one panel per die width; bottom
    row: the per-layer difference of each case with wall friction from its partner without."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = str(out["layers"][0])
    widths = sorted({c["width"] for c in out["cases"] if c["states"]}, reverse=True)
    if not widths:
        return
    fig, axes = plt.subplots(
        2, len(widths), figsize=(6.0 * len(widths), 11.0), sharey=True, squeeze=False
    )
    for col, w in enumerate(widths):
        ax = axes[0][col]
        for k, c in enumerate(c for c in out["cases"] if c["width"] == w and "0.85" in c["states"]):
            st = c["states"]["0.85"]
            p = st["profiles"][n]
            z = np.asarray(p["mid_height"]) / p["H"]
            ax.plot(
                p["density"], z, ("o-" if c["mu"] == 0 else "s--"), color=f"C{k}", ms=4,
                label=(f"{_case_label(c)}: B/P {st['forces']['ratio_mean']:.2f}, interior slope "
                       f"{p['slope']:+.3f} +- {p['slope_se']:.3f}"),
            )
        hw = np.mean([c["states"]["0.85"]["profiles"][n]["H"] / w for c in out["cases"]
                      if c["width"] == w and "0.85" in c["states"]])
        ax.set_title(f"die width {w:g} m, 1,000 particles, D = 0.85 (H/W {hw:.2f})", fontsize=9)
        ax.set_xlabel("layer density (particle area in the layer / layer area)")
        ax.set_ylim(0.0, 1.0)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.13))
        ax.grid(alpha=0.3)
        ax = axes[1][col]
        for k, pr in enumerate(r for r in out.get("pairs", []) if r["density"] == "0.85" and r["width"] == w):
            p = pr["profiles"][n]
            ax.plot(
                p["difference"], p["mid_height_over_H"], "o-" if pr["mu"] == 0 else "s--",
                ms=4, color=f"C{k}",
                label=(f"{_case_label(pr)}: B/P {pr['ratio_0']:.2f} -> {pr['ratio']:.2f}; interior slope "
                       f"{p['slope']:+.4f} +- {p['slope_se']:.4f}"),
            )
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_title(f"die width {w:g} m: with wall friction minus without (same packing)", fontsize=9)
        ax.set_xlabel("layer density difference")
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.13))
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("layer mid-height / compact height (punch at 1)")
    fig.suptitle(
        f"Explicit overdamped scheme (Lambda 2, the die's affine background), {n} equal layers; slopes "
        "fitted on the interior layers (the layers on the bottom and at the punch excluded)",
        fontsize=8,
    )
    fig.tight_layout()
    S.FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(S.FIGURES / "friction_density_gradient.png", dpi=110)
    plt.close(fig)


# -- 4. jitter -----------------------------------------------------------------------------------
def jitter_counts(forces: np.ndarray, window: int) -> dict[str, Any]:
    """``forces`` (steps, S) per-spike axial forces. A *drop* is a step ``k`` where a spike's force
    was > 0 at ``k-1``, is 0 at ``k`` and is > 0 again within ``window`` steps after ``k`` (the
    zero run lasting at most ``window`` steps); a contact-step is a (step, spike) with force > 0.
    Returns the drops over the contact-steps, and the zero runs of any length for comparison."""
    on = forces > 0.0
    n_steps, n_spikes = on.shape
    drops = 0
    openings = 0
    for s in range(n_spikes):
        col = on[:, s]
        k = 1
        while k < n_steps:
            if col[k - 1] and not col[k]:
                openings += 1
                j = k
                while j < n_steps and not col[j]:
                    j += 1
                if j < n_steps and j - k <= window:
                    drops += 1
                k = j
            else:
                k += 1
    contact_steps = int(on.sum())
    return {
        "window": window,
        "drops": drops,
        "openings": openings,
        "contact_steps": contact_steps,
        "fraction": drops / contact_steps if contact_steps else float("nan"),
        "openings_fraction": openings / contact_steps if contact_steps else float("nan"),
    }


def increment_counts(forces: np.ndarray, f_y: np.ndarray) -> dict[str, Any]:
    """The force increments of the contact-steps (a spike with force > 0 at both ``k-1`` and ``k``):
    the fraction with ``|f_k - f_{k-1}| > 0.1 f_y`` (``f_y = sigma_y A``, a tenth of a yield force: the
    paper's jitter as docs/model.md §5 measures it), and the fraction of *reversals*: the increment
    changes sign from one step to the next with both increments above ``0.01 f_y`` (a force that
    oscillates rather than follows the load)."""
    on = forces > 0.0
    d = np.diff(forces, axis=0) / f_y[None, :]
    both = on[1:] & on[:-1]
    big = both & (np.abs(d) > 0.1)
    rev = both[1:] & both[:-1] & (d[1:] * d[:-1] < 0) & (np.abs(d[1:]) > 0.01) & (np.abs(d[:-1]) > 0.01)
    n = int(both.sum())
    return {
        "contact_steps": n,
        "big_increment_fraction": float(big.sum() / n) if n else float("nan"),
        "reversal_fraction": float(rev.sum() / max(1, int((both[1:] & both[:-1]).sum()))),
    }


def jitter_case(
    mu: float, windows: tuple[int, ...] = (1, 3, 10), kappa: float | None = None, seed: int | None = None,
    length_mixing: float = 1.0,
) -> dict[str, Any]:
    from hedgehog.config import parse_config
    from hedgehog.runner.build import build_simulation
    from hedgehog.stages import StageController

    doc = S.load_document("paper_poc.toml")
    doc = S.with_overrides(doc, {"friction.particle": mu, "friction.wall": mu})
    if kappa is not None:
        doc["integrator"]["kappa"] = float(kappa)
    if seed is not None:
        doc["particles"]["seed"] = int(seed)
    if length_mixing != 1.0:
        doc["integrator"]["length_mixing"] = float(length_mixing)
    doc["die"]["stages"] = [doc["die"]["stages"][0]]  # the compaction only
    cfg = parse_config(doc, source=f"friction jitter mu={mu}")
    sim = build_simulation(cfg)
    controller = StageController(cfg.die.stages)
    controller.start(sim)
    rows: list[np.ndarray] = []
    load0, t0, c0 = S._loadavg(), time.perf_counter(), time.process_time()
    for _ in range(controller.max_steps):
        sim.step()
        done = controller(sim)
        rows.append(np.array(sim.spike_force, copy=True))
        if done or controller.finished:
            break
    forces = np.array(rows)
    rec: dict[str, Any] = {
        "mu": mu,
        "mu_wall": mu,
        "kappa": doc["integrator"].get("kappa"),
        "length_mixing": float(length_mixing),
        "seed": doc["particles"]["seed"],
        "steps": len(rows),
        "final_density": None,
        "wall_time": time.perf_counter() - t0,
        "cpu_time": time.process_time() - c0,
        "load_before": load0,
        "load_after": S._loadavg(),
    }
    from hedgehog import measures

    try:
        rec["final_density"] = float(measures.relative_density(sim))
    except Exception:
        pass
    # the loaded part only: from the first step where any spike touches
    rec["counts"] = [jitter_counts(forces, w) for w in windows]
    from hedgehog.simulation import _per_spike

    f_y = _per_spike(sim.groups, sim.topology, "yield_stress") * sim.topology.cross_section
    rec["increments"] = increment_counts(forces, f_y)
    print(
        f"  seed={rec['seed']} kappa={rec['kappa']} mu={mu:g} length_mixing={length_mixing:g}: "
        f"{len(rows)} steps, "
        + ", ".join(f"window {c['window']}: {c['fraction']:.2e}" for c in rec["counts"])
        + f", |df|>0.1 f_y {rec['increments']['big_increment_fraction']:.4f}, reversals "
        f"{rec['increments']['reversal_fraction']:.4f}",
        flush=True,
    )
    return rec


def _jitter_summary(cases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (kappa, mu, length_mixing): the mean and range over the seeds of the three jitter fractions."""
    rows = []
    keys = sorted({(c["kappa"], c["mu"], c.get("length_mixing", 1.0)) for c in cases})
    for k, mu, alpha in keys:
        cs = [c for c in cases if (c["kappa"], c["mu"], c.get("length_mixing", 1.0)) == (k, mu, alpha)]
        row: dict[str, Any] = {"kappa": k, "mu": mu, "length_mixing": alpha, "seeds": [c["seed"] for c in cs]}
        for key, get in (
            ("drop_fraction", lambda c: c["counts"][1]["fraction"]),
            ("big_increment_fraction", lambda c: c["increments"]["big_increment_fraction"]),
            ("reversal_fraction", lambda c: c["increments"]["reversal_fraction"]),
        ):
            v = np.array([get(c) for c in cs])
            row[key] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
        rows.append(row)
    return rows


def jitter(args: argparse.Namespace) -> None:
    out = {
        "stamp": S.stamp(),
        "config": "examples/paper_poc.toml (compaction stage only; integrator.kappa as listed)",
        "definition": jitter_counts.__doc__,
        "cases": [
            jitter_case(mu, kappa=k, seed=sd, length_mixing=a)
            for sd in args.seeds for k in args.kappas for mu in args.mus for a in args.length_mixing
        ],
    }
    out["summary"] = _jitter_summary(out["cases"])
    S.write_json("friction_jitter" if args.length_mixing == [1.0] else "friction_jitter_mixing", out)


# -- 5. exact restart with friction ---------------------------------------------------------------
def restart_case(doc: dict[str, Any], first: int, second: int, label: str) -> dict[str, Any]:
    """Run ``first`` steps, save a checkpoint, run ``second`` more; restore the checkpoint into a fresh
    simulation, run ``second`` steps; compare every state array bit for bit."""
    import tempfile

    from hedgehog.config import parse_config
    from hedgehog.io import checkpoint as ckpt
    from hedgehog.runner.build import build_simulation
    from hedgehog.stages import StageController

    cfg = parse_config(doc, source=f"friction restart {label}")
    sim = build_simulation(cfg)
    controller = StageController(cfg.die.stages)
    controller.start(sim)
    sim.run(first, [controller])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "checkpoint.npz"
        ckpt.save(path, sim, controller, config=cfg)
        sim.run(second, [controller])
        _, sim2, controller2, _ = ckpt.restore(ckpt.load(path))
    sim2.run(second, [controller2])
    a, b = sim.state, sim2.state
    names = ["center", "rotation", "length", "plastic_strain", "force", "xi", "partner", "wall"]
    same = {n: bool(np.array_equal(getattr(a, n), getattr(b, n))) for n in names}
    same["friction_work"] = a.friction_work == b.friction_work
    same["wall_force"] = bool(np.array_equal(sim.boundary.force, sim2.boundary.force))
    rec = {
        "label": label,
        "first": first,
        "second": second,
        "timestep": int(a.timestep),
        "bound_with_xi": int(np.count_nonzero(a.xi)),
        "friction_work": float(a.friction_work),
        "identical": same,
        "all_identical": all(same.values()),
    }
    print(
        f"  restart {label}: {'bit-identical' if rec['all_identical'] else same} "
        f"({rec['bound_with_xi']} spikes with xi != 0)",
        flush=True,
    )
    return rec


def restart(args: argparse.Namespace) -> None:
    poc = S.with_overrides(
        S.load_document("paper_poc.toml"), {"friction.particle": 0.3, "friction.wall": 0.2}
    )
    qs = die_case(20, 1.0, 0.3, 0.2, until=0.7)
    out = {
        "stamp": S.stamp(),
        "cases": [
            restart_case(poc, 6000, 3000, "paper_poc explicit, mu 0.3, mu_wall 0.2"),
            restart_case(qs, 12, 6, "20 particles quasi-static, mu 0.3, mu_wall 0.2"),
        ],
    }
    S.write_json("friction_restart", out)


# -- the tables of docs/friction.md ------------------------------------------------------------
def tables(args: argparse.Namespace) -> None:
    """Print the Markdown tables of docs/friction.md from the results JSON files."""
    import json

    def load(name: str) -> dict[str, Any] | None:
        p = S.RESULTS / f"friction_{name}.json"
        return json.loads(p.read_text()) if p.exists() else None

    eq = load("equilibrium")
    if eq:
        r = eq["record"]
        print(
            f"equilibrium ({eq['stamp']}): {r.get('count')} particles, mu {r.get('mu')}, "
            f"mu_wall {r.get('mu_wall')}, "
            f"D {r.get('density')}, {r.get('loaded_increments')} loaded increments, max imbalance "
            f"{r.get('max_imbalance'):.2e}, median {r.get('median_imbalance'):.2e}, cpu {r.get('cpu_time')}, "
            f"wall {r.get('wall_time')}, load {r.get('load_before')} -> {r.get('load_after')}\n"
        )
    ja = load("janssen")
    if ja:
        print(f"Janssen ({ja['stamp']}):\n")
        print(
            "| N | seed | H0/W | mu_wall | D | sigma_a (Pa) | H/W | K | B/P | Janssen | Janssen, K_mean | "
            "last 10: B/P mean (std) | last 10: Janssen | max imbalance | CPU s (wall s) |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        walls = []
        rows = sorted(ja["rows"],
                      key=lambda r: (r.get("count", 40), r["aspect"], r["mu_wall"], r.get("seed", 1)))
        for r in rows:
            head = f"| {r.get('count', 40)} | {r.get('seed', 1)} | {r['aspect']:g} | {r['mu_wall']:g} |"
            if "ratio" not in r:
                print(f"{head} {r.get('status')} | | | | | | | | | |")
                continue
            cpu = r.get("cpu_time")
            done = "" if r.get("status") == "finished" else f" ({r.get('status')})"
            print(
                f"{head} {r['density']:.3f}{done} | "
                f"{r['axial_stress']:.2f} | "
                f"{r['H_over_W']:.2f} | {r['K']:.2f} | **{r['ratio']:.3f}** | {r['janssen']:.3f} | "
                f"{r['janssen_K_mean']:.3f} | {r['ratio_mean10']:.3f} ({r['ratio_std10']:.3f}) | "
                f"{r['janssen_mean10']:.3f} | {r['max_imbalance']:.1e} | "
                + (f"{cpu:.0f} ({r['wall_time']:.0f}) |" if cpu is not None else "- |")
            )
            w = r.get("walls_final")
            if w and "error" not in w:
                walls.append(
                    f"| {r['aspect']:g} | {r['mu_wall']:g} | "
                    f"{w['side_spikes']} ({w['side_slipping']} slipping) | "
                    f"{w['side_y_axial'] / w['punch']:+.3f} | {w['side_y_friction'] / w['punch']:+.3f} | "
                    f"{w['mobilised']:.2f} | {w.get('net_over_abs', float('nan')):+.2f} |"
                )
        print("\nside walls at the final state:\n")
        print(
            "| H0/W | mu_wall | spikes on the side walls | axial part of side F_y / P | friction part / P | "
            "sum abs(F_t) / sum mu N | -(friction part) / sum abs(F_t) |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- |")
        print("\n".join(walls))
        print()
    pr = load("profile")
    if pr:
        print(f"profile ({pr['stamp']}):\n")
        for k, c in pr["cases"].items():
            print(
                f"{k} ({c.get('status')}): "
                + ", ".join(f"{x:.3f}" for x in c["density"])
                + f" (bottom to top; particles "
                f"{c['particles']}); top - bottom {c['top_minus_bottom']:+.3f}; mean {c['mean']:.3f}"
            )
        print()
    gr = load("gradient")
    if gr:
        _gradient_tables(gr)
    ji = load("jitter")
    if ji:
        print(f"jitter ({ji['stamp']}):\n")
        print("| kappa | mu = mu_wall | drop and back (window 3) | abs(df) > 0.1 f_y | reversals |")
        print("| --- | --- | --- | --- | --- |")
        for r in ji["summary"]:
            cells = [
                f"{r[k]['mean']:.1e} ({r[k]['min']:.1e}-{r[k]['max']:.1e})"
                for k in ("drop_fraction", "big_increment_fraction", "reversal_fraction")
            ]
            print(f"| {r['kappa']:g} | {r['mu']:g} | " + " | ".join(cells) + " |")
        cpu = sum(c["cpu_time"] for c in ji["cases"])
        print(f"\n{len(ji['cases'])} runs, {cpu:.0f} s CPU\n")
    rs = load("restart")
    if rs:
        for c in rs["cases"]:
            print(f"restart {c['label']}: {c['all_identical']} ({c['bound_with_xi']} spikes with xi != 0)")


def _sides(c: dict[str, Any]) -> str:
    return " (sides)" if c.get("walls") == "sides" else ""


def _gradient_tables(gr: dict[str, Any]) -> None:
    """The two Markdown tables of docs/friction.md section 3 from friction_gradient.json."""
    ns = [str(n) for n in gr["layers"]]
    print(f"gradient ({gr['stamp']}):\n")
    print(
        "| W (m) | seed | mu | mu_wall | D | B/P | side F_y / P | drag / P | bottom layer "
        f"| punch layer | interior mean | interior top - bottom ({', '.join(ns)} layers) "
        f"| interior slope +- s.e. ({', '.join(ns)} layers) | CPU s (wall s) |"
    )
    print("| --- " * 14 + "|")
    for c in gr["cases"]:
        for d, st in c["states"].items():
            f = st["forces"]
            p = st["profiles"]
            cpu = c.get("cpu_time")
            print(
                f"| {c['width']:g} | {c['seed']} | {c['mu']:g} | {c['mu_wall']:g}{_sides(c)} | "
                f"{st['mean']:.3f} | "
                f"{f['ratio_mean']:.3f} ({f['ratio_std']:.3f}) | {f['side_over_P']:+.3f} | "
                f"{f['drag_over_P']:+.3f} | {p[ns[0]]['bottom_layer']:.3f} | {p[ns[0]]['punch_layer']:.3f} | "
                f"{p[ns[0]]['interior_mean']:.3f} | "
                + " / ".join(f"{p[n]['interior_top_minus_bottom']:+.4f}" for n in ns)
                + " | "
                + " / ".join(f"{p[n]['slope']:+.4f} +- {p[n]['slope_se']:.4f}" for n in ns)
                + " | "
                + (f"{cpu:.0f} ({c['wall_time']:.0f})" if cpu is not None and d == "0.85" else "")
                + " |"
            )
    print("\nwall friction minus none, same packing (per layer, interior):\n")
    print(
        f"| W (m) | seed | mu | mu_wall | D | B/P without -> with | difference per layer "
        f"({ns[0]} layers, bottom to top) | interior top - bottom ({', '.join(ns)}) "
        f"| interior slope +- s.e. ({', '.join(ns)}) | punch layer - bottom layer ({', '.join(ns)}) |"
    )
    print("| --- " * 10 + "|")
    for r in gr.get("pairs", []):
        p = r["profiles"]
        print(
            f"| {r['width']:g} | {r['seed']} | {r['mu']:g} | {r['mu_wall']:g}{_sides(r)} | {r['density']} | "
            f"{r['ratio_0']:.3f} -> {r['ratio']:.3f} | "
            + ", ".join(f"{x:+.3f}" for x in p[ns[0]]["difference"])
            + " | "
            + " / ".join(f"{p[n]['interior_top_minus_bottom']:+.4f}" for n in ns)
            + " | "
            + " / ".join(f"{p[n]['slope']:+.4f} +- {p[n]['slope_se']:.4f}" for n in ns)
            + " | "
            + " / ".join(f"{p[n]['wall_layers_top_minus_bottom']:+.4f}" for n in ns)
            + " |"
        )
    print()


# -- friction switched on in a jammed frictionless equilibrium (docs/quasistatic.md 4.5.5) -------
def switch(args: argparse.Namespace) -> None:
    """Restore a frictionless quasi-static die (default: the Janssen table's square die at the end
    of its compaction, jammed) with friction on (``xi = 0`` there) and compact on, per increment
    recording the density, the punch force, the wall balance, the evaluations and cuts; the state
    after every increment goes to ``--work``/switch.npz, from which ``--start`` continues."""
    import hedgehog.io.checkpoint as ckm
    from hedgehog import measures
    from hedgehog.config import parse_config
    from hedgehog.integrators.quasistatic import ConvergenceError
    from hedgehog.runner import build_simulation

    doc = die_case(40, 1.0, args.mu, args.mu_wall, until=args.until)
    doc["integrator"].update(max_iterations=args.max_iterations, max_cuts=args.max_cuts,
                             grow_after=args.grow_after, background=args.background,
                             newton_step=args.newton_step)
    source = Path(args.start or S.RUNS / case_name(40, 1.0, 0.0, 0.0) / "checkpoint.npz")
    sim = S.restore_state(source, build_simulation(parse_config(doc, source="friction_study switch")))
    names = list(sim.walls.names)
    top = names.index("top")
    sim.boundary.velocity[top] = (0.0, -doc["die"]["stages"][0]["velocity"])  # the stored run had stopped it
    args.work.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    error = None
    c0 = time.process_time()
    while measures.relative_density(sim) < args.until and time.process_time() - c0 < args.cpu_budget:
        c = time.process_time()
        try:
            sim.step()
        except ConvergenceError as exc:
            error = str(exc)
            print(error, flush=True)
            break
        inc = sim.last_increment
        wf = sim.wall_force
        row = {"step": sim.state.timestep, "D": measures.relative_density(sim), "F_top": float(wf[top, 1]),
               "imbalance": float(abs(wf[:, 1].sum()) / abs(wf[top, 1])), "evaluations": inc.iterations,
               "cuts": inc.cuts, "dt": inc.dt, "cpu_s": time.process_time() - c}
        rows.append(row)
        ckm.save(args.work / "switch.npz", sim)
        print(" ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
              flush=True)
    name = f"friction_switch_mu{args.mu:g}_mw{args.mu_wall:g}_g{args.grow_after}" + (
        "" if args.start is None else f"_from_{Path(args.start).parent.name}_{args.background}") + (
        "" if args.newton_step == "shifted" else f"_{args.newton_step}")
    S.write_json(name, {"stamp": S.stamp(), "source": str(source), "integrator": doc["integrator"],
                        "rows": rows, "error": error, "command": " ".join(sys.argv)})


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    e = sub.add_parser("equilibrium")
    e.add_argument("--count", type=int, default=40)
    e.add_argument("--analyse-only", action="store_true", help="run nothing: analyse the run folder as it is")
    e.add_argument("--grow-after", type=int, default=0, help="integrator.grow_after")
    j = sub.add_parser("janssen")
    j.add_argument("--count", type=int, default=40)
    j.add_argument("--mu", type=float, default=0.0)
    j.add_argument("--aspects", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    j.add_argument("--mus", type=float, nargs="+", default=[0.0, 0.1, 0.3])
    j.add_argument("--seeds", type=int, nargs="+", default=[1], help="particles.seed of the packing")
    j.add_argument(
        "--analyse-only",
        action="store_true",
        help="run nothing: analyse the run folders as they are (a stopped run at its last increment)",
    )
    pr = sub.add_parser("profile")
    pr.add_argument("--count", type=int, default=40)
    pr.add_argument("--mu", type=float, default=0.0)
    pr.add_argument("--aspects", type=float, nargs="+", default=[2.0, 1.0, 0.5])
    pr.add_argument("--layers", type=int, default=4)
    ji = sub.add_parser("jitter")
    ji.add_argument("--mus", type=float, nargs="+", default=[0.0, 0.05, 0.1])
    ji.add_argument(
        "--kappas",
        type=float,
        nargs="+",
        default=[0.25, 0.5, 1.0],
        help="integrator.kappa (paper_poc.toml: 0.25)",
    )
    ji.add_argument("--seeds", type=int, nargs="+", default=[7, 8, 9], help="particles.seed (paper_poc: 7)")
    ji.add_argument("--length-mixing", type=float, nargs="+", default=[1.0],
                    help="integrator.length_mixing (1: the paper's frozen step); other than [1] writes "
                         "friction_jitter_mixing.json")
    gr = sub.add_parser("gradient", help="the density gradient in the 1,000-particle explicit die")
    gr.add_argument("--mus", type=float, nargs="+", default=[0.0], help="friction.particle")
    gr.add_argument("--mus-wall", type=float, nargs="+", default=[0.0, 0.3], help="friction.wall")
    gr.add_argument("--widths", type=float, nargs="+", default=[80.0], help="die.width (m); 40: H0/W ~2")
    gr.add_argument("--seeds", type=int, nargs="+", default=[1])
    gr.add_argument("--walls", nargs="+", default=["all"], choices=["all", "sides"],
                    help="which walls get mu_wall: all four, or the side walls only")
    gr.add_argument("--backgrounds", nargs="+", default=["die"], choices=["die", "none"],
                    help="integrator.background (die_1000_explicit: die)")
    gr.add_argument("--layers", type=int, nargs="+", default=[8, 6, 10], help="the first is the figure's")
    gr.add_argument("--jobs", type=int, default=1, help="runs in parallel (processes)")
    gr.add_argument("--analyse-only", action="store_true", help="run nothing: read the run folders")
    sub.add_parser("restart")
    sw = sub.add_parser("switch", help="friction switched on in a jammed frictionless equilibrium")
    sw.add_argument("--mu", type=float, default=0.3)
    sw.add_argument("--mu-wall", type=float, default=0.2)
    sw.add_argument("--until", type=float, default=0.85)
    sw.add_argument("--grow-after", type=int, default=0, help="integrator.grow_after")
    sw.add_argument("--max-iterations", type=int, default=20_000)
    sw.add_argument("--max-cuts", type=int, default=4)
    sw.add_argument("--background", default="die", choices=["die", "none"], help="integrator.background")
    sw.add_argument("--newton-step", default="shifted", choices=["shifted", "lm"],
                    help="integrator.newton_step")
    sw.add_argument("--cpu-budget", type=float, default=3600.0, help="s of CPU before it stops")
    sw.add_argument("--start", help="a checkpoint to start from (default: the frictionless square die)")
    sw.add_argument("--work", type=Path, default=Path("/tmp/friction_switch"), help="per-increment state")
    sub.add_parser("tables")
    args = p.parse_args(argv)
    {
        "tables": tables,
        "restart": restart,
        "equilibrium": equilibrium,
        "janssen": janssen,
        "profile": profile,
        "gradient": gradient,
        "jitter": jitter,
        "switch": switch,
    }[args.what](args)


if __name__ == "__main__":
    main()
