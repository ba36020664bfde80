"""The quasi-static integrator near jamming on die_1000: where its time goes (docs/quasistatic.md 4.5.1).

    python benchmarks/qs_near_jamming.py prepare                  # explicit to D ~ 0.776, then one increment
    python benchmarks/qs_near_jamming.py increments -n 4          # the shipped solver, 4 increments
    python benchmarks/qs_near_jamming.py increments -n 4 --set momentum=0.9
    python benchmarks/qs_near_jamming.py increments -n 4 --set background=none
    python benchmarks/qs_near_jamming.py increments -n 4 --const STIFFNESS_EVERY=1   # the solver before
    python benchmarks/qs_near_jamming.py increments -n 3 --variant anderson
    python benchmarks/qs_near_jamming.py increments -n 4 --variant secant
    python benchmarks/qs_near_jamming.py increments -n 1 --variant ptc [--ptc 30,30,30]
    python benchmarks/qs_near_jamming.py --config examples/die_friction.toml increments --start CKPT
    python benchmarks/qs_near_jamming.py newton-probe --eps 1e-7  # Newton from a perturbed equilibrium
    python benchmarks/qs_near_jamming.py relax-cost               # ms per relaxation iteration
    python benchmarks/qs_near_jamming.py lbfgs-cost --start CKPT  # ms per L-BFGS-B evaluation, explicit step
    python benchmarks/qs_near_jamming.py newton-cost --start CKPT # ms per Newton iteration, same iterates
    python benchmarks/qs_near_jamming.py hold --start CKPT [--move 0.05] [--explicit CONFIG]  # walls held
    python benchmarks/qs_near_jamming.py stability --start CKPT   # eigenvalues of the dynamics there
    python benchmarks/qs_near_jamming.py lag --start CKPT [--explicit CONFIG] [--hold]  # period-2 lengths
    python benchmarks/qs_near_jamming.py newton-cost --start CKPT --tangents numpy,compiled  # both tangents
    python benchmarks/qs_near_jamming.py increments -n 4 --start RUN/checkpoint.npz [--keep]
    python benchmarks/qs_near_jamming.py paired --start RUN/checkpoint.npz -n 6 \
        --const CONTINUE_FROM_NEWTON=0          # the same 6 increments, both solvers
    python benchmarks/qs_near_jamming.py paired --start RUN/checkpoint.npz -n 6 \
        --set newton_step=shifted               # Levenberg-Marquardt against the shifted step (4.5.6)

``prepare`` runs ``examples/die_1000_explicit.toml`` for 27,000 steps (D = 0.776, about a minute)
into ``--work``, loads that state into the quasi-static ``examples/die_1000.toml`` (the same
particles; the explicit state is not in equilibrium) and solves one increment, which is saved
as the starting state of the other commands (``qs_start.npz``). On the solver of 2026-12-15
08:00 (preconditioner every 10 iterations) that first increment no longer converges (0.697
``f_ref`` after 4 cuts): give the commands a checkpoint of a quasi-static die_1000 run with
``--start`` instead (docs/quasistatic.md 4.5.2). Every command runs one thread
(``HEDGEHOG_THREADS=1``, ``OPENBLAS_NUM_THREADS=1``) and prints CPU seconds and evaluations per
increment. The variants patch the solver in this process only; ``anderson`` replaces the
relaxation by ``scipy.optimize.anderson`` (M = 10, alpha = 0.5, no line search) on the
preconditioned residual, ``ptc`` by implicit pseudo-time steps (docs/quasistatic.md 4.5.4),
``secant`` starts each increment from the previous increment's
displacement scaled to ``dt``. ``--start`` takes any checkpoint of the die (a quasi-static
run's own, e.g. a timed checkpoint of ``examples/die_1000.toml``) instead of ``qs_start.npz``.
``paired`` saves the states after each of ``-n`` increments along the shipped solver's path
from ``--start``, then solves one increment from each of them with the shipped solver and with
the ``--set``/``--const`` variant: the same problems for both, so that the comparison is not
lost in the chaos of two diverging paths (docs/quasistatic.md 4.5.2). ``--reuse`` takes the
states an earlier ``paired`` left in ``--work`` instead, so that two commits solve the same
problems (docs/performance.md, Levenberg-Marquardt's linear algebra).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("HEDGEHOG_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import attrs
import numpy as np
import studies

import hedgehog.integrators.quasistatic as qs
import hedgehog.io.checkpoint as ckm
from hedgehog import measures
from hedgehog.config import load_config
from hedgehog.runner import build_simulation
from hedgehog.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


#: the quasi-static config the commands build (``--config``): its particles must be the checkpoint's
CONFIG = [EXAMPLES / "die_1000.toml"]


def load_quasi_static(checkpoint: Path, **integrator: Any) -> Simulation:
    """The quasi-static simulation of ``CONFIG`` with the state of ``checkpoint`` (explicit or QS)."""
    sim = build_simulation(load_config(CONFIG[0]))
    if integrator:
        sim.integrator = attrs.evolve(sim.integrator, **integrator)
    return studies.restore_state(checkpoint, sim)


def prepare(args: argparse.Namespace) -> None:
    from hedgehog.runner.loop import run

    explicit = args.work / "explicit"
    t0 = time.perf_counter()
    run(load_config(EXAMPLES / "die_1000_explicit.toml"), explicit, progress=False, max_steps=27_000,
        overwrite=True)
    print(f"explicit, 27,000 steps: {time.perf_counter() - t0:.1f} s wall")
    sim = load_quasi_static(explicit / "checkpoint.npz")
    t0 = time.process_time()
    sim.step()
    inc = sim.last_increment
    print(f"first quasi-static increment: {time.process_time() - t0:.1f} s CPU, "
          f"{inc.iterations} evaluations, {inc.cuts} cuts")
    ckm.save(args.work / "qs_start.npz", sim)


class _Done(Exception):
    def __init__(self, trial: Any) -> None:
        self.trial = trial


def _anderson_relax(self: Any, tr: Any, budget: int) -> Any:
    """The relaxation replaced by Anderson mixing on ``R / k`` (forces, moments) and the length mismatch."""
    import scipy.optimize as so

    from hedgehog.stiffness import local_stiffness

    pb, n = self.problem, self.n
    stop = self.evaluations + budget
    k = local_stiffness(pb.topology, tr.ev, pb.spike_stiffness, self.floor).reshape(n, 3)
    kc, kp = k[:, :2].ravel(), k[:, 2] * self.integ.rotation_weight(self.r)
    best = [tr]

    def f(x: np.ndarray) -> np.ndarray:
        c, phi, length = x[:2 * n].reshape(n, 2), x[2 * n:3 * n], x[3 * n:]
        t = self.trial(c.copy(), phi.copy(), length.copy())
        if t.merit < best[0].merit:
            best[0] = t
        if self.converged(t) or self.evaluations >= stop:
            raise _Done(t)
        return np.concatenate([t.ev.particle_force.ravel() / kc, t.ev.moment / kp, t.ev.length - length])

    while True:
        x0 = np.concatenate([best[0].center.ravel(), best[0].rotation, best[0].length])
        try:
            so.anderson(f, x0, alpha=0.5, M=10, maxiter=10**7, line_search=None, f_tol=1e-300)
        except _Done as done:
            return done.trial if self.converged(done.trial) else best[0]
        except (so.NoConvergence, np.linalg.LinAlgError, ValueError):
            continue


def _ptc_relax(self: Any, tr: Any, budget: int) -> Any:
    """The relaxation replaced by pseudo-transient continuation: implicit pseudo-time steps.

    Each step is Newton's damped step ``(K / delta - dR/dx) dx = R`` (``mu = 1 / delta``), taken
    without a merit test; ``delta`` follows switched evolution relaxation
    (Kelley and Keyes 1998), ``delta <- delta |R_old| / |R_new|`` within ``PTC``'s ``[delta_min,
    delta_max]`` (fixed where the two are equal), from its ``delta0``.
    """
    stop = self.evaluations + budget
    delta = PTC["delta0"]
    while self.evaluations < stop and not self.converged(tr):
        new = self.damped_step(tr, self.linearise(tr), 1.0 / delta)
        if new is None:
            delta = max(delta / 10.0, PTC["delta_min"])
            continue
        delta = min(max(delta * tr.merit / max(new.merit, 1e-300), PTC["delta_min"]), PTC["delta_max"])
        tr = new
    return tr


#: the ``ptc`` variant's pseudo-time steps (``--ptc delta0,delta_min,delta_max``), in units of a
#: relaxation step (``delta = 1``: each particle moves its force over its contact stiffness)
PTC = {"delta0": 1.0, "delta_min": 0.1, "delta_max": 1e8}


def _secant(previous: dict[str, Any]) -> Any:
    plain = qs._Increment.solve

    def solve(self: Any) -> Any:
        if "center" not in previous:
            return plain(self)
        start, s = self.problem.configuration, self.dt / previous["dt"]
        tr = self.trial(start.center + s * previous["center"], start.rotation + s * previous["rotation"],
                        start.length + s * previous["length"])
        if not self.converged(tr):
            tr = self.newton(tr, self.integ.max_iterations)
        if not self.converged(tr):
            tr = self.relax(tr, self.integ.max_iterations - self.evaluations)
        return tr

    return solve


def _value(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def increments(args: argparse.Namespace) -> None:
    for item in args.const:
        name, value = item.split("=")
        setattr(qs.QuasiStatic, name, _value(value))
    previous: dict[str, Any] = {}
    if args.variant == "anderson":
        qs._Increment.relax = _anderson_relax  # type: ignore[method-assign]
    elif args.variant == "ptc":
        values = [float(x) for x in args.ptc.split(",")]
        PTC.update(zip(("delta0", "delta_min", "delta_max"), values, strict=True))
        qs._Increment.relax = _ptc_relax  # type: ignore[method-assign]
    elif args.variant == "secant":
        qs._Increment.solve = _secant(previous)  # type: ignore[method-assign]
    sim = load_quasi_static(args.start or args.work / "qs_start.npz",
                            **{k: _value(v) for k, v in (s.split("=") for s in args.set)})
    total, evaluations = 0.0, 0
    for i in range(args.n):
        before = sim.state.center.copy(), sim.state.rotation.copy(), sim.state.length.copy()
        t0 = time.process_time()
        sim.step()
        cpu = time.process_time() - t0
        inc = sim.last_increment
        previous.update(center=sim.state.center - before[0], rotation=sim.state.rotation - before[1],
                        length=sim.state.length - before[2], dt=inc.dt)
        total += cpu
        evaluations += inc.iterations
        print(f"increment {i}: {cpu:.2f} s CPU, {inc.iterations} evaluations, {inc.cuts} cuts, "
              f"residual {inc.residual:.2e} f_ref (total {total:.1f} s, {evaluations} evaluations); "
              f"step {sim.state.timestep}, D = {measures.relative_density(sim):.4f}, "
              f"punch force {measures.punch_force(sim):.3g} N/m{_balance(sim)}", flush=True)
        if args.keep:
            ckm.save(args.work / f"after_{sim.state.timestep}.npz", sim)


def _balance(sim: Simulation) -> str:
    """The walls' vertical forces: the side walls' share and the imbalance, over the punch force."""
    f = measures.wall_force_by_name(sim)
    top = float(f["top"][1])
    if top == 0.0:
        return ""
    side = float(f["left"][1] + f["right"][1])
    total = sum(float(v[1]) for v in f.values())
    return (f", F_bottom/F_top {-float(f['bottom'][1]) / top:.4f}, side share {-side / top:.4f}, "
            f"|sum F_y|/F_top {abs(total / top):.2e}")


def paired(args: argparse.Namespace) -> None:
    """One increment from each of ``-n`` states on the shipped path, shipped against the variant."""
    start = args.start or args.work / "qs_start.npz"
    states = [args.work / f"paired_{i}.npz" for i in range(args.n)]
    if not (args.reuse and all(path.exists() for path in states)):
        sim = load_quasi_static(start)
        for path in states:
            ckm.save(path, sim)
            sim.step()
    changes = {k: _value(v) for k, v in (s.split("=") for s in args.set)}
    consts = {k: _value(v) for k, v in (s.split("=") for s in args.const)}
    shipped = {k: getattr(qs.QuasiStatic, k) for k in consts}
    totals = {"shipped": [0, 0.0], "variant": [0, 0.0]}
    for path in states:
        for name, const, evolve in (("shipped", shipped, {}), ("variant", consts, changes)):
            for k, v in const.items():
                setattr(qs.QuasiStatic, k, v)
            s = load_quasi_static(path, **evolve)
            t0 = time.process_time()
            s.step()
            cpu = time.process_time() - t0
            inc = s.last_increment
            totals[name][0] += inc.iterations
            totals[name][1] += cpu
            print(f"increment {s.state.timestep} ({name}): {inc.iterations} evaluations, {inc.cuts} cuts, "
                  f"{cpu:.1f} s CPU", flush=True)
    for name, (ev, cpu) in totals.items():
        print(f"{name}: {ev} evaluations, {cpu:.1f} s CPU over {args.n} increments")


def newton_probe(args: argparse.Namespace) -> None:
    """Full Newton steps (damping 1e-8 K) from the start state moved by a random ``--eps`` (m)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from hedgehog.stiffness import jacobian, local_stiffness

    sim = load_quasi_static(args.work / "qs_start.npz")
    pb = sim.problem
    att = qs._Increment(sim.integrator, pb, 1e-9, 0.5)
    st = pb.configuration
    rng = np.random.default_rng(0)
    moved = st.center + args.eps * rng.standard_normal(st.center.shape)
    tr = att.trial(moved, st.rotation.copy(), st.length.copy())
    print(f"moved by {args.eps:g} m: worst {tr.worst:.3e} f_ref, {int(tr.ev.active.sum())} indented spikes")
    for it in range(args.steps):
        jac = jacobian(pb.topology, tr.ev, pb.tangent(tr.ev, att.dt))
        k = np.concatenate([local_stiffness(pb.topology, tr.ev, pb.spike_stiffness, att.floor),
                            np.ones(len(tr.length))])
        keep = np.concatenate([np.arange(att.nq), att.nq + np.flatnonzero(tr.ev.active)])
        drop = np.setdiff1d(np.arange(jac.shape[0]), keep)
        dx = np.empty(jac.shape[0])
        dx[drop] = tr.residual[drop]
        jk = jac[keep]
        dx[keep] = spla.spsolve((sp.diags(1e-8 * k[keep]) - jk[:, keep]).tocsc(),
                                tr.residual[keep] + jk[:, drop] @ dx[drop])
        dq = dx[:att.nq].reshape(att.n, 3)
        new = att.trial(tr.center + dq[:, :2], tr.rotation + dq[:, 2], tr.length + dx[att.nq:])
        changed = int(np.sum(new.ev.active != tr.ev.active))
        print(f"step {it}: worst {new.worst:.3e} f_ref, contacts changed {changed}")
        tr = new


