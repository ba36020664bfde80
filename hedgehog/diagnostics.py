"""Quasi-static diagnostics of a die compaction (docs/model.md §5).

Two dimensionless numbers decide whether a run means anything: ``kappa`` (the fraction of
an elastic overlap one Euler step relaxes: stable below 2, monotone below 1) and
``Lambda`` (drag at punch speed over one spike's yield force), computed by
:func:`hedgehog.regime.numbers`. Against a fixed background a column of ``M`` layers
compacts uniformly only if roughly ``Lambda M / 2`` is below the number of spikes pressing
on the punch.

:class:`Monitor` (a callback run every step) records the bottom-over-punch force ratio
during compaction (1 for a quasi-static compact between frictionless walls), the largest
per-step strain increment of a contact (``StepData.strain_increment``), the spikes pressing
on the punch and the particles whose centre left the die (an error, not a result).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import attrs
import numba as nb
import numpy as np

from hedgehog import measures, regime

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation
    from hedgehog.stages import StageRecord

RATIO_TOLERANCE = 0.2  #: |F_bottom / F_top - 1| above this is "far from 1"
JITTER_LIMIT = 0.2     #: share of contact-steps with an increment above 0.1 eps_y that is "jitter"
OVER_YIELD_LIMIT = 1e-3  #: share of contact-steps allowed to jump more than eps_y in one step
#: share of contact-steps whose strain increment, above 0.1 eps_y, reverses the step before's: the frozen
#: step's period-2 oscillation of lagged lengths (docs/quasistatic.md 4.5.14)
ALTERNATING_LIMIT = 0.01


@nb.njit(cache=True)
def centres_inside(center: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> bool:
    """Whether every centre (rows of ``center``, m) lies in ``[x0, x1] x [y0, y1]`` (False for NaN)."""
    for i in range(center.shape[0]):
        x, y = center[i, 0], center[i, 1]
        if not (x >= x0 and x <= x1 and y >= y0 and y <= y1):
            return False
    return True


def outside_die(sim: Simulation) -> np.ndarray:
    """Indices of particles whose centre is outside the die rectangle (walls named as by Die)."""
    w = sim.walls
    c = sim.state.center
    die = measures.die_walls(sim)
    if die is None:
        b, r, t, left = (w.index(n) for n in measures.DIE_WALLS)
    else:
        b, r, t, left = die
    p0 = w.p0.tolist()
    x_left, x_right, y_bottom, y_top = p0[left][0], p0[r][0], p0[b][1], p0[t][1]
    if centres_inside(c, x_left, x_right, y_bottom, y_top):
        return np.empty(0, dtype=np.intp)
    x, y = c[:, 0], c[:, 1]
    out = (x < x_left) | (x > x_right) | (y < y_bottom) | (y > y_top)
    return np.flatnonzero(out)


def bottom_force(sim: Simulation) -> float:
    """Force the particles press the bottom wall with, along its inward normal (N/m, compression positive)."""
    return float(-np.dot(sim.walls.force[sim.walls.index("bottom")], measures.punch_normal(sim)))


@nb.njit(cache=True)
def _spike_counts(increment: np.ndarray, active: np.ndarray, wall: np.ndarray, force: np.ndarray, top: int,
                  jitter: float, over_yield: float) -> tuple[float, int, int, int, int]:
    """One pass over the spikes for :class:`Monitor`: the largest ``|increment|`` (NaN if any is),
    the active spikes, those carried (``|increment| > 0``) above ``jitter`` and above ``over_yield``,
    and the spikes with force > 0 bound to wall ``top``.
    """
    k, nan = 0.0, False
    n_active = n_jitter = n_over = n_top = 0
    for i in range(increment.shape[0]):
        a = abs(increment[i])
        if a != a:
            nan = True
        elif a > k:
            k = a
        if active[i]:
            n_active += 1
            if a > 0.0:
                if a > jitter:
                    n_jitter += 1
                if a > over_yield:
                    n_over += 1
        if wall[i] == top and force[i] > 0.0:
            n_top += 1
    return (np.nan if nan else k), n_active, n_jitter, n_over, n_top


@nb.njit(cache=True)
def _alternating(increment: np.ndarray, previous: np.ndarray, active: np.ndarray, threshold: float) -> int:
    """Active spikes whose strain increment reverses the previous step's, both above ``threshold``."""
    n = 0
    for i in range(increment.shape[0]):
        a, b = increment[i], previous[i]
        if active[i] and a * b < 0.0 and abs(a) > threshold and abs(b) > threshold:
            n += 1
    return n


