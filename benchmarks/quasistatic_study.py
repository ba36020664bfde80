"""The documented measurements of the quasi-static integrator (issue 11, docs/quasistatic.md).

Subcommands (each writes ``benchmarks/results/quasistatic_<name>.json``; runs go to
``/work/studies_runs/qs_*`` and are reused when finished with the same config)::

    python benchmarks/quasistatic_study.py poc        # paper_poc_qs balance + the Lambda table
    python benchmarks/quasistatic_study.py dt         # increment convergence on a medium die
    python benchmarks/quasistatic_study.py params     # artificial parameters (background, tol, ...)
    python benchmarks/quasistatic_study.py explicit   # the explicit scheme on the medium die
    python benchmarks/quasistatic_study.py seeds      # other packings of the medium die
    python benchmarks/quasistatic_study.py ensemble   # every seed at every dt: the increment's effect
    python benchmarks/quasistatic_study.py retry      # paper_poc_qs's failing increment, other settings
    python benchmarks/quasistatic_study.py die1000    # balance of a die_1000 run folder (read only)
    python benchmarks/quasistatic_study.py figures    # docs/figures/quasistatic_*.png
    python benchmarks/quasistatic_study.py tables     # the Markdown tables of docs/quasistatic.md

Every run is single-threaded (``HEDGEHOG_THREADS=1``); timings carry the load average of the
machine (:func:`studies.stamp`). Units: lengths m, forces per unit depth N/m, stresses Pa,
times s.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("HEDGEHOG_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import studies

#: medium die: examples/die_1000.toml scaled to this many particles
MEDIUM = int(os.environ.get("QS_MEDIUM", "100"))
#: the medium die is compacted to this density (no hold, no unload: the loading curve only)
MEDIUM_DENSITY = 0.85
DENSITIES = (0.75, 0.8, 0.825, 0.845)
LAMBDAS = (1.0, 0.25, 0.0625)
#: density windows of the mean axial stress: less sensitive than a point to one rearrangement
WINDOWS = ((0.75, 0.8), (0.8, 0.85))


def _add_distances(row: dict, ref: tuple) -> None:
    """``row["distance"]`` from the reference's jammed range, ``row["distance_full"]`` over the whole
    loading branch, the loose packing included (where the explicit stress is all drag)."""
    curve = studies.loading_curve(row["dir"])
    row["distance"] = studies.curve_distance(curve, ref)
    row["distance_full"] = studies.curve_distance(curve, ref, lo=float(ref[0][0]))


def window_means(run_dir: Path | str) -> list[float]:
    """Mean axial stress (Pa) of the loading branch over each of :data:`WINDOWS` (NaN if not covered)."""
    d, s = studies.loading_curve(run_dir)
    out = []
    for lo, hi in WINDOWS:
        if len(d) < 2 or d[0] > lo or d[-1] < hi - 1e-3:
            out.append(float("nan"))
            continue
        grid = np.linspace(lo, min(hi, float(d[-1])), 200)
        out.append(float(np.mean(np.interp(grid, d, s))))
    return out


# --------------------------------------------------------------------------- helpers


def balance(run_dir: Path | str, stage: str = "compact", threshold: float = 0.01) -> dict[str, Any]:
    """Force balance of the recorded increments of ``stage`` where ``|F_top_y|`` exceeds 1 % of
    its value at the end of the stage.

    ``bottom_top``: ``max |F_bottom_y + F_top_y| / |F_top_y|`` (the issue's test; it ignores the
    side walls). ``global``: ``max |sum of every wall force (x and y)| / |F_top_y|`` (Newton's
    third law over the whole packing: ~0 in equilibrium). ``side_share``: the side walls'
    vertical force ``(F_left_y + F_right_y) / |F_top_y|`` (its max of the absolute value and its
    value at the end of the stage). Iterations: median and max per recorded increment.
    """
    h = studies.history(run_dir)
    sel = np.asarray(h["stage"]) == stage
    if not np.any(sel):
        return {"rows": 0}
    top = np.asarray(h["F_top_y"], float)[sel]
    final = abs(top[-1])
    loaded = np.abs(top) > threshold * final
    out: dict[str, Any] = {
        "rows": int(np.sum(sel)),
        "rows_loaded": int(np.sum(loaded)),
        "final_F_top_y": float(top[-1]),
    }

    def col(name: str) -> np.ndarray:
        return np.asarray(h[name], float)[sel][loaded]

    t = np.abs(col("F_top_y"))
    if len(t) == 0:
        return out
    fb, ft = col("F_bottom_y"), col("F_top_y")
    sx = col("F_bottom_x") + col("F_right_x") + col("F_top_x") + col("F_left_x")
    sy = col("F_bottom_y") + col("F_right_y") + col("F_top_y") + col("F_left_y")
    side = (col("F_left_y") + col("F_right_y")) / t
    bt = np.abs(fb + ft) / t
    gl = np.hypot(sx, sy) / t
    out.update(
        bottom_top_max=float(np.max(bt)),
        bottom_top_median=float(np.median(bt)),
        bottom_top_final=float(bt[-1]),
        global_max=float(np.max(gl)),
        global_median=float(np.median(gl)),
        side_share_max=float(np.max(np.abs(side))),
        side_share_final=float(side[-1]),
        F_bottom_over_F_top_final=float(-fb[-1] / ft[-1]),
        density_first_loaded=float(col("relative_density")[0]),
        density_final=float(col("relative_density")[-1]),
    )
    if "iterations" in h:
        it = np.asarray(h["iterations"], float)[sel]
        cuts = np.asarray(h["cuts"], float)[sel]
        ok = np.isfinite(it)
        if np.any(ok):
            out.update(
                iterations_median=float(np.median(it[ok])),
                iterations_max=float(np.max(it[ok])),
                iterations_mean=float(np.mean(it[ok])),
                cuts_recorded=int(np.nansum(cuts)),
                residual_max=float(np.nanmax(np.asarray(h["residual"], float)[sel])),
            )
    if threshold == 0.01:
        # the sum of the particles' residuals bounds the global imbalance: N tol f_ref (N/m)
        info = studies._read_json(Path(run_dir) / "run.json")
        tol = ((info.get("provenance", {}).get("integrator") or {}).get("parameters") or {}).get("tolerance")
        cfg = info.get("config") or {}
        try:  # f_ref = sigma_y A, A = 2 pi r / n (docs/model.md §5)
            part = cfg["particles"]
            sigma_y = min(float(m["params"]["yield_stress"]) for m in cfg["materials"])
            f_ref = sigma_y * 2 * np.pi * float(part.get("radius", 1.0)) / int(part["spikes"])
        except (KeyError, TypeError, ValueError):
            f_ref = None
        if tol and f_ref:
            floor = info["n_particles"] * tol * f_ref
            out["residual_floor"] = floor
            resolved = np.abs(top) > 1e3 * floor
            if np.any(resolved):
                out["resolved"] = balance_rows(h, sel, resolved)
        tenth = balance(run_dir, stage, 0.1)
        out["above_10pct"] = {
            k: tenth.get(k)
            for k in ("rows_loaded", "bottom_top_max", "global_max", "side_share_max", "density_first_loaded")
        }
    return out


def balance_rows(h: dict[str, np.ndarray], sel: np.ndarray, rows: np.ndarray) -> dict[str, Any]:
    """The balance figures over ``rows`` (a mask within the stage ``sel``)."""

    def col(name: str) -> np.ndarray:
        return np.asarray(h[name], float)[sel][rows]

    t = np.abs(col("F_top_y"))
    sx = col("F_bottom_x") + col("F_right_x") + col("F_top_x") + col("F_left_x")
    sy = col("F_bottom_y") + col("F_right_y") + col("F_top_y") + col("F_left_y")
    return {
        "rows": int(np.sum(rows)),
        "density_first": float(col("relative_density")[0]),
        "bottom_top_max": float(np.max(np.abs(col("F_bottom_y") + col("F_top_y")) / t)),
        "global_max": float(np.max(np.hypot(sx, sy) / t)),
        "side_share_max": float(np.max(np.abs(col("F_left_y") + col("F_right_y")) / t)),
    }


def summary(rec: dict[str, Any]) -> dict[str, Any]:
    """The timing record of a run plus its curve's end and its equilibrium diagnostics."""
    info = studies._read_json(Path(rec["dir"]) / "run.json")
    keep = {
        k: rec.get(k)
        for k in (
            "name",
            "dir",
            "status",
            "error",
            "wall_time",
            "cpu_time",
            "load_before",
            "load_after",
            "started_utc",
            "steps",
            "reused",
        )
    }
    stages = info.get("stages", [])
    comp = [s for s in stages if s.get("kind") == "compact"]
    if comp:
        keep["compact_wall_clock"] = comp[0].get("wall_clock")
        keep["compact_steps"] = comp[0].get("end_step", 0) - comp[0].get("start_step", 0)
        keep["compact_end_density"] = comp[0].get("end_relative_density")
    diag = info.get("diagnostics") or {}
    keep["equilibrium"] = diag.get("equilibrium")
    keep["parameters"] = (info.get("provenance", {}).get("integrator", {}) or {}).get("parameters")
    if not comp and rec.get("status") == "partial":
        h = studies.history(rec["dir"])
        compact = np.asarray(h["stage"]) == "compact"
        keep["compact_steps"] = int(np.asarray(h["step"])[compact][-1]) if np.any(compact) else 0
        keep["compact_wall_clock"] = rec.get("wall_time")
        keep["compact_end_density"] = float(np.asarray(h["relative_density"])[compact][-1])
    if keep.get("compact_wall_clock") and keep.get("compact_steps"):
        keep["time_per_step"] = keep["compact_wall_clock"] / keep["compact_steps"]
    try:
        d, _ = studies.loading_curve(rec["dir"])
        keep["curve_end_density"] = float(d[-1]) if len(d) else None
    except Exception as exc:  # a run without a die history
        keep["curve_error"] = str(exc)
    return keep