def relax_cost(args: argparse.Namespace) -> None:
    """CPU ms per relaxation iteration (Newton off), the preconditioner every 1 and every 10 iterations."""
    sim = load_quasi_static(args.work / "qs_start.npz")
    pb = sim.problem
    integ = attrs.evolve(sim.integrator, newton_every=10**9)
    out: dict[int, list[float]] = {1: [], 10: []}
    for _ in range(args.rounds):
        for every in out:
            qs.QuasiStatic.STIFFNESS_EVERY = every
            att = qs._Increment(integ, pb, integ.dt, integ.momentum)
            st = pb.configuration
            tr = att.trial(st.center.copy(), st.rotation.copy(), st.length.copy())
            t0 = time.process_time()
            att.relax(tr, args.iterations)
            out[every].append(1e3 * (time.process_time() - t0) / args.iterations)
    for every, ms in out.items():
        print(f"preconditioner every {every:2d}: {', '.join(f'{m:.2f}' for m in ms)} ms per iteration")


def newton_cost(args: argparse.Namespace) -> None:
    """CPU ms of Newton's parts on the same iterates: ``--rounds`` iterates (the start state's centres
    moved by a seeded random ``--eps`` m), each linearised and stepped at three dampings
    (``newton_step`` of the config; Levenberg-Marquardt in die_1000), beside a trial evaluation alone:
    a commit's cost per Newton iteration, on problems that do not depend on its rounding."""
    sim = load_quasi_static(args.start or args.work / "qs_start.npz",
                            **{k: _value(v) for k, v in (s.split("=") for s in args.set)})
    pb = sim.problem
    lm = sim.integrator.newton_step == "lm"
    st = pb.configuration
    tangents = args.tangents.split(",")
    names = list(dict.fromkeys(tangents))
    times: dict[str, list[float]] = {"evaluation": [], **{f"linearise ({t})": [] for t in names},
                                     "damped step": []}
    sizes = []
    for r in range(args.rounds):
        att = qs._Increment(sim.integrator, pb, sim.integrator.dt, 0.5)
        rng = np.random.default_rng(r)
        moved = st.center + args.eps * rng.standard_normal(st.center.shape)
        t0 = time.process_time()
        tr = att.trial(moved, st.rotation.copy(), st.length.copy())
        times["evaluation"].append(time.process_time() - t0)
        for name in tangents:
            qs.QuasiStatic.TANGENT = name
            t1 = time.process_time()
            lin = att.linearise(tr)
            times[f"linearise ({name})"].append(time.process_time() - t1)
        t2 = time.process_time()
        for mu in (1e-4, 1e-3, 1e-2):
            att.damped_step(tr, lin, mu, lm)
        t3 = time.process_time()
        times["damped step"].append((t3 - t2) / 3)
        sizes.append(len(lin.keep))
    print(f"{args.rounds} iterates moved by {args.eps:g} m, {min(sizes)}-{max(sizes)} unknowns solved "
          f"together, newton_step {sim.integrator.newton_step!r}")
    for name, values in times.items():
        ms = 1e3 * np.asarray(values[1:] if len(values) > 1 else values)
        print(f"  {name}: median {np.median(ms):.2f} ms (min {ms.min():.2f}, max {ms.max():.2f})")
    for name in names:
        per = 1e3 * (np.median(times[f"linearise ({name})"][1:]) + 1.5 * np.median(times["damped step"][1:]))
        print(f"  a Newton iteration (a linearisation ({name}) and 1.5 damped steps, each with its "
              f"evaluation): {per:.1f} ms")