@attrs.define
class Monitor:
    """Per-step recorder of the diagnostics; returns True (stops the run) when a particle leaves the die."""

    period: int = 1
    compact_top: list[float] = attrs.field(factory=list)
    compact_bottom: list[float] = attrs.field(factory=list)
    max_increment: float = 0.0
    max_increment_step: int = -1
    contact_steps: int = 0
    jitter_steps: int = 0
    over_yield_steps: int = 0
    #: contact-steps of an explicit run whose increment reverses the step before's (above 0.1 eps_y)
    alternating_steps: int = 0
    max_punch_spikes: int = 0
    escaped: np.ndarray = attrs.field(factory=lambda: np.empty(0, dtype=np.int64))
    escaped_step: int = -1
    #: equilibrium increments (docs/model.md §6): how many, their iterations, residuals and cuts
    increments: int = 0
    iterations: int = 0
    max_iterations: int = 0
    max_residual: float = 0.0
    cuts: int = 0
    #: increments committed above the tolerance (``integrator.fallback_tolerance``): how many, the first
    unconverged: int = 0
    first_unconverged: int = -1
    #: per compaction increment of an equilibrium run: the sum of all wall forces along the punch
    #: normal (N/m; 0 at equilibrium) and the side walls' part of it
    compact_sum: list[float] = attrs.field(factory=list)
    compact_side: list[float] = attrs.field(factory=list)
    _eps_y: float = np.nan
    #: (S,) the previous explicit step's strain increments (this monitor's own copy)
    _previous: np.ndarray = attrs.field(factory=lambda: np.empty(0))

    def __call__(self, sim: Simulation) -> bool:
        if not math.isfinite(self._eps_y):
            self._eps_y = regime.law_bounds(g.law for g in sim.groups if len(g.index))[2]
        compact = sim.metadata.get("stage_kind", "") == "compact"
        roles = sim.boundary.die
        top = roles.top if compact and roles is not None else -2
        inc = sim.last_increment
        if inc is not None and inc.iterations:
            self.increments += 1
            self.iterations += inc.iterations
            self.max_iterations = max(self.max_iterations, inc.iterations)
            self.max_residual = max(self.max_residual, float(inc.residual))
            self.cuts += inc.cuts
            if inc.residual > getattr(sim.integrator, "tolerance", math.inf):
                self.unconverged += 1
                if self.first_unconverged < 0:
                    self.first_unconverged = sim.state.timestep
        data = sim.last
        on_punch = -1
        if data is not None and len(data.strain_increment):
            k, n_active, n_jitter, n_over, on_punch = _spike_counts(
                data.strain_increment, data.active, sim.state.wall, sim.state.force, top,
                0.1 * self._eps_y, self._eps_y)
            if k > self.max_increment:
                self.max_increment, self.max_increment_step = k, sim.timestep
            self.contact_steps += n_active
            self.jitter_steps += n_jitter
            self.over_yield_steps += n_over
            if not (inc is not None and inc.iterations):
                self._count_alternating(data.strain_increment, data.active)
        if compact:
            die = measures.die_walls(sim)
            if die is None:
                self.compact_top.append(measures.punch_force(sim))
                self.compact_bottom.append(bottom_force(sim))
            else:
                bottom, _, top, _ = die
                normal = measures._punch_normal(sim, top, bottom)
                force = sim.walls.force
                self.compact_top.append(float(np.dot(force[top], normal)))
                self.compact_bottom.append(float(-np.dot(force[bottom], normal)))
            if on_punch < 0:
                on_punch = int(np.count_nonzero((sim.state.wall == top) & (sim.state.force > 0)))
            self.max_punch_spikes = max(self.max_punch_spikes, on_punch)
            if inc is not None and inc.iterations and roles is not None:
                self._record_balance(sim, roles)
        out = outside_die(sim)
        if len(out):
            self.escaped, self.escaped_step = out, sim.timestep
            return True
        return False

    def _count_alternating(self, increment: np.ndarray, active: np.ndarray) -> None:
        """Count this explicit step's reversals against the last one's, then keep this one's increments."""
        if self._previous.shape == increment.shape:
            self.alternating_steps += _alternating(increment, self._previous, active, 0.1 * self._eps_y)
            np.copyto(self._previous, increment)
        else:
            self._previous = increment.copy()

    def _record_balance(self, sim: Simulation, die: Any) -> None:
        """The wall forces along the punch normal of an equilibrium increment (docs/model.md §6.6)."""
        along = sim.boundary.force @ measures._punch_normal(sim, die.top, die.bottom)
        self.compact_sum.append(float(np.sum(along)))
        self.compact_side.append(float(along[die.left] + along[die.right]))

    def balance(self, loaded: float = 0.01, floor: float = 0.0) -> tuple[float, float]:
        """Largest ``|sum of the wall forces| / F_top`` and ``|side walls| / F_top`` over the compaction
        increments whose punch force exceeds ``loaded`` times its final value and ``floor`` (N/m:
        below ``N tol f_ref`` the residuals alone could make the ratios; NaN without any)."""
        top = np.asarray(self.compact_top)[-len(self.compact_sum):] if self.compact_sum else np.empty(0)
        if not len(top) or not top[-1] > 0.0:
            return float("nan"), float("nan")
        m = (top > loaded * top[-1]) & (top > floor)
        if not np.any(m):
            return float("nan"), float("nan")
        return (float(np.max(np.abs(np.asarray(self.compact_sum)[m]) / top[m])),
                float(np.max(np.abs(np.asarray(self.compact_side)[m]) / top[m])))

    def force_ratio(self, window: float = 0.2) -> float:
        """Mean bottom force over mean punch force during the last ``window`` of the compaction steps."""
        top = np.asarray(self.compact_top)
        if not len(top):
            return float("nan")
        k = max(1, round(window * len(top)))
        t, b = float(np.mean(top[-k:])), float(np.mean(np.asarray(self.compact_bottom)[-k:]))
        return b / t if t > 0 else float("nan")