def medium(
    dt: float | None = None,
    extra: dict[str, Any] | None = None,
    *,
    count: int = MEDIUM,
    density: float = MEDIUM_DENSITY,
) -> dict[str, Any]:
    """The medium die, quasi-static, compacted to ``density`` only, history at every increment."""
    doc = studies.medium_die(count)
    doc["die"]["stages"] = [{"kind": "compact", "velocity": 0.01, "until_density": density}]
    doc["output"] = {"frame_period": 100000, "history_period": 1, "formats": ["history"]}
    if dt is not None:
        doc["integrator"]["dt"] = float(dt)
    return studies.with_overrides(doc, extra or {})


def medium_explicit(
    extra: dict[str, Any] | None = None, *, count: int = MEDIUM, density: float = MEDIUM_DENSITY
) -> dict[str, Any]:
    """The same medium die with the explicit scheme of examples/die_1000_explicit.toml."""
    doc = medium(count=count, density=density)
    doc["integrator"] = dict(studies.load_document("die_1000_explicit.toml")["integrator"])
    doc["output"]["history_period"] = 20
    return studies.with_overrides(doc, extra or {})


def run(name: str, doc: dict[str, Any]) -> dict[str, Any]:
    """:func:`studies.run_case`, but a run that failed (a ConvergenceError) with the same config is
    reused too: the failure is a result of the study, and it is deterministic."""
    import json

    from hedgehog.config import parse_config
    from hedgehog.sweeps.record import fingerprint

    out = studies.RUNS / name
    info = studies._read_json(out / "run.json")
    timing = out / "study_timing.json"
    if info.get("status") == "failed" and timing.exists() and isinstance(info.get("config"), dict):
        expected = fingerprint(parse_config(doc, source=f"benchmarks study {name}").to_dict())
        if fingerprint(info["config"]) == expected:
            rec = {"name": name, "dir": str(out)} | json.loads(timing.read_text())
            rec.update(reused=True, diagnostics=info.get("diagnostics"))
            return rec
    return studies.run_case(name, doc)