def lbfgs_cost(args: argparse.Namespace) -> None:
    """CPU ms per evaluation of L-BFGS-B on the trial energy (``minimiser = "lbfgs"``: a trial, the energy's
    drive and ``U``, SciPy's update) against an explicit step of ``examples/die_1000_explicit.toml`` on
    the same state, alternating ``--rounds`` times (docs/performance.md)."""
    start = args.start or args.work / "qs_start.npz"
    sim = load_quasi_static(start, minimiser="lbfgs")
    explicit = build_simulation(load_config(EXAMPLES / "die_1000_explicit.toml"))
    explicit = studies.restore_state(start, explicit)
    pb, integ = sim.problem, sim.integrator
    lb, ex = [], []
    for _ in range(args.rounds):
        att = qs._Increment(integ, pb, integ.dt, integ.momentum)
        st = pb.configuration
        tr = att.trial(st.center + pb.boundary.flow_velocity(st.center, st.wall_p0) * integ.dt,
                       st.rotation.copy(), st.length.copy())
        t0 = time.process_time()
        end = att.minimise_energy(tr)
        lb.append(1e3 * (time.process_time() - t0) / max(att.evaluations - 1, 1))
        arrays, meta = ckm.capture(explicit)
        t0 = time.process_time()
        for _ in range(args.steps):
            explicit.step()
        ex.append(1e3 * (time.process_time() - t0) / args.steps)
        ckm.restore_snapshot((arrays, meta), explicit)
    print(f"L-BFGS-B: {att.evaluations - 1} evaluations to a worst residual of {end.worst:.2g} f_ref; "
          f"ms per evaluation {', '.join(f'{m:.2f}' for m in lb)}")
    print(f"explicit step: ms {', '.join(f'{m:.2f}' for m in ex)}; "
          f"ratio (medians) {float(np.median(lb)) / float(np.median(ex)):.2f}")