@attrs.frozen
class Summary:
    """The quasi-static diagnostics of one run and the warnings they raise."""

    kappa: float
    Lambda: float
    layers: float                   #: M, particle layers between bottom and punch at the start
    punch_spikes: int               #: most spikes pressing on the punch at once during compaction
    force_ratio: float              #: F_bottom / F_top at the end of compaction
    max_strain_increment: float     #: largest per-step strain increment of a contact
    yield_strain: float             #: smallest sigma_y / E
    jitter_fraction: float          #: contact-steps with an increment above 0.1 eps_y
    over_yield_fraction: float      #: contact-steps with an increment above eps_y
    particles_outside: int
    background: str
    warnings: tuple[str, ...]
    values: dict[str, float] = attrs.field(factory=dict)
    #: the equilibrium increments of a quasi-static run (docs/model.md §6), or None for an explicit one
    equilibrium: dict[str, float] | None = None
    #: contact-steps whose increment above 0.1 eps_y reverses the step before's (explicit runs)
    alternating_fraction: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return attrs.asdict(self)

    def format(self) -> str:
        """A short human-readable block for the end-of-run summary."""
        inc = self.max_strain_increment
        rel = inc / self.yield_strain if self.yield_strain > 0 else float("nan")
        if self.equilibrium is not None:
            q = self.equilibrium
            lines = [
                "quasi-static diagnostics (docs/model.md §6, equilibrium at every increment):",
                f"  {q['increments']:.0f} increments, {q['mean_iterations']:.3g} evaluations each on "
                f"average, at "
                f"most {q['max_iterations']:.0f}; {q['cuts']:.0f} cut(s)",
                f"  largest final residual = {q['max_residual']:.3g} f_ref (tolerance {q['tolerance']:g})",
                f"  wall forces along the punch (F_top > 1 % of its final value): largest |sum| / F_top = "
                f"{q['max_imbalance']:.3g}, side walls / F_top up to {q['max_side_share']:.3g} (spike "
                f"forces act",
                "  along the spikes, so inclined spikes load the frictionless side walls vertically)",
                f"  F_bottom / F_top (end of compaction) = {self.force_ratio:.3g}",
                f"  largest per-increment strain increment = {inc:.3g} = {rel:.3g} eps_y",
                f"  particles outside the die: {self.particles_outside}",
            ]
            return "\n".join([*lines, *(["warnings:", *(f"  WARNING: {w}" for w in self.warnings)]
                                         if self.warnings else ["  every increment reached equilibrium"])])
        lines = [
            "quasi-static diagnostics (docs/model.md §5):",
            f"  kappa = n (E A / r) dt / r_t      = {self.kappa:.3g}   (monotone below 1, unstable from 2)",
            f"  Lambda = r_t v_punch / (sigma_y A) = {self.Lambda:.3g}   (background = {self.background!r})",
            f"  Lambda M / 2 = {self.Lambda * self.layers / 2:.3g} with M = {self.layers:.3g} layers; "
            f"spikes on the punch: {self.punch_spikes}",
            f"  F_bottom / F_top (end of compaction) = {self.force_ratio:.3g}   (1 when quasi-static)",
            f"  largest per-step strain increment = {inc:.3g} = {rel:.3g} eps_y; "
            f"{100 * self.jitter_fraction:.3g} % of contact-steps above 0.1 eps_y, "
            f"{100 * self.over_yield_fraction:.3g} % above eps_y; {100 * self.alternating_fraction:.3g} % "
            "reversed the step before's (period two)",
            f"  particles outside the die: {self.particles_outside}",
        ]
        if self.warnings:
            lines.append("warnings:")
            lines.extend(f"  WARNING: {w}" for w in self.warnings)
        else:
            lines.append("  the run was quasi-static by these measures")
        return "\n".join(lines)