#: --collect: build the tables from the run folders as they are, without running anything (a run
#: still going, or stopped at the study's deadline, is taken up to its last recorded increment)
COLLECT = False


def folder_record(name: str) -> dict[str, Any]:
    """The record of a run folder without running it; a run that did not end is ``partial``."""
    import json
    from datetime import datetime

    out = studies.RUNS / name
    timing = out / "study_timing.json"
    info = studies._read_json(out / "run.json")
    rec: dict[str, Any] = {
        "name": name,
        "dir": str(out),
        "reused": True,
        "diagnostics": info.get("diagnostics"),
    }
    if timing.exists():
        return rec | json.loads(timing.read_text())
    rec["status"] = "partial"
    rec["error"] = "not finished when the tables were collected (stopped or still running)"
    try:
        started = datetime.fromisoformat(info["started"]).timestamp()
        rec["wall_time"] = (out / "history.csv").stat().st_mtime - started
        h = studies.history(out)
        rec["steps"] = int(h["step"][-1])
    except (KeyError, OSError, ValueError):
        rec["wall_time"] = None
    rec["cpu_time"] = None
    return rec


def get(name: str, doc: dict[str, Any]) -> dict[str, Any] | None:
    """Run (or reuse) ``name``, or with ``--collect`` only read its folder (None: no folder)."""
    if COLLECT:
        return folder_record(name) if (studies.RUNS / name / "history.csv").exists() else None
    return run(name, doc)


# --------------------------------------------------------------------------- sections


POC_VARIANTS: dict[str, dict[str, Any]] = {
    "qs_poc_dt1.25": {"integrator.dt": 1.25},
    "qs_poc_dt5": {"integrator.dt": 5.0},
    "qs_poc_bg_none": {"integrator.background": "none"},
}


#: the reference curve of the Lambda table: the finest increment that got through the compaction
REFERENCE_POC = "qs_poc_dt1.25"


def section_poc(args: argparse.Namespace) -> dict[str, Any]:
    """1 + 2: paper_poc_qs balance; explicit paper_poc at each Lambda against it.

    The shipped paper_poc_qs stops with a ConvergenceError near jamming (2026-12-15: increment
    241, D = 0.676); the variants (other increments, the other background) are other paths
    through the same compaction; the finest increment that finishes is the reference curve.
    """
    out: dict[str, Any] = {"stamp_start": studies.stamp()}
    ex_doc = studies.load_document("paper_poc.toml")
    table = []
    for lam in LAMBDAS:
        r = get(f"qs_poc_explicit_L{lam:g}", studies.with_overrides(ex_doc, {"integrator.lambda": lam}))
        if r is None:
            continue
        table.append(summary(r) | {"Lambda": lam, "balance": balance(r["dir"])})
    qs_doc = studies.load_document("paper_poc_qs.toml")
    qs = get("qs_poc", qs_doc)
    if qs is None:
        return {}
    out["qs"] = summary(qs) | {"balance": balance(qs["dir"])}
    ref, out["reference"] = studies.loading_curve(qs["dir"]), "qs_poc"
    variants = {}
    for name in args.only or list(POC_VARIANTS):
        ov = POC_VARIANTS[name]
        r = get(name, studies.with_overrides(qs_doc, ov))
        if r is None:
            continue
        variants[name] = summary(r) | {"overrides": ov, "balance": balance(r["dir"])}
        curve = studies.loading_curve(r["dir"])
        variants[name]["distance_from_qs_poc"] = studies.curve_distance(
            curve, studies.loading_curve(qs["dir"])
        )
        if name == REFERENCE_POC and r["status"] == "finished":
            ref, out["reference"] = curve, name
        out["qs_variants"] = variants
        studies.write_json("quasistatic_poc", out | {"lambda_table": table})
    out["qs_variants"] = variants
    for v in variants.values():
        v["distance_from_reference"] = studies.curve_distance(studies.loading_curve(v["dir"]), ref)
    for row in table:
        _add_distances(row, ref)
    out["lambda_table"] = table
    out["stamp_end"] = studies.stamp()
    studies.write_json("quasistatic_poc", out)
    return out