def hold(args: argparse.Namespace) -> None:
    """The model's own dynamics with the walls held: the explicit scheme of ``--explicit`` (laws committed
    every step, background ``"none"``) from ``--start``, after the punch has moved ``--move`` m (by the
    punch alone, or with ``--affine`` the die's affine flow carrying the particles along), with the
    energy books ``source = dE_el + dW_p + dW_f + drag`` (J/m): zero for contact forces with a potential,
    and what the forces did on the particles' moves otherwise (docs/quasistatic.md 4.5.14)."""
    sim = build_simulation(load_config(args.explicit))
    sim = studies.restore_state(args.start or args.work / "qs_start.npz", sim)
    walls, st = sim.boundary, sim.state
    top = walls.require_die("hold").top
    walls.override_background("die" if args.affine else "none")
    if args.move > 0:
        y0 = walls.p0[top, 1]
        walls.set_velocity(top, np.array([0.0, -abs(args.velocity)]))
        while y0 - walls.p0[top, 1] < args.move - 1e-12:
            sim.step()
    walls.override_background("none")
    for w in range(len(walls)):
        walls.set_velocity(w, np.zeros(2))
    sim.integrator = attrs.evolve(sim.integrator, dt=sim.integrator.dt * args.dt_factor)
    integ = sim.integrator
    rt, rr, dt = integ.translational_resistance, integ.rotational_resistance, integ.dt
    f_ref = sim.problem.reference_force
    print(f"{sim.n_particles} particles, D = {measures.relative_density(sim):.4f}, dt = {dt:.4g} s, "
          f"r_t = {rt:.4g} N s/m^2, r_r = {rr:.4g} N s; the walls held")
    c0, r0 = st.center.copy(), st.rotation.copy()
    books0 = (st.elastic_energy, st.plastic_work, st.friction_work)
    drag = 0.0
    t0 = time.process_time()
    for i in range(args.steps + 1):
        ev = sim.step()
        if i == 0:
            books0 = (st.elastic_energy, st.plastic_work, st.friction_work)
        else:
            drag += float(np.sum(ev.particle_force ** 2) / rt + np.sum(ev.moment ** 2) / rr) * dt
        if i % args.every == 0:
            r = qs.residuals(ev, f_ref)
            de, dp, df = (st.elastic_energy - books0[0], st.plastic_work - books0[1],
                          st.friction_work - books0[2])
            turned = np.percentile(np.abs(st.rotation - r0), 99)
            print(f"{i:7d} steps ({i * dt:8.1f} s): worst {r.max():.3g} f_ref, {(r > 1e-3).sum():4d} above "
                  f"1e-3; punch {walls.force[top, 1]:8.4g} N/m; E_el {st.elastic_energy:.4g} (d {de:+.3g}), "
                  f"dW_p {dp:.3g}, dW_f {df:.3g}, drag {drag:.3g}, source {de + dp + df + drag:+.3g} J/m; "
                  f"moved <= {np.abs(st.center - c0).max():.3g} m, turned {turned:.3g} rad "
                  f"(99th percentile); {time.process_time() - t0:.0f} s CPU", flush=True)