def summarize(sim: Simulation, monitor: Monitor, stages: Sequence[StageRecord], v_punch: float,
              initial_height: float, background: str | None = None) -> Summary:
    """The :class:`Summary` of a run, with a warning for every sign that it was not quasi-static.

    ``background`` is the integrator's background flow during compaction (default: its current one).
    """
    d = regime.numbers(sim, v_punch)
    if background is None:
        background = str(getattr(sim.integrator, "background", "none"))
    layers = initial_height / (2.0 * d["r"])
    ratio = monitor.force_ratio()
    inc = monitor.max_increment
    warn: list[str] = []
    if not regime.explicit(sim):
        for rec in stages:
            if rec.reason == "max_steps":
                warn.append(f"stage {rec.name!r} ended at max_steps before reaching its target")
        if len(monitor.escaped):
            warn.append(f"{len(monitor.escaped)} particle(s) left the die at step {monitor.escaped_step} "
                        f"(first: {int(monitor.escaped[0])}): the run is invalid")
        n = max(monitor.increments, 1)
        if monitor.unconverged:
            warn.append(f"{monitor.unconverged} increment(s) committed at integrator.fallback_tolerance, "
                        f"not in equilibrium to the tolerance (first at step {monitor.first_unconverged}; "
                        f"largest residual {monitor.max_residual:.3g} f_ref): see the residual column of "
                        "history.csv")
        from hedgehog.io.history import resolved_force

        imbalance, side = monitor.balance(floor=resolved_force(sim))
        equilibrium = {"increments": monitor.increments, "mean_iterations": monitor.iterations / n,
                       "max_iterations": monitor.max_iterations, "max_residual": monitor.max_residual,
                       "cuts": monitor.cuts, "tolerance": float(getattr(sim.integrator, "tolerance", np.nan)),
                       "unconverged": monitor.unconverged,
                       "max_imbalance": imbalance, "max_side_share": side}
        return Summary(kappa=d["kappa"], Lambda=d["Lambda"], layers=layers,
                       punch_spikes=monitor.max_punch_spikes,
                       force_ratio=ratio, max_strain_increment=inc, yield_strain=d["yield_strain"],
                       jitter_fraction=0.0, over_yield_fraction=0.0, particles_outside=len(monitor.escaped),
                       background=background, warnings=tuple(warn), values=d, equilibrium=equilibrium)
    kappa, lam = d["kappa"], d["Lambda"]
    if kappa >= 2.0:
        warn.append(f"kappa = {kappa:.3g} >= 2: explicit overdamped Euler is unstable; lower dt")
    elif kappa >= 1.0:
        warn.append(f"kappa = {kappa:.3g} >= 1: relaxation overshoots (not monotone); lower dt")
    if background == "none" and monitor.compact_top and lam * layers / 2.0 > monitor.max_punch_spikes:
        warn.append(f"Lambda M / 2 = {lam * layers / 2:.3g} exceeds the {monitor.max_punch_spikes} spikes "
                    "pressing on the punch with background 'none': compaction is a front under the punch; "
                    "lower the punch velocity or the resistance, or use integrator.background = 'die'")
    if monitor.compact_top and not (np.isfinite(ratio) and abs(ratio - 1.0) <= RATIO_TOLERANCE):
        warn.append(f"F_bottom / F_top = {ratio:.3g} is far from 1: the compact is not in quasi-static "
                    "equilibrium")
    steps = max(monitor.contact_steps, 1)
    jitter, over = monitor.jitter_steps / steps, monitor.over_yield_steps / steps
    if jitter > JITTER_LIMIT:
        warn.append(f"{100 * jitter:.3g} % of contact-steps got a strain increment above 0.1 eps_y: the "
                    "contact forces jitter (docs/model.md §5); set integrator.length_mixing = 0.5 or lower "
                    "integrator.kappa")
    alternating = monitor.alternating_steps / steps
    if alternating > ALTERNATING_LIMIT:
        warn.append(f"{100 * alternating:.3g} % of contact-steps reversed a strain increment above 0.1 eps_y "
                    "of the step before: the frozen step's lagged lengths oscillate with period two where "
                    "particles press on each other's vertices (docs/model.md §5); integrator.length_mixing "
                    "= 0.5 removes it (a smaller dt only slows it)")
    if over > OVER_YIELD_LIMIT:
        warn.append(f"{100 * over:.3g} % of contact-steps jumped by more than the yield strain "
                    f"{d['yield_strain']:.3g} in one step (largest {inc:.3g} at step "
                    f"{monitor.max_increment_step}): lower integrator.kappa or the punch velocity")
    if len(monitor.escaped):
        warn.append(f"{len(monitor.escaped)} particle(s) left the die at step {monitor.escaped_step} "
                    f"(first: {int(monitor.escaped[0])}): the run is invalid")
    for rec in stages:
        if rec.reason == "max_steps":
            warn.append(f"stage {rec.name!r} ended at max_steps before reaching its target")
    return Summary(kappa=kappa, Lambda=lam, layers=layers, punch_spikes=monitor.max_punch_spikes,
                   force_ratio=ratio, max_strain_increment=inc, yield_strain=d["yield_strain"],
                   jitter_fraction=jitter, over_yield_fraction=over,
                   particles_outside=len(monitor.escaped), background=background,
                   warnings=tuple(warn), values=d, alternating_fraction=alternating)