def section_dt(args: argparse.Namespace) -> dict[str, Any]:
    """3: increment convergence on the medium die."""
    out: dict[str, Any] = {"stamp_start": studies.stamp(), "count": MEDIUM, "densities": DENSITIES}
    rows = []
    for dt in args.dts:
        r = get(f"qs_medium{MEDIUM}_dt{dt:g}", medium(dt))
        if r is None:
            continue
        row = summary(r) | {"dt": dt, "balance": balance(r["dir"]), "window_means": window_means(r["dir"])}
        row["stress"] = studies.stress_at(r["dir"], DENSITIES)
        rows.append(row)
        out["rows"] = rows
        studies.write_json(f"quasistatic_dt_{MEDIUM}", out)
    rows.sort(key=lambda x: -x["dt"])
    for a, b in itertools.pairwise(rows):
        b["change_from_previous"] = [
            abs(y - x) / abs(y) if y else float("nan") for x, y in zip(a["stress"], b["stress"], strict=True)
        ]
        b["window_change_from_previous"] = [
            abs(y - x) / abs(y) if y else float("nan")
            for x, y in zip(a["window_means"], b["window_means"], strict=True)
        ]
        b["distance_from_previous"] = studies.curve_distance(
            studies.loading_curve(a["dir"]), studies.loading_curve(b["dir"])
        )
    out["rows"] = rows
    out["stamp_end"] = studies.stamp()
    studies.write_json(f"quasistatic_dt_{MEDIUM}", out)
    return out


PARAM_VARIANTS: dict[str, dict[str, Any]] = {
    "background_none": {"integrator.background": "none"},
    "tol_1e-5": {"integrator.tolerance": 1e-5},
    "tol_1e-7": {"integrator.tolerance": 1e-7},
    "rr_over_rt_x10": {"integrator.translational_resistance": 1.0, "integrator.rotational_resistance": 10.0},
    "rr_over_rt_div10": {"integrator.translational_resistance": 1.0, "integrator.rotational_resistance": 0.1},
    "momentum_0": {"integrator.momentum": 0.0},
    "momentum_0.9": {"integrator.momentum": 0.9},
    "newton_every_20": {"integrator.newton_every": 20},
    "step_limit_0.03": {"integrator.step_limit": 0.03},
}


def section_params(args: argparse.Namespace) -> dict[str, Any]:
    """4: artificial parameters of the solver against the default run (same dt)."""
    out: dict[str, Any] = {"stamp_start": studies.stamp(), "count": MEDIUM, "dt": args.dt}
    ref = folder_record(f"qs_medium{MEDIUM}_dt{args.dt:g}")  # the dt section's run (never run here)
    ref_curve = studies.loading_curve(ref["dir"])
    out["reference"] = summary(ref) | {
        "stress": studies.stress_at(ref["dir"], DENSITIES),
        "window_means": window_means(ref["dir"]),
    }
    rows = []
    names = args.only or list(PARAM_VARIANTS)
    for name in names:
        ov = PARAM_VARIANTS[name]
        r = get(f"qs_medium{MEDIUM}_dt{args.dt:g}_{name}", medium(args.dt, ov))
        if r is None:
            continue
        row = summary(r) | {
            "variant": name,
            "overrides": ov,
            "balance": balance(r["dir"]),
            "stress": studies.stress_at(r["dir"], DENSITIES),
            "window_means": window_means(r["dir"]),
        }
        row["distance"] = studies.curve_distance(studies.loading_curve(r["dir"]), ref_curve)
        row["window_change"] = [
            abs(x - y) / abs(y)
            for x, y in zip(row["window_means"], out["reference"]["window_means"], strict=True)
        ]
        rows.append(row)
        out["rows"] = rows
        studies.write_json(f"quasistatic_params_{MEDIUM}", out)
    out["stamp_end"] = studies.stamp()
    studies.write_json(f"quasistatic_params_{MEDIUM}", out)
    return out


def section_explicit(args: argparse.Namespace) -> dict[str, Any]:
    """4-5: the explicit scheme on the medium die (Lambda; Lambda x 10 is r_t x 10 at fixed kappa).

    The reference is the quasi-static run of the ``dt`` section at ``--dt`` as its folder stands
    (never run from here: it may be running in the ``dt`` section).
    """
    out: dict[str, Any] = {"stamp_start": studies.stamp(), "count": MEDIUM}
    rows = []
    for lam in args.lambdas:
        r = get(f"qs_medium{MEDIUM}_explicit_L{lam:g}", medium_explicit({"integrator.lambda": lam}))
        if r is None:
            continue
        rows.append(
            summary(r)
            | {
                "Lambda": lam,
                "balance": balance(r["dir"]),
                "window_means": window_means(r["dir"]),
                "stress": studies.stress_at(r["dir"], DENSITIES),
            }
        )
    ref_name = f"qs_medium{MEDIUM}_dt{args.dt:g}"
    if (studies.RUNS / ref_name / "history.csv").exists():
        ref = folder_record(ref_name)
        ref_curve = studies.loading_curve(ref["dir"])
        out["reference"] = summary(ref) | {"stress": studies.stress_at(ref["dir"], DENSITIES)}
        for row in rows:
            _add_distances(row, ref_curve)
    out["rows"] = rows
    out["stamp_end"] = studies.stamp()
    studies.write_json(f"quasistatic_explicit_{MEDIUM}", out)
    return out