def stability(args: argparse.Namespace) -> None:
    """The linear stability of ``--start``'s committed state under the model's overdamped dynamics
    ``dq/dt = M R(q)`` (``M = diag(1/r_t, 1/r_t, 1/r_r)`` of ``--explicit``), the lengths slaved to the
    positions (``l = G(q, l)``, as at convergence): the eigenvalues (1/s) of ``M J``, ``J`` the exact
    Jacobian of :mod:`hedgehog.stiffness` with the lengths eliminated, with the laws' own tangent and with
    every loaded spike elastic. An equilibrium is stable where every real part is negative (rattlers
    give zeros); docs/quasistatic.md 4.5.14."""
    import scipy.linalg as la
    import scipy.sparse.linalg as spla

    from hedgehog import stiffness

    sim = load_quasi_static(args.start or args.work / "qs_start.npz")
    explicit = build_simulation(load_config(args.explicit)).integrator
    rt, rr = explicit.translational_resistance, explicit.rotational_resistance
    ev = sim.evaluate()
    t = sim.topology
    nq = 3 * t.n_particles
    print(f"{t.n_particles} particles, D = {measures.relative_density(sim):.4f}, worst residual "
          f"{qs.residuals(ev, sim.problem.reference_force).max():.3g} f_ref, r_t = {rt:.4g}, r_r = {rr:.4g}")
    modulus = float(np.max(sim.problem.spike_stiffness * t.ref_length / t.cross_section))
    for label, tangent in (("the laws' tangent", sim.tangent(ev)), ("elastic", np.full(t.n_spikes, modulus))):
        jac = stiffness.jacobian(t, ev, tangent).tocsc()
        j_qq, j_ql = jac[:nq, :nq].toarray(), jac[:nq, nq:]
        j_lq, j_ll = jac[nq:, :nq], jac[nq:, nq:]
        reduced = j_qq - (j_ql @ spla.spsolve(j_ll.tocsc(), j_lq.tocsc())).toarray()
        mobility = np.tile([1.0 / rt, 1.0 / rt, 1.0 / rr], t.n_particles)
        w = la.eigvals(mobility[:, None] * reduced)
        w = w[np.argsort(-w.real)]
        print(f"  {label}: the largest real parts {', '.join(f'{x.real:.3g}' for x in w[:4])} 1/s; "
              f"{int(np.sum(w.real > 1e-9))} above 1e-9; the most negative {w.real.min():.3g}")


