"""Equilibrium at every load increment, docs/model.md §6: the quasi-static integrator.

One step is one load increment ``k -> k+1``. The walls move by their prescribed motion over
``dt`` (the punch by ``v dt``) and stay there; then the particle centres and rotations, and
the spike lengths that form the edges, are solved for until every particle is in static
equilibrium and the lengths are consistent. Every trial is evaluated from the committed
state ``H_k`` (:meth:`Simulation.evaluate <hedgehog.simulation.Simulation.evaluate>` commits
nothing); the converged evaluation is what the simulation commits, ``H_{k+1}``.

Converged (§6.4): every particle has ``|F_p| <= tol f_ref`` and ``|m_p| <= tol f_ref R_p``
(``f_ref = sigma_y A`` of its spikes, ``R_p`` its enveloping radius), and every spike's length
agrees with the one the evaluation gives it to ``tol (sigma_y / E) L`` (a length error moves a
force by ``E A dl / L``). A particle without load is converged.

The solver (measured in docs/quasistatic.md, where the alternatives are compared):

1. Damped Newton on ``R(q, l) = 0`` with the exact contact stiffness of
   :mod:`hedgehog.stiffness` (sparse LU, SciPy), a step limit and a backtracking line search;
   from the committed positions or, with ``background = "die"``, from the die's affine flow.
   The damping (``newton_step``) shifts the Jacobian by each unknown's contact stiffness
   (``"shifted"``) or is Levenberg-Marquardt's on the scaled residual (``"lm"``), whose step
   descends for any damping large enough.
2. Where Newton stalls (contacts opening and closing, near-singular loose packings),
   pseudo-time relaxation with the walls frozen: the explicit overdamped step, each
   particle's step scaled by its own contact stiffness, heavy-ball momentum restarted when
   the power turns negative. The contact forces of the hedgehog model are not the gradient
   of an energy (a spike's force acts along its own axis, no moment on its owner), so the
   relaxation can circle an equilibrium it cannot settle into; every ``newton_every``
   iterations Newton starts again from the running average of the relaxation's iterates,
   which sits near the centre of such a cycle. Where that Newton attempt does not converge
   but ends closer to equilibrium than the relaxation's iterate (a smaller worst residual;
   with Levenberg-Marquardt, below a tenth of it), the relaxation continues from it, at rest,
   with the average restarted there. With ``newton_from = "iterate"`` Newton starts from the
   relaxation's own iterate instead, and the relaxation, without momentum, always goes on from
   Newton's end: the forces have no potential (docs/quasistatic.md 4.5.10), and near jamming a long
   relaxation circulates rather than settles. With ``relaxation = "energy"`` it descends the
   spikes' trial energy instead, which has a potential (4.5.11); ``minimiser = "lbfgs"`` minimises
   that energy with SciPy's L-BFGS-B before Newton, ``"stalled"`` once inside the relaxation
   after it has stalled (4.5.13).
3. An increment that does not converge within ``max_iterations`` evaluations is halved and
   retried from ``H_k``, up to ``max_cuts`` times, each retry with the relaxation's momentum
   raised to ``1 - (1 - momentum) / 2`` (0.5, 0.75, 0.875, ...): where the relaxation circles a
   contact that opens and closes, heavier momentum carries it through (measured on
   ``paper_poc_qs``, docs/quasistatic.md); then :class:`ConvergenceError` names the
   increment, the worst particle and its residual. The smallest increment is ``dt / 2^max_cuts``.
   With ``relax_from_cut = n`` the attempts at fewer than ``n`` halvings are Newton alone, cut as
   soon as Newton stalls.
4. With ``grow_after = n > 0`` the cut is kept (adaptive increments, as implicit finite-element
   codes cut back and grow again): the next increment starts at the size, and the momentum,
   the last one converged at, and the size doubles back toward ``dt`` after ``n`` increments
   in a row converged at it without a cut. Where an increment's full size fails only because
   of its size (friction's stick-slip: docs/quasistatic.md 4.5.5), this spares each later
   increment a failed attempt of ``max_iterations`` evaluations. The level and the count are
   part of the state (:attr:`State.increment_level <hedgehog.state.State.increment_level>`),
   so a restart continues them exactly. ``grow_after = 0`` (the default): every increment
   starts at ``dt``.

Inertial relaxation (FIRE, FIRE 2.0) was tried first and fails here: with a non-symmetric
stiffness the damped second-order dynamics flutter (complex eigenvalues of the stiffness whose
square roots have positive real parts) and never settle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar, Literal

import attrs
import numpy as np

from hedgehog._validate import number, one_of, positive_finite
from hedgehog.errors import SimulationError, ValidationError
from hedgehog.integrators import IncrementProgress, Integrator, Problem, kernels
from hedgehog.state import Configuration, State
from hedgehog.step import Evaluation, Increment


class ConvergenceError(SimulationError):
    """A load increment found no equilibrium within its iteration limit, even after the cuts."""

    def __init__(self, message: str, increment: int, particle: int, residual: float) -> None:
        self.increment = increment
        self.particle = particle
        self.residual = residual
        super().__init__(message)


def _to_dt(value: Any) -> float:
    return float(number("integrator.dt", value))


def _to_tolerance(value: Any) -> float:
    return float(number("integrator.tolerance", value))


def _to_momentum(value: Any) -> float:
    return float(number("integrator.momentum", value))


def _to_step_limit(value: Any) -> float:
    return float(number("integrator.step_limit", value))


def _positive(instance: object, attribute: attrs.Attribute, value: float) -> None:
    positive_finite(f"integrator.{attribute.name}", value)


def _optional_positive(instance: object, attribute: attrs.Attribute, value: float | None) -> None:
    if value is not None:
        positive_finite(f"integrator.{attribute.name}", value)


def _count(lo: int) -> Callable[[object, attrs.Attribute, int], None]:
    def check(instance: object, attribute: attrs.Attribute, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise ValidationError(f"integrator.{attribute.name}",
                                  f"must be an integer >= {lo}, got {value!r}")
    return check


def _fraction(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (math.isfinite(value) and 0.0 <= value < 1.0):
        raise ValidationError(f"integrator.{attribute.name}", f"must be in [0, 1), got {value!r}")


def _tolerance(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise ValidationError(f"integrator.{attribute.name}", f"must be in (0, 1), got {value!r}")


def _fallback(instance: QuasiStatic, attribute: attrs.Attribute, value: float | None) -> None:
    if value is not None and not (isinstance(value, int | float) and math.isfinite(value)
                                  and instance.tolerance < value < 1.0):
        raise ValidationError("integrator.fallback_tolerance",
                              f"must be None (off) or in (tolerance = {instance.tolerance:g}, 1), "
                              f"got {value!r}")


def residuals(ev: Evaluation, reference_force: np.ndarray) -> np.ndarray:
    """(N,) relative residual of each particle: ``max(|F_p| / f_ref, |m_p| / (f_ref R_p))`` (§6.4)."""
    force = np.hypot(ev.particle_force[:, 0], ev.particle_force[:, 1])
    moment = np.abs(ev.moment) / ev.geometry.radius
    return np.maximum(force, moment) / reference_force


@attrs.frozen(eq=False)
class _Trial:
    """One evaluated iterate of an increment: where, what, and how far from equilibrium."""

    center: np.ndarray
    rotation: np.ndarray
    length: np.ndarray
    ev: Evaluation
    residual: np.ndarray  #: (3N + S,) forces, moments, length mismatches
    merit: float          #: scaled 2-norm of ``residual``
    worst: float          #: the largest relative residual of §6.4 (forces, moments and lengths)
    particle: int         #: the particle with the largest force or moment residual


@attrs.define(eq=False)
class _Linear:
    """The Jacobian of one iterate, split into the unknowns solved together and those solved at once."""

    j_kk: Any          #: sparse dR/dx of the kept rows over the kept unknowns
    j_kd: Any          #: sparse dR/dx of the kept rows over the dropped unknowns
    k: np.ndarray      #: (3N + S,) each unknown's contact stiffness (1 for the lengths)
    keep: np.ndarray   #: the positions, the rotations and the indented spikes' lengths
    drop: np.ndarray   #: the lengths of the spikes that are not indented
    weight: np.ndarray  #: (len(keep),) the merit's scale of each kept row (1/N, 1/(N m), 1/m)
    _scaled: Any = None     #: ``A = diag(weight) j_kk`` (CSC, sorted)
    _augmented: Any = None  #: the upper triangle of ``[[-I, A], [A^T, mu D]]`` (CSC)
    _where: Any = None      #: positions of ``mu D``'s diagonal in ``_augmented.data``
    _factor: Any = None     #: QDLDL's factorisation of the last damped system

    def scaled(self) -> Any:
        """Sparse ``A = diag(weight) j_kk``, the Jacobian of the merit's residual (Levenberg-Marquardt)."""
        if self._scaled is None:
            a = self.j_kk.copy()
            a.sort_indices()
            a.data *= self.weight[a.indices]
            a.eliminate_zeros()
            self._scaled = a
        return self._scaled

    def column_norms(self) -> np.ndarray:
        """``diag(A^T A)``: the squared norm of each column of :meth:`scaled`."""
        a = self.scaled()
        return np.bincount(np.repeat(np.arange(a.shape[1]), np.diff(a.indptr)), weights=a.data ** 2,
                           minlength=a.shape[1])

    def least_squares(self, mu: float, d: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``dx`` minimising ``|A dx + b|^2 + mu dx^T diag(d) dx`` (``mu d > 0``): the damped step.

        Solved as the augmented system ``[[-I, A], [A^T, mu D]] [r; dx] = [-b; 0]`` (``r = A dx + b``),
        which is symmetric quasi-definite: LDL^T exists for every symmetric ordering (QDLDL, AMD,
        no pivoting), its pattern is that of ``A`` (the normal equations ``A^T A + mu D`` fill in
        the neighbours of neighbours), and its conditioning is that of ``A``, not its square. Every
        damping of one linearisation has the same pattern, so only the first is analysed; later
        ones refactorise the numbers only. RuntimeError where the factorisation breaks down.
        """
        import qdldl
        import scipy.sparse as sp

        a = self.scaled()
        m, n = a.shape
        if self._augmented is None:
            indptr = np.concatenate([np.arange(m + 1), m + a.indptr[1:] + np.arange(1, n + 1)])
            indices = np.empty(indptr[-1], dtype=np.int64)
            data = np.empty(indptr[-1])
            indices[:m], data[:m] = np.arange(m), -1.0
            self._where = indptr[m + 1:] - 1
            body = np.ones(indptr[-1], dtype=bool)
            body[:m] = False
            body[self._where] = False
            indices[body] = a.indices
            data[body] = a.data
            indices[self._where] = m + np.arange(n)
            self._augmented = sp.csc_matrix((data, indices, indptr), shape=(m + n, m + n))
        aug = self._augmented
        aug.data[self._where] = mu * d
        if self._factor is None:
            self._factor = qdldl.Solver(aug, upper=True)
        else:
            self._factor.update(aug, upper=True)
        return self._factor.solve(np.concatenate([-b, np.zeros(n)]))[m:]


class _Increment:
    """The equilibrium problem of one load increment: the walls at ``k+1``, iterates from ``H_k``."""

    def __init__(self, integ: QuasiStatic, problem: Problem, dt: float, momentum: float,
                 may_stall: bool = False, relax: bool = True) -> None:
        self.integ, self.problem, self.dt, self.momentum = integ, problem, dt, momentum
        self.relax_allowed = relax  #: where Newton stalls, relax (else the attempt ends there)
        self.cut_left = may_stall  #: a cut is left after this attempt
        #: this attempt may give up early where it stalls (a cut is left after it)
        self.may_stall = may_stall and integ.stall_window > 0
        self.best, self.mark_best, self.mark_at = math.inf, math.inf, 0
        self.best_trial: _Trial | None = None  #: the attempt's trial with the smallest worst residual
        start = problem.configuration
        self.p0, self.p1 = problem.boundary.moved(start.wall_p0, start.wall_p1, dt)
        t = problem.topology
        self.n, self.nq = t.n_particles, 3 * t.n_particles
        self.r = float(np.mean(t.ref_length)) if t.n_spikes else 1.0
        f_ref = problem.reference_force
        self.scale = np.empty(self.nq)
        self.scale[0::3] = self.scale[1::3] = f_ref
        self.scale[2::3] = f_ref * self.r
        self.floor = float(np.min(problem.spike_stiffness)) if t.n_spikes else 1.0
        self.evaluations = 0
        self.mu = integ.MU_START

    def trial(self, center: np.ndarray, rotation: np.ndarray, length: np.ndarray) -> _Trial:
        pb = self.problem
        ev = pb.evaluate(Configuration(center, rotation, length, self.p0, self.p1), self.dt)
        self.evaluations += 1
        res, merit, worst, p = kernels.trial_measures(
            np.ascontiguousarray(ev.particle_force), np.ascontiguousarray(ev.moment), ev.geometry.radius,
            pb.reference_force, np.ascontiguousarray(ev.length), np.ascontiguousarray(length),
            pb.length_tolerance, self.scale)
        tr = _Trial(center, rotation, length, ev, res, float(merit), float(worst), int(p))
        if worst < self.best:
            self.best = worst
            if self.integ.fallback_tolerance is not None:
                self.best_trial = tr  # kept only when needed: holding a trial slows later evaluations
            if worst < self.mark_best / self.integ.STALL_FACTOR:
                self.mark_best, self.mark_at = worst, self.evaluations
        if pb.observers and self.evaluations % self.integ.REPORT_EVERY == 0:
            progress = IncrementProgress(pb.state.timestep + 1, self.dt, self.evaluations, worst,
                                         self.integ.tolerance)
            for observer in pb.observers:
                observer(progress)
        return tr

    def carries_load(self) -> bool:
        """Whether the committed state's walls carry a load its equilibrium resolves: the spike forces on
        the walls sum to more than ``N tol mean(f_ref)``, what the particles' residuals could account for."""
        st, pb = self.problem.state, self.problem
        on_wall = float(np.sum(st.force[st.wall >= 0]))
        return on_wall > self.integ.tolerance * float(np.sum(pb.reference_force))

    def converged(self, tr: _Trial) -> bool:
        return tr.worst <= self.integ.tolerance

    def spent(self, stop: int) -> bool:
        """Out of evaluations, or stalled: no tenfold fall (``STALL_FACTOR``) of the attempt's best
        worst residual in its last ``stall_window`` evaluations, where a cut is left (the increment
        is then halved, as after ``max_iterations``)."""
        return self.evaluations >= stop or (self.may_stall and
                                            self.evaluations - self.mark_at > self.integ.stall_window)

    def linearise(self, tr: _Trial) -> _Linear:
        """The Jacobian at ``tr`` split for :meth:`damped_step`, and each unknown's contact stiffness."""
        import scipy.sparse as sp

        pb, nq = self.problem, self.nq
        split, local = self.integ.tangent_operations()
        kk, kd = split(pb.topology, tr.ev, pb.tangent(tr.ev, self.dt))
        k = np.concatenate([local(pb.topology, tr.ev, pb.spike_stiffness, self.floor),
                            np.ones(len(tr.length))])
        # A length of a spike that is not indented has dR/dl = -1 alone in its row (G = l_free):
        # solved at once, the rest is the system of the positions and the indented lengths.
        keep = np.concatenate([np.arange(nq), nq + np.flatnonzero(tr.ev.active)])
        drop = nq + np.flatnonzero(~tr.ev.active)
        j_kk = sp.csc_matrix((kk[2], (kk[0], kk[1])), shape=(len(keep), len(keep)))
        j_kd = sp.csr_matrix((kd[2], (kd[0], kd[1])), shape=(len(keep), len(drop)))
        weight = np.concatenate([1.0 / self.scale, 1.0 / pb.length_tolerance[keep[nq:] - nq]])
        return _Linear(j_kk, j_kd, k, keep, drop, weight)

    def damped_step(self, tr: _Trial, lin: _Linear, mu: float, lm: bool = False) -> _Trial | None:
        """The trial after one damped Newton step from ``tr``, shortened to the step limit.

        ``lm``: Levenberg-Marquardt on the merit, the scaled residual ``A dx + b``
        (``A = W dR/dx``, ``W`` the merit's row scales): ``(A^T A + mu D) dx = -A^T b``, with ``D``
        the larger of ``diag(A^T A)`` and ``(W K)^2`` (``K`` each unknown's contact stiffness, so
        that a direction the residual hardly depends on, such as the free turn of a particle held
        by two opposite spikes, is damped too);
        ``mu -> 0`` is Newton's step, a large ``mu`` a short step down the merit's gradient, so
        a step that lowers the merit exists for every ``mu`` large enough (away from a
        stationary point), whether or not ``dR/dx`` is symmetric. Otherwise (shifted):
        ``(mu K - dR/dx) dx = R`` with ``K`` each unknown's contact stiffness, which turns into the
        preconditioned relaxation's step for a large ``mu`` (not a descent direction of the merit
        where the stiffness is not symmetric). The lengths of spikes that are not indented
        (``dR/dl = -1`` alone in their rows) are solved at once. None where the system is singular.
        """
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        integ, n, nq, r = self.integ, self.n, self.nq, self.r
        dx = np.empty(len(lin.k))
        try:
            if lm:
                w = lin.weight
                dx[lin.drop] = tr.residual[lin.drop]
                b = w * (tr.residual[lin.keep] + lin.j_kd @ dx[lin.drop])
                d = np.maximum(lin.column_norms(), (w * lin.k[lin.keep]) ** 2)
                dx[lin.keep] = lin.least_squares(mu, d, b)
            else:
                dx[lin.drop] = tr.residual[lin.drop] / (mu + 1.0)
                dx[lin.keep] = spla.spsolve((sp.diags(mu * lin.k[lin.keep]) - lin.j_kk).tocsc(),
                                            tr.residual[lin.keep] + lin.j_kd @ dx[lin.drop])
        except RuntimeError:
            return None
        if not np.all(np.isfinite(dx)):
            return None
        dq = dx[:nq].reshape(n, 3)
        dl = dx[nq:]
        limit = max(float(np.max(np.abs(dq[:, :2]), initial=0.0)) / (integ.step_limit * r),
                    float(np.max(np.abs(dq[:, 2]), initial=0.0)) / integ.step_limit,
                    float(np.max(np.abs(dl), initial=0.0)) / (integ.step_limit * r), 1.0)
        a = 1.0 / limit
        return self.trial(tr.center + a * dq[:, :2], tr.rotation + a * dq[:, 2], tr.length + a * dl)

    def newton(self, tr: _Trial, budget: int, iterations: int | None = None) -> _Trial:
        """Damped Newton from ``tr`` until converged, stalled or out of ``budget``.

        Each step is a :meth:`damped_step`. ``mu`` falls after a step that lowers the merit (the
        scaled norm of ``R``) and rises after one that does not; past the largest damping of the
        step in use (``newton_step``) Newton gives up.
        """
        integ = self.integ
        stop = self.evaluations + budget
        lm = integ.newton_step == "lm"
        for _ in range(integ.newton_iterations if iterations is None else iterations):
            if self.converged(tr) or self.spent(stop):
                return tr
            lin = self.linearise(tr)
            while True:
                new = self.damped_step(tr, lin, self.mu, lm)
                if new is not None and new.merit < tr.merit:
                    self.mu = max(self.mu / 3.0, integ.MU_MIN)
                    tr = new
                    break
                self.mu *= 10.0
                if self.spent(stop):
                    self.mu = integ.MU_START
                    return tr
                if self.mu > (integ.MU_MAX_LM if lm else integ.MU_MAX):
                    self.mu = integ.MU_START
                    return tr
        return tr

    def minimisable(self, tr: _Trial) -> bool:
        """Whether this attempt may minimise the spikes' trial energy (``minimiser`` not ``"none"``): its
        committed walls carry no resolved load, every law gives its trial energy, and nothing without a
        potential (friction, a body force) acts."""
        integ, pb = self.integ, self.problem
        return (integ.minimiser != "none" and integ.ENERGY_ROUNDS > 0
                and tr.ev.friction is None and (pb.external_force is None or not np.any(pb.external_force))
                and pb.trial_energy is not None and pb.trial_energy(tr.ev, self.dt) is not None
                and not self.carries_load())

    def minimise_energy(self, tr: _Trial) -> _Trial:
        """Minimise ``U = sum A L psi`` over the centres and rotations by L-BFGS-B (SciPy), the lengths held,
        then take the lengths the minimum gives; repeated while the worst residual falls.

        The gradient is :func:`hedgehog.stiffness.energy_drive`'s ``-Q``; the unknowns are the centres
        and the rotations times the mean spike length, all in metres, so that every component of the
        gradient is a force (N/m) and L-BFGS-B stops where each is below ``ENERGY_GRADIENT tol
        min(f_ref)``. Below jamming the minimum is a packing without
        overlaps, where the model's residual vanishes too; where the minimum carries load (or lies on
        a kink of the contact geometry, docs/quasistatic.md 4.5.12) the rounds stop falling and the
        increment goes on with Newton and the relaxation.
        """
        from scipy.optimize import minimize

        integ, pb, n = self.integ, self.problem, self.n
        drive = integ.energy_operation()
        trial_energy = pb.trial_energy
        assert trial_energy is not None
        scale = np.ones(self.nq)
        scale[2::3] = self.r
        gtol = integ.ENERGY_GRADIENT * integ.tolerance * float(np.min(pb.reference_force))
        x = np.column_stack([tr.center, tr.rotation]).ravel() * scale
        best = tr

        for _ in range(integ.ENERGY_ROUNDS):
            length = best.length if best is tr else best.ev.length

            def energy(x: np.ndarray, length: np.ndarray = length) -> tuple[float, np.ndarray]:
                q = (x / scale).reshape(n, 3)
                ev = self.trial(q[:, :2].copy(), q[:, 2].copy(), length).ev
                force, moment, _ = drive(pb.topology, ev, pb.spike_stiffness)
                u = trial_energy(ev, self.dt)
                return float(u if u is not None else 0.0), -np.column_stack([force, moment]).ravel() / scale

            left = integ.max_iterations - self.evaluations
            if left <= 1:
                break
            res = minimize(energy, x, jac=True, method="L-BFGS-B",
                           options={"maxcor": 20, "gtol": gtol, "ftol": 0.0, "maxfun": left, "maxiter": left})
            x = res.x
            q = (x / scale).reshape(n, 3)
            new = self.trial(q[:, :2].copy(), q[:, 2].copy(), length)
            if self.converged(new):
                return new
            if new.worst >= integ.ENERGY_ROUND_FALL * best.worst:
                return new if new.worst < best.worst else best
            best = new
        return best

    def relax(self, tr: _Trial, budget: int) -> _Trial:
        """Preconditioned relaxation with momentum; Newton from the running average every ``newton_every``."""
        integ, pb, n = self.integ, self.problem, self.n
        local_stiffness = integ.tangent_operations()[1]
        energy_drive = integ.energy_operation()
        on_energy = integ.relaxation == "energy" and not self.carries_load()
        since = 0  #: where the window of ``newton_from = "auto"`` starts: after the energy's
        stop = self.evaluations + budget
        ratio = integ.rotation_weight(self.r)
        c, phi, length = tr.center, tr.rotation, tr.length
        mean_c, mean_phi, mean_l = c.copy(), phi.copy(), length.copy()
        v_c, v_phi = np.zeros_like(c), np.zeros_like(phi)
        kick = integ.newton_from == "iterate"
        momentum = 0.0 if kick else self.momentum
        minimise = on_energy and integ.minimiser == "stalled"
        it = 0
        while not self.spent(stop):
            if minimise and self.evaluations - self.mark_at > integ.ENERGY_BLOCK_AFTER:
                minimise = False
                if self.minimisable(tr):
                    tr = self.minimise_energy(tr)
                    if self.converged(tr):
                        return tr
                    c, phi, length = tr.center.copy(), tr.rotation.copy(), tr.length.copy()
                    mean_c, mean_phi, mean_l = c.copy(), phi.copy(), length.copy()
                    v_c[:] = 0.0
                    v_phi[:] = 0.0
                    it = 0
                    continue
            if on_energy and self.evaluations - self.mark_at > integ.ENERGY_WINDOW:
                on_energy, since = False, self.evaluations
                v_c[:] = 0.0
                v_phi[:] = 0.0
            if (not kick and not on_energy and integ.newton_from == "auto"
                    and self.evaluations - max(self.mark_at, since) > integ.AUTO_WINDOW):
                kick, momentum = True, 0.0
                v_c[:] = 0.0
                v_phi[:] = 0.0
            if it % integ.STIFFNESS_EVERY == 0:
                k = local_stiffness(pb.topology, tr.ev, pb.spike_stiffness, self.floor).reshape(n, 3)
            if on_energy:
                force, moment, block = energy_drive(pb.topology, tr.ev, pb.spike_stiffness)
                if self.evaluations - self.mark_at > integ.ENERGY_BLOCK_AFTER:
                    block[:, [0, 1, 2], [0, 1, 2]] += k
                    block[:, 2, 2] *= ratio
                    step = np.linalg.solve(block, np.column_stack([force, moment])[:, :, None])[:, :, 0]
                    step_c, step_phi = step[:, :2], step[:, 2]
                else:
                    step_c = force / k[:, :2]
                    step_phi = moment / (k[:, 2] * ratio)
            else:
                force, moment = tr.ev.particle_force, tr.ev.moment
                step_c = force / k[:, :2]
                step_phi = moment / (k[:, 2] * ratio)
            # on the energy, a potential's descent: FIRE's restart, particle by particle
            c, phi = kernels.relaxation_step(
                np.ascontiguousarray(step_c), np.ascontiguousarray(step_phi), k, ratio,
                np.ascontiguousarray(force), np.ascontiguousarray(moment), on_energy,
                integ.ENERGY_MOMENTUM if on_energy else momentum, v_c, v_phi,
                integ.step_limit * self.r, integ.step_limit, c, phi)
            length = length + integ.LENGTH_MIXING * (tr.ev.length - length)
            tr = self.trial(c, phi, length)
            if self.converged(tr):
                return tr
            kernels.average(mean_c, c, integ.AVERAGE)
            kernels.average(mean_phi, phi, integ.AVERAGE)
            kernels.average(mean_l, length, integ.AVERAGE)
            it += 1
            if kick and it % integ.KICK_EVERY == 0:
                tr = self.newton(tr, max(0, stop - self.evaluations), integ.KICK_ITERATIONS)
                if self.converged(tr):
                    return tr
                c, phi, length = tr.center.copy(), tr.rotation.copy(), tr.length.copy()
                v_c[:] = 0.0
                v_phi[:] = 0.0
            elif not kick and it % integ.newton_every == 0:
                polished = self.newton(self.trial(mean_c.copy(), mean_phi.copy(), mean_l.copy()),
                                       max(0, stop - self.evaluations))
                if self.converged(polished):
                    return polished
                below = integ.CONTINUE_BELOW_LM if integ.newton_step == "lm" else integ.CONTINUE_BELOW
                if integ.CONTINUE_FROM_NEWTON and polished.worst < below * tr.worst:
                    tr = polished
                    c, phi, length = tr.center.copy(), tr.rotation.copy(), tr.length.copy()
                    mean_c, mean_phi, mean_l = c.copy(), phi.copy(), length.copy()
                    v_c[:] = 0.0
                    v_phi[:] = 0.0
                    k = local_stiffness(pb.topology, tr.ev, pb.spike_stiffness, self.floor).reshape(n, 3)
        return tr

    def solve(self) -> _Trial:
        integ, pb = self.integ, self.problem
        start = pb.configuration
        center = start.center
        if integ.flow(pb.boundary) == "die" and pb.boundary.die is not None:
            center = center + pb.boundary.flow_velocity(center, start.wall_p0) * self.dt
        tr = self.trial(center.copy(), start.rotation.copy(), start.length.copy())
        if self.converged(tr):
            return tr
        minimised = integ.minimiser == "lbfgs" and self.minimisable(tr)
        if minimised:
            tr = self.minimise_energy(tr)
            if self.converged(tr) or self.spent(integ.max_iterations):
                return tr
        tr = self.newton(tr, integ.max_iterations - self.evaluations)
        if self.converged(tr) or not self.relax_allowed or (minimised and self.cut_left):
            return tr
        return self.relax(tr, integ.max_iterations - self.evaluations)


@attrs.frozen
class QuasiStatic(Integrator):
    """Static equilibrium of every particle at every load increment (docs/model.md §6).

    Attributes:
        dt: the load increment (s): the walls move by their velocity times ``dt``; rate-dependent
            laws see it.
        tolerance: ``tol`` of the convergence test, relative to ``f_ref = sigma_y A`` (dimensionless).
        max_iterations: evaluations per attempt before the increment is cut.
        max_cuts: how often an increment may be halved before the run fails.
        background: the first iterate: ``"none"`` starts from the committed positions,
            ``"die"`` moves them by the die's affine flow over the increment (§2.5).
        translational_resistance, rotational_resistance: ``r_t`` (N s/m^2) and ``r_r`` (N s), the
            relaxation's mobilities; only their ratio enters: each particle turns by its moment over
            its rotational contact stiffness times ``(r_r / r_t) / r^2`` (``r`` the mean spike
            length); None: a factor 1. They change the path of the iteration, not its end.
        momentum: the relaxation's heavy-ball factor ([0, 1)) of an increment's first attempt;
            each retry after a cut uses ``1 - (1 - m) / 2`` of the previous attempt's ``m``.
        newton_every: relaxation iterations between two Newton attempts from the running average.
        newton_iterations: Newton iterations per attempt.
        grow_after: 0 (default): every increment starts at ``dt``. n > 0: an increment starts at the
            size the last one converged at, and the size doubles back toward ``dt`` after ``n``
            increments in a row converged at it without a cut (the carried size is at least
            ``dt / 2^(max_cuts - 1)``, so an increment can always be cut once more).
        step_limit: the largest move of a particle in one iteration (Newton or relaxation), in
            spike lengths and radians: no iterate jumps a particle through a wall.
        newton_step: Newton's damped step: ``"shifted"`` (default), the Jacobian shifted by the
            damping times each unknown's contact stiffness; ``"lm"``, Levenberg-Marquardt on the
            scaled residual's norm (the normal equations of the Jacobian: a descent step for any
            damping large enough), 5-8 times fewer evaluations on die_1000 before jamming and 3
            times more on a small jammed die in plastic flow (docs/quasistatic.md 4.5.6).
        stall_window: 0 (default): an attempt runs until it converges or has used ``max_iterations``
            evaluations. n > 0: an attempt with a cut left also gives up, and the increment is
            halved, after n evaluations in which its best worst residual has not fallen tenfold,
            as implicit finite-element codes cut back on a stagnating residual (near jamming a
            full increment can hover at 0.1-1 ``f_ref`` for 10^5 evaluations where its half or
            quarter converges in a few hundred, docs/quasistatic.md 4.5.8). The last attempt (no
            cut left) always has ``max_iterations``.
        fallback_tolerance: None (default): an increment whose every attempt failed raises
            :class:`ConvergenceError`. A number in ``(tolerance, 1)`` (relative to ``f_ref``, like
            ``tolerance``): the best trial of all its attempts is committed instead if its worst
            residual is below it, as implicit finite-element codes accept an increment at an
            alternative, looser tolerance after slow convergence (Abaqus/Standard's ``R_p``). The
            increment is then not in equilibrium to ``tolerance``: its residual is in
            ``history.csv`` and the run summary counts such increments (docs/quasistatic.md 4.5.9).
        relax_from_cut: 0 (default): every attempt falls back on the relaxation where Newton stalls.
            n > 0: an attempt at ``dt / 2^k`` with ``k < n`` is Newton alone, and cut as soon as Newton
            stalls; the relaxation runs only from the n-th halving on (n > ``max_cuts``: never). Near
            jamming the contact forces are not conservative and the relaxation circles instead of
            settling, where Newton converges on a smaller increment in tens of evaluations
            (docs/quasistatic.md 4.5.10).
        newton_from: ``"average"`` (default): during the relaxation Newton restarts every
            ``newton_every`` iterations from the running average of its iterates, and the relaxation
            continues from Newton's end only where that is closer to equilibrium. ``"iterate"``: every
            ``KICK_EVERY`` (20) iterations ``KICK_ITERATIONS`` (25) Newton iterations from the
            relaxation's own iterate, always continued from Newton's end, the relaxation in plain
            steps (``momentum`` unused): a few steps move Newton off the change of contacts where it
            stalled, where a long relaxation would circulate (docs/quasistatic.md 4.5.10).
            ``"auto"``: ``"average"`` until the attempt's best worst residual has not fallen tenfold
            in ``AUTO_WINDOW`` evaluations, then ``"iterate"`` for the rest of the attempt: loose
            packings settle faster with the average and momentum, jamming ones with the kicks.
        relaxation: what moves the relaxation. ``"forces"`` (default): the model's forces and moments.
            ``"energy"``: the gradient of the spikes' trial energy (:func:`hedgehog.stiffness.energy_drive`,
            a potential: the relaxation descends it and cannot circulate) until the attempt's best worst
            residual has not fallen tenfold in ``ENERGY_WINDOW`` evaluations, then the model's forces
            (and ``newton_from = "auto"`` counts its window from there); in an increment whose committed
            state already carries a load (the walls' spike forces above ``N tol mean(f_ref)``), the
            model's forces from the start. Below jamming the two have the same zeros (no spike loaded)
            and the energy finds them where the forces circulate; where the packing carries load they
            differ and the model's forces finish (docs/quasistatic.md 4.5.11).
        minimiser: ``"none"`` (default): an increment starts with Newton from the first iterate.
            ``"lbfgs"``: where every law gives its trial energy (:meth:`SpikeLaw.trial_energy_density`),
            no friction or body force acts and the committed walls carry no load, it starts by
            minimising the spikes' trial energy ``sum A L psi`` with L-BFGS-B (SciPy), then Newton; an
            attempt that ends out of equilibrium there is cut where a cut is left, the relaxation
            running only in the last. Each increment is then reached in tens to thousands of
            evaluations below jamming, but each minimum is a packing whose spikes just touch, and
            die_1000 from scratch jams earlier along it (D = 0.796 against 0.818; docs/quasistatic.md
            4.5.13). ``"stalled"``: L-BFGS-B once per attempt, from the relaxation's iterate, where
            the energy's relaxation has gone ``ENERGY_BLOCK_AFTER`` evaluations without a tenfold fall
            (the same conditions), then the relaxation goes on from its end.
    """

    dt: float = attrs.field(converter=_to_dt, validator=_positive)
    tolerance: float = attrs.field(default=1e-6, converter=_to_tolerance,
                                   validator=_tolerance)
    max_iterations: int = attrs.field(default=20_000, validator=_count(1))
    max_cuts: int = attrs.field(default=4, validator=_count(0))
    background: Literal["none", "die"] = attrs.field(
        default="die", validator=one_of("integrator.background", "none", "die"))
    translational_resistance: float | None = attrs.field(default=None, validator=_optional_positive)
    rotational_resistance: float | None = attrs.field(default=None, validator=_optional_positive)
    momentum: float = attrs.field(default=0.5, converter=_to_momentum,
                                  validator=_fraction)
    newton_every: int = attrs.field(default=100, validator=_count(1))
    newton_iterations: int = attrs.field(default=15, validator=_count(1))
    step_limit: float = attrs.field(default=0.1, converter=_to_step_limit,
                                    validator=_positive)
    grow_after: int = attrs.field(default=0, validator=_count(0))
    newton_step: Literal["shifted", "lm"] = attrs.field(
        default="shifted", validator=one_of("integrator.newton_step", "shifted", "lm"))
    stall_window: int = attrs.field(default=0, validator=_count(0))
    fallback_tolerance: float | None = attrs.field(default=None, validator=_fallback)
    relax_from_cut: int = attrs.field(default=0, validator=_count(0))
    newton_from: Literal["average", "iterate", "auto"] = attrs.field(
        default="average", validator=one_of("integrator.newton_from", "average", "iterate", "auto"))
    relaxation: Literal["forces", "energy"] = attrs.field(
        default="forces", validator=one_of("integrator.relaxation", "forces", "energy"))
    minimiser: Literal["none", "lbfgs", "stalled"] = attrs.field(
        default="none", validator=one_of("integrator.minimiser", "none", "lbfgs", "stalled"))

    units: ClassVar[dict[str, str]] = {
        "dt": "s", "tolerance": "1", "max_iterations": "", "max_cuts": "", "background": "",
        "translational_resistance": "N s/m^2", "rotational_resistance": "N s", "momentum": "1",
        "newton_every": "", "newton_iterations": "", "step_limit": "m/m, rad", "grow_after": "",
        "newton_step": "", "stall_window": "evaluations", "fallback_tolerance": "1",
        "relax_from_cut": "", "newton_from": "", "relaxation": "", "minimiser": ""}

    #: under-relaxation of the edge lengths between relaxation iterates: two spikes indenting each
    #: other's edges tip to tip make the plain update alternate (a ratio near -1)
    LENGTH_MIXING: ClassVar[float] = 0.5
    #: relaxation iterations between two updates of its per-particle contact stiffness (a
    #: preconditioner: it changes slowly, and computing it costs half an evaluation)
    STIFFNESS_EVERY: ClassVar[int] = 10
    #: the relaxation continues from a Newton attempt's end where that is closer to equilibrium
    #: (smaller worst residual) than its own iterate (docs/quasistatic.md 4.5.2)
    CONTINUE_FROM_NEWTON: ClassVar[bool] = True
    #: ... where its worst residual is below this fraction of the relaxation's: the shifted step's
    #: attempts end below it in 4 of 5 cases; Levenberg-Marquardt's, which descend the merit, nearly
    #: always, and restarting the relaxation at rest from each of them cost it a factor of 1.6-2.8
    #: against 0.1 (docs/quasistatic.md 4.5.6)
    CONTINUE_BELOW: ClassVar[float] = 1.0
    CONTINUE_BELOW_LM: ClassVar[float] = 0.1
    #: ``newton_from = "auto"``: evaluations without a tenfold fall of the attempt's best worst residual
    #: after which the relaxation turns from ``"average"`` to ``"iterate"`` (docs/quasistatic.md 4.5.10)
    AUTO_WINDOW: ClassVar[int] = 2000
    #: ``"iterate"``: relaxation iterations between two Newton attempts, and their Newton iterations
    #: (die_1000 at jamming: 2.3 times less CPU than 20 and 100, docs/quasistatic.md 4.5.10)
    KICK_EVERY: ClassVar[int] = 20
    KICK_ITERATIONS: ClassVar[int] = 25
    #: ``relaxation = "energy"``: the heavy-ball factor while the relaxation descends the energy, each
    #: particle's velocity zeroed where its power turns negative (FIRE's restart, particle by particle;
    #: docs/quasistatic.md 4.5.11)
    ENERGY_MOMENTUM: ClassVar[float] = 0.9
    #: ... and the evaluations without a tenfold fall of the attempt's best worst residual after which
    #: each particle's step is its 3 x 3 block of the energy's stiffness solved, not its force over its
    #: axial contact stiffness: the larger steps settle loose packings (die_1000 from D = 0.716: 30
    #: increments in 1,635 evaluations, against 22,888 with the blocks), the blocks dense ones
    ENERGY_BLOCK_AFTER: ClassVar[int] = 500
    #: ``relaxation = "energy"``: evaluations without a tenfold fall of the attempt's best worst residual
    #: after which the relaxation turns to the model's forces (die_1000 below jamming: a tenfold fall
    #: can take 2,000-5,000; docs/quasistatic.md 4.5.11)
    ENERGY_WINDOW: ClassVar[int] = 10000
    #: ``minimiser = "lbfgs"``: rounds of L-BFGS-B on the spikes' trial energy (lengths held, then
    #: updated) an increment starts with where the energy is available (0: none); a round must bring
    #: the worst residual below ``ENERGY_ROUND_FALL`` times the last one's for the next to run, and
    #: L-BFGS-B stops where every component of the gradient is below ``ENERGY_GRADIENT tol min(f_ref)``
    #: (die_1000 at D = 0.816: 91 evaluations for an increment the relaxation took 10,130 for,
    #: docs/quasistatic.md 4.5.13)
    ENERGY_ROUNDS: ClassVar[int] = 20
    ENERGY_ROUND_FALL: ClassVar[float] = 0.5
    ENERGY_GRADIENT: ClassVar[float] = 0.1
    #: the fall of an attempt's best worst residual that ``stall_window`` asks for
    STALL_FACTOR: ClassVar[float] = 10.0
    #: evaluations between two reports to the problem's observers (a progress display)
    REPORT_EVERY: ClassVar[int] = 250
    #: weight of the newest iterate in the relaxation's running average
    AVERAGE: ClassVar[float] = 0.02
    #: Levenberg-Marquardt damping of Newton: in units of ``diag(A^T A)`` (``"lm"``) or of each
    #: unknown's contact stiffness (``"shifted"``); Newton gives up past the largest
    MU_START: ClassVar[float] = 1e-4
    MU_MIN: ClassVar[float] = 1e-10
    MU_MAX: ClassVar[float] = 1e3
    #: the same for Levenberg-Marquardt, whose step still descends for a large ``mu``
    MU_MAX_LM: ClassVar[float] = 1e8
    #: the tangent's implementation: ``"compiled"`` (:mod:`hedgehog.stiffness.compiled`, over the
    #: indented spikes only) or ``"numpy"`` (the reference, :mod:`hedgehog.stiffness`): the same bits
    TANGENT: ClassVar[str] = "compiled"

    @classmethod
    def tangent_operations(cls) -> tuple[Callable[..., Any], Callable[..., Any]]:
        """``(jacobian_split, local_stiffness)`` of the implementation ``TANGENT`` names."""
        from hedgehog import stiffness
        from hedgehog.stiffness import compiled

        chosen = stiffness if cls.TANGENT == "numpy" else compiled
        return chosen.jacobian_split, chosen.local_stiffness

    @classmethod
    def energy_operation(cls) -> Callable[..., Any]:
        """``energy_drive`` of the implementation ``TANGENT`` names (``relaxation = "energy"``)."""
        from hedgehog import stiffness
        from hedgehog.stiffness import compiled

        return (stiffness if cls.TANGENT == "numpy" else compiled).energy_drive

    def flow(self, walls: object) -> str:
        """The predictor's flow: the boundary's override where a stage set one, else ``background``."""
        override = getattr(walls, "background", None)
        return override if override is not None else self.background

    def rotation_weight(self, r: float) -> float:
        """How much slower the relaxation turns than the default: ``(r_r / r_t) / r^2``, 1 when unset."""
        if self.translational_resistance is None or self.rotational_resistance is None:
            return 1.0
        return self.rotational_resistance / (self.translational_resistance * r * r)

    def start_level(self, state: State) -> int:
        """Halvings of ``dt`` an increment starts at: the carried level with ``grow_after``, else 0."""
        return min(state.increment_level, max(self.max_cuts - 1, 0)) if self.grow_after else 0

    def next_level(self, level: int, cuts: int, streak: int) -> tuple[int, int]:
        """The level and the count of uncut increments after one converged at ``level`` after ``cuts``."""
        if not self.grow_after:
            return 0, 0
        streak = streak + 1 if cuts == 0 else 0
        if streak >= self.grow_after and level > 0:
            return level - 1, 0
        return level, streak

    def increment(self, problem: Problem) -> Increment:
        first = self.start_level(problem.state)
        dt = self.dt * 0.5 ** first
        momentum = 1.0 - (1.0 - self.momentum) * 0.5 ** first
        used = 0
        best: tuple[_Trial, _Increment, int] | None = None
        for level in range(first, self.max_cuts + 1):
            attempt = _Increment(self, problem, dt, momentum, may_stall=level < self.max_cuts,
                                 relax=level >= self.relax_from_cut)
            tr = attempt.solve()
            used += attempt.evaluations
            if attempt.converged(tr):
                return self._accept(problem, tr, attempt, level, first, used)
            if attempt.best_trial is not None and (best is None or attempt.best < best[0].worst):
                best = attempt.best_trial, attempt, level
            dt *= 0.5
            momentum = 1.0 - 0.5 * (1.0 - momentum)
        fallback = self.fallback_tolerance
        if fallback is not None and best is not None and best[0].worst <= fallback:
            return self._accept(problem, best[0], best[1], best[2], first, used)
        k = problem.state.timestep + 1
        message = (f"load increment {k} (t = {problem.state.time:.6g} s) found no equilibrium: after "
                   f"{self.max_cuts - first} cuts to dt = {2 * dt:.3g} s and {self.max_iterations} "
                   "evaluations each, "
                   f"particle {tr.particle} keeps a residual {tr.worst:.3g} f_ref (tolerance "
                   f"{self.tolerance:g}); raise integrator.max_iterations or integrator.max_cuts, or lower "
                   "integrator.dt (in a new run: a resume continues the stored config)")
        if self.fallback_tolerance is not None and best is not None:
            message += (f"; the best trial, {best[0].worst:.3g} f_ref, is above "
                        f"integrator.fallback_tolerance = {self.fallback_tolerance:g}")
        message += ('; at the jamming of a large die no setting may help (docs/quasistatic.md 4.5.14): '
                    'integrator.name = "overdamped_euler" crosses it')
        raise ConvergenceError(message, k, tr.particle, tr.worst)

    def _accept(self, problem: Problem, tr: _Trial, attempt: _Increment, level: int, first: int,
                used: int) -> Increment:
        """The increment that commits ``tr``, a trial of ``attempt`` (at ``level`` halvings of ``dt``)."""
        cuts = level - first
        nxt, streak = self.next_level(level, cuts, problem.state.increment_streak)
        return Increment(evaluation=tr.ev, center=tr.center, rotation=tr.rotation, wall_p0=attempt.p0,
                         wall_p1=attempt.p1, dt=attempt.dt, iterations=used, residual=tr.worst, cuts=cuts,
                         level=nxt, streak=streak)