def section_seeds(args: argparse.Namespace) -> dict[str, Any]:
    """The scatter between realisations: the medium die at ``--dt`` with other particle seeds (seed 1
    is the ``dt`` section's run). Compares the dt effect with what another packing changes."""
    out: dict[str, Any] = {"stamp_start": studies.stamp(), "count": MEDIUM, "dt": args.dt}
    rows = []
    for seed in [1, *args.seeds]:
        name = f"qs_medium{MEDIUM}_dt{args.dt:g}" + ("" if seed == 1 else f"_seed{seed}")
        r = folder_record(name) if seed == 1 else get(name, medium(args.dt, {"particles.seed": seed}))
        if r is None:
            continue
        rows.append(
            summary(r)
            | {
                "seed": seed,
                "stress": studies.stress_at(r["dir"], DENSITIES),
                "window_means": window_means(r["dir"]),
            }
        )
    w = np.array([r["window_means"] for r in rows], float)
    if len(w) > 1:
        out["window_mean_over_seeds"] = np.nanmean(w, axis=0).tolist()
        out["window_relative_std"] = (np.nanstd(w, axis=0, ddof=1) / np.nanmean(w, axis=0)).tolist()
    out["rows"] = rows
    out["stamp_end"] = studies.stamp()
    studies.write_json(f"quasistatic_seeds_{MEDIUM}", out)
    return out


def section_ensemble(args: argparse.Namespace) -> dict[str, Any]:
    """Convergence in the increment over an ensemble: every seed at every ``dt``, on today's code.

    One packing of the medium die is uncertain by 10 % or more (4.3), so the change per halving of
    ``dt`` is read from the mean over ``--seeds`` of each window's mean stress, with its standard
    error (the seeds' standard deviation over ``sqrt(n)``), and from the paired change (each seed
    against itself at the next ``dt``), whose scatter is the path's and not the packing's. Seeds
    outer, so that a run stopped early has every ``dt`` of its first seeds.
    """
    out: dict[str, Any] = {"stamp_start": studies.stamp(), "count": MEDIUM, "dts": args.dts,
                           "seeds": args.seeds, "windows": WINDOWS}
    rows = []
    for seed in args.seeds:
        for dt in args.dts:
            name = f"ens_medium{MEDIUM}_dt{dt:g}_seed{seed}"
            r = get(name, medium(dt, {"particles.seed": seed}))
            if r is None:
                continue
            rows.append(summary(r) | {"seed": seed, "dt": dt, "window_means": window_means(r["dir"])})
            out["rows"] = rows
            studies.write_json(f"quasistatic_ensemble_{MEDIUM}", out)
    table = {}
    for dt in args.dts:
        w = np.array([r["window_means"] for r in rows
                      if r["dt"] == dt and r.get("status") == "finished"], float)
        if len(w):
            n = np.sum(np.isfinite(w), axis=0)
            sd = np.nanstd(w, axis=0, ddof=1) if len(w) > 1 else np.full(w.shape[1], np.nan)
            table[f"{dt:g}"] = {"n": n.tolist(), "mean": np.nanmean(w, axis=0).tolist(),
                                "stderr": (sd / np.sqrt(n)).tolist()}
    paired = {}
    for coarse, fine in zip(args.dts, args.dts[1:], strict=False):
        by = {(r["seed"], r["dt"]): np.array(r["window_means"], float) for r in rows
              if r.get("status") == "finished"}
        ch = np.array([by[(sd, coarse)] / by[(sd, fine)] - 1.0 for sd in args.seeds
                       if (sd, coarse) in by and (sd, fine) in by])
        if len(ch):
            err = np.nanstd(ch, axis=0, ddof=1) / np.sqrt(len(ch)) if len(ch) > 1 else None
            paired[f"{coarse:g}->{fine:g}"] = {"n": len(ch), "mean": np.nanmean(ch, axis=0).tolist(),
                                               "stderr": None if err is None else err.tolist()}
    out.update(by_dt=table, paired_change=paired, stamp_end=studies.stamp())
    studies.write_json(f"quasistatic_ensemble_{MEDIUM}", out)
    return out


RETRY_VARIANTS: tuple[dict[str, Any], ...] = (
    {"momentum": 0.0},
    {"newton_every": 20},
    {"step_limit": 0.03},
    {"background": "none"},
    {"tolerance": 1e-5},
)


def section_retry(args: argparse.Namespace) -> dict[str, Any]:
    """The increment after a checkpoint (the one that raised ConvergenceError), tried again with
    other solver parameters: ``max_cuts = 0`` and ``--evaluations`` per try."""
    import time

    import attrs

    from hedgehog.integrators.quasistatic import ConvergenceError
    from hedgehog.io import checkpoint as ckm

    ck = ckm.load(args.checkpoint)
    out: dict[str, Any] = {
        "stamp": studies.stamp(),
        "checkpoint": str(args.checkpoint),
        "step": ck.header.get("step"),
        "rows": [],
    }
    for v in RETRY_VARIANTS:
        _cfg, sim, _ctl, _mon = ckm.restore(ck)
        integ = attrs.evolve(sim.integrator, max_cuts=0, max_iterations=args.evaluations, **v)
        t0 = time.process_time()
        try:
            inc = integ.increment(sim.problem)
            row = {"variant": v, "converged": True, "evaluations": inc.iterations, "residual": inc.residual}
        except ConvergenceError as exc:
            row = {"variant": v, "converged": False, "residual": exc.residual, "particle": exc.particle}
        row["cpu_time"] = time.process_time() - t0
        print(row, flush=True)
        out["rows"].append(row)
    studies.write_json("quasistatic_retry", out)
    return out


def section_die1000(args: argparse.Namespace) -> dict[str, Any]:
    """Balance figures of a die_1000 quasi-static run folder (read only; may be unfinished)."""
    run = Path(args.run)
    info = studies._read_json(run / "run.json")
    out = {
        "stamp": studies.stamp(),
        "dir": str(run),
        "status": info.get("status"),
        "steps_recorded": None,
        "balance": balance(run),
    }
    h = studies.history(run)
    out["steps_recorded"] = int(h["step"][-1]) if len(h["step"]) else 0
    out["last_density"] = float(h["relative_density"][-1]) if len(h["step"]) else None
    out["note"] = (
        "the 1 % threshold is taken from the last recorded compaction row when the run is unfinished"
    )
    studies.write_json("quasistatic_die1000", out)
    return out