def lag(args: argparse.Namespace) -> None:
    """The explicit frozen step's period-2 oscillation: the spikes of ``--start`` whose length alternates
    in sign from step to step by more than 1e-4 m over 12 steps of ``--explicit``, after ``--steps`` steps
    (the walls moving as the checkpoint's stage moves them, or held with ``--hold``; docs/quasistatic.md
    4.5.14)."""
    sim = build_simulation(load_config(args.explicit))
    sim = studies.restore_state(args.start or args.work / "qs_start.npz", sim)
    walls = sim.boundary
    top = walls.require_die("lag").top
    if args.hold:
        walls.override_background("none")
        for w in range(len(walls)):
            walls.set_velocity(w, np.zeros(2))
    for _ in range(args.steps):
        sim.step()
    lengths, punch = [], []
    for _ in range(12):
        sim.step()
        lengths.append(sim.state.length.copy())
        punch.append(walls.force[top, 1])
    d = np.diff(np.array(lengths), axis=0)
    alternate = np.all(d[1:] * d[:-1] < 0, axis=0) & (np.abs(d).min(axis=0) > 1e-4)
    indented = int(np.sum((sim.state.partner >= 0) | (sim.state.wall >= 0)))
    largest = float(np.abs(d[:, alternate]).max()) if alternate.any() else 0.0
    mode = "held" if args.hold else "moving"
    print(f"D = {measures.relative_density(sim):.4f} ({mode}): {int(alternate.sum())} of {indented} indented "
          f"spikes alternate by more than 1e-4 m every step (largest {largest:.3g} m); "
          f"punch force over the last 6 steps {', '.join(f'{f:.4g}' for f in punch[-6:])} N/m")


