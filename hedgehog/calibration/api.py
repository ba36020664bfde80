"""``hedgehog.calibrate(...)``: fit config parameters to a target curve on Dask.

Output folder (``out``)::

    calibration.json   parameters {name: {fitted, uncertainty, true, initial, min, max}}, runs used, time
    fit_history.csv    one line per candidate: purpose, parameters, cost, rms residual, failed runs
    target.csv         the target as fitted (for a synthetic target: the mean over the seeds, and its std)
    calibration.png    target against the fitted curves
    runs/c0000_s1/     each candidate's run on each seed (target_runs/ for a synthetic target)
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from hedgehog.analysis import HECKEL_MIN_FRACTION, read_curve
from hedgehog.calibration import target as tg
from hedgehog.calibration.spec import CalibrationSpec, load_calibration, parse_calibration
from hedgehog.errors import ConfigError
from hedgehog.io.runinfo import write_run_json
from hedgehog.sweeps.execute import dask_client, n_workers, run_specs
from hedgehog.sweeps.record import is_done
from hedgehog.sweeps.spec import make_run
from hedgehog.sweeps.task import reused_row


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _synthetic_target(client: Any, spec: CalibrationSpec, out: Path, progress: bool
                      ) -> tuple[tg.Target, int]:
    """Run the known values on every seed and average: the target and the number of runs made."""
    specs = [make_run(spec.base, {**spec.target.synthetic, spec.seed_key: s}, k,  # type: ignore[dict-item]
                      out / "target_runs" / f"seed_{s}", spec.source, "calibration target")
             for k, s in enumerate(spec.seeds)]
    todo = [s for s in specs if not is_done(s.run_dir, s.fingerprint)]
    rows = run_specs(client, todo, heckel_min_fraction=HECKEL_MIN_FRACTION, progress=progress, desc="target")
    rows += [reused_row(s, HECKEL_MIN_FRACTION) for s in specs if s not in todo]
    bad = [r for r in rows if r["status"] != "finished"]
    if bad:
        raise ConfigError("target.synthetic", f"the target run {bad[0]['run_dir']} did not finish: "
                                              f"{bad[0]['error']}")
    mean, spread = tg.from_curves([read_curve(s.run_dir) for s in specs], spec.target.densities)
    tg.write_csv(mean, out / "target.csv", spread)
    return mean, len(todo)


def calibrate(spec: str | Path | Mapping[str, Any] | CalibrationSpec, *, out: str | Path | None = None,
              scheduler: str | None = None, workers: int | None = None, client: Any = None,
              progress: bool = True, echo: Callable[[str], None] | None = None) -> Any:
    """Fit the parameters of ``spec`` (a ``CALIBRATE.toml`` path or its document) on Dask.

    Returns a :class:`pandas.DataFrame` indexed by parameter with the columns ``fitted``,
    ``uncertainty`` (one standard deviation from the spread over seeds), ``true`` (NaN when
    unknown), ``initial``, ``min``, ``max``; ``df.attrs`` holds the content of ``calibration.json``.
    """
    import pandas as pd

    from hedgehog.calibration.figure import plot_fit
    from hedgehog.calibration.fit import fit
    from hedgehog.calibration.objective import Objective

    if isinstance(spec, CalibrationSpec):
        s = spec
    elif isinstance(spec, Mapping):
        s = parse_calibration(spec, None, out)
    else:
        s = load_calibration(spec, out)
    out_dir = s.out_dir.absolute()
    measured = tg.read_csv(s.target.file) if s.target.file is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    clock = time.perf_counter()
    target_runs = 0
    with dask_client(scheduler, workers, client) as c:
        workers_used = n_workers(c)
        if measured is not None:
            target = measured
            tg.write_csv(target, out_dir / "target.csv")
        else:
            target, target_runs = _synthetic_target(c, s, out_dir, progress)
        obj = Objective(c, s, target, out_dir, progress=progress)
        try:
            result = fit(obj)
        finally:
            obj.write_history()
    wall = time.perf_counter() - clock
    best = result.best
    params = {}
    for p in s.parameters:
        params[p.key] = {"fitted": best.params[p.key], "uncertainty": result.uncertainty[p.key],
                         "true": s.target.true.get(p.key), "initial": p.initial, "min": p.lower,
                         "max": p.upper}
    info: dict[str, Any] = {
        "description": s.description, "calibration_file": s.path, "parameters": params,
        "n_runs": obj.n_runs + target_runs, "n_fit_runs": obj.n_runs, "n_target_runs": target_runs,
        "n_reused_runs": obj.n_reused, "n_candidates": len(obj.cache), "seeds": list(s.seeds),
        "cost": best.cost, "rms_residual": math.sqrt(2.0 * best.cost / len(best.residual)),
        "best_candidate": best.index, "lateral": obj.lateral, "target": str(out_dir / "target.csv"),
        "optimiser": {"library": "scipy.optimize.least_squares", "method": s.optimiser.method,
                      "difference": s.optimiser.difference, "diff_step": list(s.optimiser.diff_steps),
                      "xtol": s.optimiser.xtol, "ftol": s.optimiser.ftol,
                      "max_evaluations": s.optimiser.max_evaluations, "iterations": result.iterations,
                      "message": result.message, "success": result.success},
        "workers": workers_used, "scheduler": scheduler or "LocalCluster", "wall_clock": wall,
        "finished": _now(),
    }
    initial = obj.cache.get(tuple(p.initial / p.scale for p in s.parameters))
    figure = plot_fit(target, best, initial, obj.lateral, out_dir / "calibration.png", s.description)
    info["figure"] = str(figure)
    write_run_json(out_dir / "calibration.json", info)
    df = pd.DataFrame.from_dict(params, orient="index").astype(float)
    df.index.name = "parameter"
    df.attrs.update(info)
    if echo is not None:
        echo(summary(info, out_dir))
    return df


def summary(info: Mapping[str, Any], out_dir: Path) -> str:
    """What ``hedgehog calibrate`` prints."""
    lines = [f"hedgehog calibrate: {info['n_candidates']} candidates, {info['n_runs']} runs "
             f"({info['n_target_runs']} for the target, {info['n_reused_runs']} reused) in "
             f"{info['wall_clock']:.1f} s on {info['workers']} workers; {info['optimiser']['message']}"]
    for key, p in info["parameters"].items():
        true = ""
        if p["true"] is not None:
            error = f", error {100 * (p['fitted'] / p['true'] - 1):+.2f} %" if p["true"] else ""
            true = f"  (true {p['true']:.6g}{error})"
        lines.append(f"  {key} = {p['fitted']:.6g} +- {p['uncertainty']:.2g}{true}")
    lines.append(f"rms residual {info['rms_residual']:.3g} of the target's largest stress")
    lines.append(f"output: {out_dir / 'calibration.json'}, {out_dir / 'fit_history.csv'}, {info['figure']}")
    return "\n".join(lines)