def section_figures(args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import json

    import matplotlib.pyplot as plt

    res = studies.RESULTS
    studies.FIGURES.mkdir(parents=True, exist_ok=True)
    poc = json.loads((res / "quasistatic_poc.json").read_text())
    fig, ax = plt.subplots(figsize=(6, 4))
    for row in poc["lambda_table"]:
        d, s = studies.loading_curve(row["dir"])
        ax.plot(d, s, lw=1, label=f"explicit, Lambda = {row['Lambda']:g}")
    ref_dir = (
        poc["qs"]["dir"] if poc["reference"] == "qs_poc" else poc["qs_variants"][poc["reference"]]["dir"]
    )
    d, s = studies.loading_curve(ref_dir)
    ax.plot(d, s, "k", lw=2, label=f"quasi-static ({poc['reference']})")
    ax.set_xlabel("relative density D")
    ax.set_ylabel("axial stress (Pa)")
    ax.set_title("paper_poc: explicit overdamped scheme vs quasi-static")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(studies.FIGURES / "quasistatic_poc_lambda.png", dpi=120)
    plt.close(fig)
    path = res / f"quasistatic_dt_{MEDIUM}.json"
    if path.exists():
        dt = json.loads(path.read_text())
        fig, ax = plt.subplots(figsize=(6, 4))
        for row in dt["rows"]:
            d, s = studies.loading_curve(row["dir"])
            ax.plot(d, s, lw=1, label=f"dt = {row['dt']:g} s")
        ex = res / f"quasistatic_explicit_{MEDIUM}.json"
        if ex.exists():
            for row in json.loads(ex.read_text())["rows"]:
                d, s = studies.loading_curve(row["dir"])
                ax.plot(d, s, "--", lw=1, label=f"explicit, Lambda = {row['Lambda']:g}")
        ax.set_xlabel("relative density D")
        ax.set_ylabel("axial stress (Pa)")
        ax.set_title(f"medium die ({dt['count']} particles): increment convergence")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(studies.FIGURES / "quasistatic_increment.png", dpi=120)
        plt.close(fig)


def _f(x: Any, fmt: str = ".3g") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def per_step(r: dict[str, Any]) -> float | None:
    """CPU (else wall) seconds per compaction increment of a run record."""
    t = r.get("cpu_time") or r.get("wall_time")
    return t / max(1, r.get("compact_steps") or 1) if t else None


def _cpu(r: dict[str, Any]) -> str:
    """``CPU s (wall s)`` of a record; a partial run has its wall time only."""
    if r.get("cpu_time"):
        return f"{r['cpu_time']:.0f} ({_f(r.get('wall_time'), '.0f')})"
    return f"n/a ({_f(r.get('wall_time'), '.0f')} wall, partial)"


def _pair(d: dict[str, Any] | None, fmt: str = ".3f") -> str:
    return f"{_f((d or {}).get('max'), fmt)} / {_f((d or {}).get('rms'), fmt)}"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _balance_row(label: str, n: int, r: dict[str, Any]) -> list[str]:
    b, e = r.get("balance", {}), r.get("equilibrium") or {}
    res = b.get("resolved") or {}
    return [
        label,
        str(n),
        r["status"],
        _f(r.get("compact_end_density"), ".3f"),
        f"{res.get('rows', 0)} (from {_f(res.get('density_first'), '.3f')})",
        _f(res.get("bottom_top_max")),
        _f(res.get("global_max")),
        f"{_f(res.get('side_share_max'))} / {_f(b.get('side_share_final'))}",
        _f(b.get("F_bottom_over_F_top_final"), ".3f"),
        f"{_f(b.get('iterations_median'), '.0f')} / {_f(b.get('iterations_max'), '.0f')}",
        str(e.get("max_iterations", "n/a")),
        str(e.get("cuts", "n/a")),
        _cpu(r),
    ]


def tables() -> dict[str, str]:
    """The Markdown tables of docs/quasistatic.md, by block name, from benchmarks/results."""
    import json

    def load(name: str) -> dict[str, Any] | None:
        path = studies.RESULTS / f"quasistatic_{name}.json"
        return json.loads(path.read_text()) if path.exists() else None

    out: dict[str, str] = {}
    poc, dt = load("poc"), load(f"dt_{MEDIUM}")
    pa, ex, die = load(f"params_{MEDIUM}"), load(f"explicit_{MEDIUM}"), load("die1000")
    head = [
        "run",
        "N",
        "status",
        "D reached",
        "resolved rows",
        "max abs(F_b + F_t) / F_t",
        "max abs(sum F_walls) / F_t",
        "side share max / end",
        "F_b / F_t end",
        "evaluations median / max (recorded)",
        "max evaluations (all)",
        "cuts",
        "CPU s (wall s)",
    ]
    rows = []
    if poc:
        rows.append(_balance_row("`paper_poc_qs` (dt 2.5 s, die)", 15, poc["qs"]))
        for r in poc.get("qs_variants", {}).values():
            rows.append(
                _balance_row(
                    f"`paper_poc_qs`, {', '.join(f'{k[11:]} = {v}' for k, v in r['overrides'].items())}",
                    15,
                    r,
                )
            )
    if dt:
        for r in sorted(dt["rows"], key=lambda x: -x["dt"]):
            rows.append(_balance_row(f"medium die, dt {r['dt']:g} s", dt["count"], r))
    if die:
        b = die["balance"]
        rec = {
            "status": f"{die['status']} (read {die['stamp'][:16]})",
            "compact_end_density": die["last_density"],
            "balance": b,
            "equilibrium": {},
        }
        rows.append(_balance_row("`die_1000` (someone else's run)", 1000, rec))
    out["balance"] = _table(head, rows)
    if poc:
        rows = []
        for r in poc.get("lambda_table", []):
            b = r["balance"]
            rows.append(
                [
                    f"{r['Lambda']:g}",
                    str(r.get("compact_steps")),
                    _cpu(r),
                    _f(b.get("F_bottom_over_F_top_final"), ".2f"),
                    _pair(r.get("distance")),
                    _pair(r.get("distance_full")),
                ]
            )
        ref = poc["qs_variants"].get(poc["reference"]) or poc["qs"]
        rows.append(
            [
                f"quasi-static, {poc['reference']}",
                str(ref.get("compact_steps")),
                _cpu(ref),
                _f(ref["balance"].get("F_bottom_over_F_top_final"), ".2f"),
                "0 (reference)",
                "0 (reference)",
            ]
        )
        out["lambda_poc"] = _table(
            [
                "Lambda",
                "compaction steps",
                "CPU s (wall s)",
                "F_b / F_t end",
                "distance max / rms, jammed range",
                "distance max / rms, D >= 0.4",
            ],
            rows,
        )
    if dt:
        dens = dt["densities"]
        rows = []
        for r in sorted(dt["rows"], key=lambda x: -x["dt"]):
            b, e = r["balance"], r.get("equilibrium") or {}
            ch, wch = r.get("change_from_previous"), r.get("window_change_from_previous")
            rows.append(
                [
                    f"{r['dt']:g}",
                    r["status"],
                    str(r.get("compact_steps")),
                    _cpu(r),
                    _f(per_step(r), ".2f"),
                    f"{_f(b.get('iterations_median'), '.0f')} / {_f(b.get('iterations_max'), '.0f')}",
                    str(e.get("cuts", "n/a")),
                    " / ".join(_f(x, ".3f") for x in r["stress"]),
                    " / ".join(_f(x, ".1%") for x in ch) if ch else "",
                    " / ".join(_f(x, ".3f") for x in r["window_means"]),
                    " / ".join(_f(x, ".1%") for x in wch) if wch else "",
                    _pair(r.get("distance_from_previous")) if r.get("distance_from_previous") else "",
                ]
            )
        out["dt"] = _table(
            [
                "dt (s)",
                "status",
                "increments",
                "CPU s (wall s)",
                "CPU s per increment",
                "evaluations median / max",
                "cuts",
                "sigma_a (Pa) at D = " + ", ".join(f"{x:g}" for x in dens),
                "change per halving",
                "mean sigma_a (Pa), D 0.75-0.8 / 0.8-0.85",
                "change per halving",
                "curve distance from previous, max / rms",
            ],
            rows,
        )
    if pa:
        ref = pa["reference"]
        rows = [
            [
                "reference (dt 5 s, defaults)",
                ref["status"],
                _f(ref.get("compact_end_density"), ".3f"),
                _cpu(ref),
                "",
                "",
                " / ".join(_f(x, ".3f") for x in ref["window_means"]),
                "",
                "",
                "",
            ]
        ]
        for r in pa["rows"]:
            b, e, d = r["balance"], r.get("equilibrium") or {}, r.get("distance") or {}
            rows.append(
                [
                    f"{r['variant']}: {', '.join(f'{k[11:]} = {v}' for k, v in r['overrides'].items())}",
                    r["status"],
                    _f(r.get("compact_end_density"), ".3f"),
                    _cpu(r),
                    f"{_f(b.get('iterations_median'), '.0f')} / {_f(b.get('iterations_max'), '.0f')}",
                    str(e.get("cuts", "n/a")),
                    " / ".join(_f(x, ".3f") for x in r["window_means"]),
                    " / ".join(_f(x, ".1%") for x in r.get("window_change", [])),
                    _pair(d),
                    "yes" if (d.get("max") or 1.0) <= 0.01 else "no",
                ]
            )
        out["params"] = _table(
            [
                "variant",
                "status",
                "D reached",
                "CPU s (wall s)",
                "evaluations median / max",
                "cuts",
                "mean sigma_a (Pa), D 0.75-0.8 / 0.8-0.85",
                "change",
                "curve distance max / rms",
                "within 1 %",
            ],
            rows,
        )
    if ex:
        rows = []
        for r in ex["rows"]:
            b = r["balance"]
            rows.append(
                [
                    f"{r['Lambda']:g}",
                    r["status"],
                    str(r.get("compact_steps")),
                    _cpu(r),
                    _f(r.get("compact_wall_clock"), ".1f"),
                    _f(1e3 * r["compact_wall_clock"] / r["compact_steps"], ".2f")
                    if r.get("compact_wall_clock")
                    else "",
                    _f(b.get("F_bottom_over_F_top_final"), ".2f"),
                    " / ".join(_f(x, ".3f") for x in r["window_means"]),
                    _pair(r.get("distance")),
                    _pair(r.get("distance_full")),
                ]
            )
        out["explicit"] = _table(
            [
                "Lambda",
                "status",
                "compaction steps",
                "CPU s (wall s), whole run",
                "compaction wall s",
                "wall ms per step",
                "F_b / F_t end",
                "mean sigma_a (Pa), D 0.75-0.8 / 0.8-0.85",
                "distance max / rms, jammed range",
                "distance max / rms, D >= 0.5",
            ],
            rows,
        )
    se = load(f"seeds_{MEDIUM}")
    if se:
        rows = [
            [
                str(r["seed"]),
                r["status"],
                _f(r.get("compact_end_density"), ".3f"),
                _cpu(r),
                " / ".join(_f(x, ".3f") for x in r["stress"]),
                " / ".join(_f(x, ".3f") for x in r["window_means"]),
            ]
            for r in se["rows"]
        ]
        out["seeds"] = _table(
            [
                "seed",
                "status",
                "D reached",
                "CPU s (wall s)",
                "sigma_a (Pa) at D = " + ", ".join(f"{x:g}" for x in DENSITIES),
                "mean sigma_a (Pa), D 0.75-0.8 / 0.8-0.85",
            ],
            rows,
        )
    en = load(f"ensemble_{MEDIUM}")
    if en and en.get("by_dt"):
        out["ensemble_runs"] = _table(
            ["seed", "dt (s)", "status", "CPU s (wall s)", "increments", "cuts",
             "mean sigma_a (Pa), D 0.75-0.8 / 0.8-0.85"],
            [[str(r["seed"]), f"{r['dt']:g}", r["status"], _cpu(r), str(r.get("compact_steps")),
              str((r.get("equilibrium") or {}).get("cuts")),
              " / ".join(_f(x, ".3f") for x in r["window_means"])] for r in en["rows"]],
        )

        def pm(mean: float, err: float | None, fmt: str) -> str:
            plain = fmt.lstrip("+")
            return f"{mean:{fmt}}" + ("" if err is None or not np.isfinite(err) else f" ± {err:{plain}}")

        rows = []
        for dt, b in en["by_dt"].items():
            ch = next((v for k, v in en["paired_change"].items() if k.split("->")[0] == dt), None)
            rows.append([dt, str(min(b["n"])),
                         " / ".join(pm(m, e, ".3f") for m, e in zip(b["mean"], b["stderr"], strict=True)),
                         "" if ch is None else f"{ch['n']}: " + " / ".join(
                             pm(100 * m, None if ch["stderr"] is None else 100 * e, "+.1f") + " %"
                             for m, e in zip(ch["mean"], ch["stderr"] or [None] * len(ch["mean"]),
                                             strict=True))])
        out["ensemble"] = _table(
            ["dt (s)", "seeds", "mean sigma_a (Pa) over the seeds ± standard error, D 0.75-0.8 / 0.8-0.85",
             "paired change from the next finer dt (seeds: mean ± standard error)"], rows)
    return out


def section_tables(args: argparse.Namespace) -> None:
    """Print the tables, or with ``--doc`` write them between ``<!-- BEGIN name -->`` and
    ``<!-- END name -->`` in that file."""
    import re

    t = tables()
    if not args.doc:
        for name, text in t.items():
            print(f"<!-- {name} -->\n{text}\n")
        return
    path = Path(args.doc)
    doc = path.read_text()
    for name, text in t.items():
        doc = re.sub(
            rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)",
            lambda m, text=text: m.group(1) + text + "\n" + m.group(2),
            doc,
            flags=re.S,
        )
    path.write_text(doc)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("poc")
    s.add_argument("--only", nargs="*", choices=list(POC_VARIANTS))
    s = sub.add_parser("dt")
    s.add_argument("--dts", type=float, nargs="+", default=[10.0, 5.0, 2.5, 1.25])
    s = sub.add_parser("params")
    s.add_argument("--dt", type=float, default=5.0)
    s.add_argument("--only", nargs="*", choices=list(PARAM_VARIANTS))
    s = sub.add_parser("explicit")
    s.add_argument("--dt", type=float, default=5.0)
    s.add_argument("--lambdas", type=float, nargs="+", default=[20.0, 2.0, 0.5, 0.125, 0.03125])
    s = sub.add_parser("seeds")
    s.add_argument("--dt", type=float, default=5.0)
    s.add_argument("--seeds", type=int, nargs="+", default=[2, 3])
    s = sub.add_parser("ensemble")
    s.add_argument("--dts", type=float, nargs="+", default=[5.0, 2.5, 1.25])
    s.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    s = sub.add_parser("retry")
    s.add_argument("--checkpoint", default=str(studies.RUNS / "qs_poc" / "checkpoint.npz"))
    s.add_argument("--evaluations", type=int, default=20000)
    s = sub.add_parser("die1000")
    s.add_argument("--run", default="/work/runs/die_1000_qs")
    sub.add_parser("figures")
    s = sub.add_parser("tables")
    s.add_argument("--doc", help="write the tables into this Markdown file between its BEGIN/END markers")
    p.add_argument(
        "--collect",
        action="store_true",
        help="only read the run folders as they are (no runs): partial runs up to their last increment",
    )
    args = p.parse_args(argv)
    global COLLECT
    COLLECT = args.collect
    fn = {
        "poc": section_poc,
        "dt": section_dt,
        "params": section_params,
        "explicit": section_explicit,
        "die1000": section_die1000,
        "seeds": section_seeds,
        "ensemble": section_ensemble,
        "retry": section_retry,
        "figures": section_figures,
        "tables": section_tables,
    }[args.cmd]
    res = fn(args)
    if res is not None:
        import json

        print(json.dumps(studies._plain(res), indent=1, default=str)[:6000])


if __name__ == "__main__":
    main()
