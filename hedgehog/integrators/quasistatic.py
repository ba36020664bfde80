"""Equilibrium at every load increment, docs/model.md §6: the quasi-static integrator.

One step is one load increment ``k -> k+1``. The walls move by their prescribed motion
over ``dt`` (the punch by ``v dt``) and stay there; the particle centres and rotations are
then iterated until every particle is in static equilibrium, every trial evaluated from the
committed state ``H_k`` (laws, plastic strains, lengths) with the edges formed by the
previous iterate's lengths (:meth:`Simulation.evaluate <hedgehog.simulation.Simulation.evaluate>`
commits nothing). The converged evaluation is what the simulation commits: ``H_{k+1}``.

Converged (§6.4) when every particle has ``|F_p| <= tol f_ref`` and
``|m_p| <= tol f_ref R_p``, with ``f_ref = sigma_y A`` of its spikes and ``R_p`` its
enveloping radius; a particle without load is converged. The iteration is FIRE 2.0
(Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020); FIRE: Bitzek et al., PRL 97,
170201 (2006)) with semi-implicit Euler steps in the metric ``diag(r_t, r_t, r_r)``:
damped pseudo-dynamics whose only fixed points are the equilibria. ``r_t``, ``r_r`` and
the FIRE constants change how fast it converges, never where (to the tolerance). An
increment that does not converge within ``max_iterations`` is halved and retried from
``H_k``, up to ``max_cuts`` times; then :class:`ConvergenceError` names the increment, the
worst particle and its residual.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, Literal

import attrs
import numpy as np

from hedgehog._validate import positive_finite
from hedgehog.errors import SimulationError, ValidationError
from hedgehog.integrators import Integrator, Problem
from hedgehog.state import Configuration
from hedgehog.step import Evaluation, Increment

if TYPE_CHECKING:
    pass


class ConvergenceError(SimulationError):
    """A load increment found no equilibrium within its iteration limit, even after the cuts."""

    def __init__(self, message: str, increment: int, particle: int, residual: float) -> None:
        self.increment = increment
        self.particle = particle
        self.residual = residual
        super().__init__(message)


def _positive(instance: object, attribute: attrs.Attribute, value: float) -> None:
    positive_finite(f"integrator.{attribute.name}", value)


def _count(lo: int) -> object:
    def check(instance: object, attribute: attrs.Attribute, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise ValidationError(f"integrator.{attribute.name}", f"must be an integer >= {lo}, got {value!r}")
    return check


def _tolerance(instance: object, attribute: attrs.Attribute, value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise ValidationError(f"integrator.{attribute.name}", f"must be in (0, 1), got {value!r}")


def _check_background(instance: object, attribute: attrs.Attribute, value: str) -> None:
    if value not in ("none", "die"):
        raise ValidationError("integrator.background", f"must be 'none' or 'die', got {value!r}")


def residuals(ev: Evaluation, reference_force: np.ndarray) -> np.ndarray:
    """(N,) relative residual of each particle: ``max(|F_p| / f_ref, |m_p| / (f_ref R_p))`` (§6.4)."""
    force = np.hypot(ev.particle_force[:, 0], ev.particle_force[:, 1])
    moment = np.abs(ev.moment) / ev.geometry.radius
    return np.maximum(force, moment) / reference_force


@attrs.frozen
class QuasiStatic(Integrator):
    """Static equilibrium of every particle at every load increment (docs/model.md §6), by FIRE 2.0.

    Attributes:
        dt: the load increment (s): the walls move by their velocity times ``dt``; rate-dependent
            laws see it.
        tolerance: ``tol`` of the convergence test, relative to ``f_ref = sigma_y A`` (dimensionless).
        max_iterations: iterations per attempt before the increment is cut.
        max_cuts: how often an increment may be halved before the run fails.
        translational_resistance: ``r_t``, the iteration's metric for translation (N s/m^2).
        rotational_resistance: ``r_r``, the iteration's metric for rotation (N s).
        background: the first iterate: ``"none"`` starts from the committed positions,
            ``"die"`` moves them by the die's affine flow over the increment (docs/model.md §2.5).
        step_limit: the iteration's largest pseudo-time step in units of ``sqrt(r_t / k_s)``,
            ``k_s`` the stiffest spike's ``E A / L``.
    """

    dt: float = attrs.field(converter=float, validator=_positive)
    tolerance: float = attrs.field(default=1e-6, converter=float, validator=_tolerance)
    max_iterations: int = attrs.field(default=20_000, validator=_count(1))
    max_cuts: int = attrs.field(default=4, validator=_count(0))
    translational_resistance: float = attrs.field(default=1.0, converter=float, validator=_positive)
    rotational_resistance: float = attrs.field(default=1.0, converter=float, validator=_positive)
    background: Literal["none", "die"] = attrs.field(default="none", validator=_check_background)
    step_limit: float = attrs.field(default=0.3, converter=float, validator=_positive)

    units: ClassVar[dict[str, str]] = {
        "dt": "s", "tolerance": "1", "max_iterations": "", "max_cuts": "", "translational_resistance": "N s/m^2",
        "rotational_resistance": "N s", "background": "", "step_limit": "1"}

    #: FIRE 2.0 constants (Guénolé et al. 2020, table 1)
    N_DELAY: ClassVar[int] = 20
    F_INC: ClassVar[float] = 1.1
    F_DEC: ClassVar[float] = 0.5
    ALPHA_START: ClassVar[float] = 0.25
    F_ALPHA: ClassVar[float] = 0.99
    DT_START: ClassVar[float] = 0.1   #: first pseudo-time step over the largest
    DT_MIN: ClassVar[float] = 0.02    #: smallest pseudo-time step over the first
    #: under-relaxation of the edge lengths between iterates: two spikes indenting each other's
    #: edges tip to tip make the plain update ``l <- l(q, l)`` alternate (ratio near -1); half a
    #: step reaches the same fixed point in a few iterations
    LENGTH_MIXING: ClassVar[float] = 0.5

    def flow(self, walls: object) -> str:
        """The predictor's flow: the boundary's override where a stage set one, else ``background``."""
        override = getattr(walls, "background", None)
        return override if override is not None else self.background

    def increment(self, problem: Problem) -> Increment:
        dt = self.dt
        for cut in range(self.max_cuts + 1):
            ev, center, rotation, p0, p1, iterations, worst = self._solve(problem, dt)
            if ev is not None:
                return Increment(evaluation=ev, center=center, rotation=rotation, wall_p0=p0, wall_p1=p1, dt=dt,
                                 iterations=iterations, residual=worst[1], cuts=cut)
            dt *= 0.5
        k = problem.state.timestep + 1
        p, r = worst
        raise ConvergenceError(
            f"load increment {k} (t = {problem.state.time:.6g} s) found no equilibrium: after "
            f"{self.max_cuts} cuts to dt = {2 * dt:.3g} s and {self.max_iterations} iterations each, particle "
            f"{p} keeps a residual {r:.3g} f_ref (tolerance {self.tolerance:g}); raise integrator.max_iterations "
            "or integrator.max_cuts, or lower integrator.dt", k, p, r)

    def _solve(self, problem: Problem, dt: float) -> tuple:
        """One attempt at the increment of ``dt``; the evaluation is None when it did not converge."""
        b = problem.boundary
        start = problem.configuration
        p0, p1 = b.moved(start.wall_p0, start.wall_p1, dt)
        center = start.center.copy()
        rotation = start.rotation.copy()
        if self.flow(b) == "die" and b.die is not None:
            center = center + b.flow_velocity(center, start.wall_p0) * dt
        f_ref = problem.reference_force
        m_t, m_r = self.translational_resistance, self.rotational_resistance
        t = problem.topology
        k_s = float(np.max(problem.spike_stiffness)) if t.n_spikes else 1.0
        dt_max = self.step_limit * math.sqrt(m_t / k_s)
        h = self.DT_START * dt_max
        alpha = self.ALPHA_START
        n_pos = 0
        v_c = np.zeros_like(center)
        v_r = np.zeros_like(rotation)
        length = start.length
        ev = problem.evaluate(Configuration(center, rotation, length, p0, p1), dt)
        it = 0
        while True:
            res = residuals(ev, f_ref)
            worst = int(np.argmax(res)) if len(res) else -1
            r = float(res[worst]) if len(res) else 0.0
            if r <= self.tolerance and self._consistent(ev.length, length, problem):
                return ev, center, rotation, p0, p1, it, (worst, r)
            if it >= self.max_iterations:
                return None, None, None, None, None, it, (worst, r)
            force, moment = ev.particle_force, ev.moment
            power = float(np.sum(force * v_c) + np.dot(moment, v_r))
            if power > 0.0:
                n_pos += 1
                if n_pos > self.N_DELAY:
                    h = min(h * self.F_INC, dt_max)
                    alpha *= self.F_ALPHA
            else:
                n_pos = 0
                if it >= self.N_DELAY:
                    h = max(h * self.F_DEC, self.DT_MIN * self.DT_START * dt_max)
                    alpha = self.ALPHA_START
                center = center - 0.5 * h * v_c
                rotation = rotation - 0.5 * h * v_r
                v_c[:] = 0.0
                v_r[:] = 0.0
            v_c += (h / m_t) * force
            v_r += (h / m_r) * moment
            if power > 0.0:
                v_norm = math.sqrt(m_t * float(np.sum(v_c * v_c)) + m_r * float(np.dot(v_r, v_r)))
                f_norm = math.sqrt(float(np.sum(force * force)) / m_t + float(np.dot(moment, moment)) / m_r)
                if f_norm > 0.0:
                    mix = alpha * v_norm / f_norm
                    v_c = (1.0 - alpha) * v_c + (mix / m_t) * force
                    v_r = (1.0 - alpha) * v_r + (mix / m_r) * moment
            center = center + h * v_c
            rotation = rotation + h * v_r
            length = length + self.LENGTH_MIXING * (ev.length - length)
            ev = problem.evaluate(Configuration(center, rotation, length, p0, p1), dt)
            it += 1

    def _consistent(self, new: np.ndarray, old: np.ndarray, problem: Problem) -> bool:
        """Whether the lengths an evaluation returns agree with those it was given, to the tolerance.

        A length error ``dl`` changes a spike force by ``E A dl / L``: within ``tol f_ref`` when
        ``|dl| <= tol (sigma_y / E) L``.
        """
        return bool(np.all(np.abs(new - old) <= self.tolerance * problem.length_tolerance))