START_HELP = "a checkpoint of the die to start from (default: qs_start.npz)"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, default=CONFIG[0],
                   help="the quasi-static config whose die the checkpoints hold (default: die_1000.toml)")
    p.add_argument("--work", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "qs_near_jamming")
    sub = p.add_subparsers(dest="what", required=True)
    sub.add_parser("prepare")
    inc = sub.add_parser("increments")
    inc.add_argument("-n", type=int, default=4)
    inc.add_argument("--set", action="append", default=[], help="an integrator field, e.g. momentum=0.9")
    inc.add_argument("--const", action="append", default=[],
                     help="a QuasiStatic constant, e.g. STIFFNESS_EVERY=1")
    inc.add_argument("--variant", choices=("shipped", "anderson", "secant", "ptc"), default="shipped")
    inc.add_argument("--ptc", default="1,0.1,1e8", help="the ptc variant's delta0,delta_min,delta_max")
    inc.add_argument("--start", type=Path, help=START_HELP)
    inc.add_argument("--keep", action="store_true",
                     help="save the state after each increment as --work/after_STEP.npz")
    pair = sub.add_parser("paired")
    pair.add_argument("-n", type=int, default=6)
    pair.add_argument("--start", type=Path, help=START_HELP)
    pair.add_argument("--set", action="append", default=[], help="the variant's integrator field")
    pair.add_argument("--const", action="append", default=[], help="the variant's QuasiStatic constant")
    pair.add_argument("--reuse", action="store_true",
                      help="solve from the states an earlier `paired` left in --work (another commit)")
    probe = sub.add_parser("newton-probe")
    probe.add_argument("--eps", type=float, default=1e-7)
    probe.add_argument("--steps", type=int, default=5)
    ncost = sub.add_parser("newton-cost")
    ncost.add_argument("--start", type=Path, help=START_HELP)
    ncost.add_argument("--rounds", type=int, default=21)
    ncost.add_argument("--eps", type=float, default=1e-3)
    ncost.add_argument("--set", action="append", default=[], help="an integrator field, e.g. newton_step=lm")
    ncost.add_argument("--tangents", default="compiled",
                       help="QuasiStatic.TANGENT values to time, alternating on each iterate: numpy,compiled")
    lcost = sub.add_parser("lbfgs-cost")
    lcost.add_argument("--start", type=Path, help=START_HELP)
    lcost.add_argument("--rounds", type=int, default=5)
    lcost.add_argument("--steps", type=int, default=200, help="explicit steps per round")
    held = sub.add_parser("hold")
    held.add_argument("--start", type=Path, help=START_HELP)
    held.add_argument("--explicit", type=Path, default=EXAMPLES / "die_1000_explicit.toml",
                      help="the explicit config of the same die (default: die_1000_explicit.toml)")
    held.add_argument("--move", type=float, default=0.0, help="m the punch moves before it is held")
    held.add_argument("--velocity", type=float, default=0.01, help="m/s of the punch while it moves")
    held.add_argument("--affine", action="store_true",
                      help="move the particles with the die's affine flow while the punch moves (as the "
                           "quasi-static first iterate does), not by the punch alone")
    held.add_argument("--steps", type=int, default=20000)
    held.add_argument("--every", type=int, default=2000)
    held.add_argument("--dt-factor", type=float, default=1.0, help="the explicit dt times this")
    stab = sub.add_parser("stability")
    stab.add_argument("--start", type=Path, help=START_HELP)
    stab.add_argument("--explicit", type=Path, default=EXAMPLES / "die_1000_explicit.toml",
                      help="the explicit config whose r_t, r_r give the mobility "
                           "(default: die_1000_explicit.toml)")
    lagged = sub.add_parser("lag")
    lagged.add_argument("--start", type=Path, help=START_HELP)
    lagged.add_argument("--explicit", type=Path, default=EXAMPLES / "die_1000_explicit.toml",
                        help="the explicit config of the die (default: die_1000_explicit.toml)")
    lagged.add_argument("--hold", action="store_true", help="hold the walls (background none)")
    lagged.add_argument("--steps", type=int, default=0, help="steps before the 12 that are looked at")
    cost = sub.add_parser("relax-cost")
    cost.add_argument("--rounds", type=int, default=3)
    cost.add_argument("--iterations", type=int, default=400)
    args = p.parse_args()
    CONFIG[0] = args.config
    args.work.mkdir(parents=True, exist_ok=True)
    commands = {"prepare": prepare, "increments": increments, "newton-probe": newton_probe,
                "relax-cost": relax_cost, "paired": paired, "newton-cost": newton_cost,
                "lbfgs-cost": lbfgs_cost, "hold": hold,
                "stability": stability, "lag": lag}
    commands[args.what](args)


if __name__ == "__main__":
    main()
