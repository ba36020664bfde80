"""Run-time guards: cheap per-step checks that stop a run which has gone wrong (docs/reliability.md).

:class:`Guard` is a callback (``period = 1``) the runner calls after every step. It checks
that

- particle centres and rotations, particle forces (N/m), spike forces (N/m) and spike
  lengths (m) are finite;
- no particle centre has left the die (:attr:`Boundary.die <hedgehog.boundary.Boundary.die>`;
  docs/model.md §5: an error, not a result);
- with an explicit integrator, no loaded spike's strain increment (its indentation change over
  its length ``L`` in the step, ``sim.last.strain_increment``) exceeds ``max_indentation``: the
  sign of too large a time step (an equilibrium increment, docs/model.md §6, may rearrange).

Each check is one reduction over arrays the step already made (the finiteness check one
compiled sum over all five: a sum is finite only when every term is, so the common case costs
one pass and no temporary array); only a failing check looks for the offending particle. A
failure raises :class:`GuardError`, naming the step, the particle (and spike) and the
quantity, with a suggested fix: the largest stable time step ``dt_max = r_t r / (n E A)``
(``kappa = 1``, docs/model.md §5).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from hedgehog import regime
from hedgehog.diagnostics import centres_inside
from hedgehog.errors import SimulationError
from hedgehog.regime import stable_dt

if TYPE_CHECKING:
    from hedgehog.simulation import Simulation

class GuardError(SimulationError):
    """A run-time check failed at ``step``; ``suggestion`` says what to change."""

    def __init__(self, message: str, suggestion: str = "", step: int = -1) -> None:
        self.suggestion = suggestion
        self.step = step
        super().__init__(message)


def dt_suggestion(sim: Simulation) -> str:
    """A suggested fix for a blow-up: the largest stable dt (docs/model.md §5)."""
    if not regime.explicit(sim):
        return "reduce integrator.dt (the load increment)"
    dt_max, kappa = stable_dt(sim)
    if not math.isfinite(dt_max):
        return "reduce integrator.dt"
    return (f"reduce the time step: dt = {sim.dt:.4g} s gives kappa = n (E A / r) dt / r_t = {kappa:.3g}; "
            f"kappa < 1 needs dt < r_t r / (n E A) = {dt_max:.4g} s (docs/model.md §5): set "
            f"integrator.dt <= {0.5 * dt_max:.4g} or integrator.kappa <= 0.5")


@nb.njit(cache=True, fastmath={"reassoc"})
def _sum(a: np.ndarray) -> float:
    """Sum in any order (vectorised): with an infinite or NaN term it is never finite, in any order."""
    total = 0.0
    for i in range(a.shape[0]):
        total += a[i]
    return total


@nb.njit(cache=True)
def _all_finite(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, e: np.ndarray) -> bool:
    """Whether every entry of the five 1D arrays is finite, in one compiled pass without temporaries.

    A sum is finite only when every term is, or it overflowed: then False, and the caller looks closer.
    """
    return np.isfinite(_sum(a) + _sum(b) + _sum(c) + _sum(d) + _sum(e))


def _first_bad_row(a: np.ndarray) -> int:
    bad = ~np.isfinite(a)
    if bad.ndim > 1:
        bad = bad.any(axis=1)
    return int(np.flatnonzero(bad)[0])


class Guard:
    """The per-step checks of the module docstring; raises :class:`GuardError`, else returns False."""

    period: int = 1

    def __init__(self, max_indentation: float = 0.1) -> None:
        from hedgehog._validate import number

        max_indentation = number("guards.max_indentation", max_indentation)
        if not (math.isfinite(max_indentation) and max_indentation > 0.0):
            from hedgehog.errors import ValidationError

            raise ValidationError("guards.max_indentation", f"must be a number > 0, got {max_indentation!r}")
        self.max_indentation = float(max_indentation)

    def _die_walls(self, sim: Simulation) -> tuple[int, int, int, int] | None:
        die = sim.boundary.die
        return None if die is None else die.as_tuple()

    def _fail(self, sim: Simulation, what: str, suggestion: str | None = None) -> GuardError:
        step = sim.timestep
        return GuardError(f"step {step}: {what}", dt_suggestion(sim) if suggestion is None else suggestion,
                          step)

    def _spike(self, sim: Simulation, k: int) -> str:
        p = int(sim.state.owner[k])
        return f"particle {p} spike {k - int(sim.state.first[p])} (global spike {k})"

    def check_finite(self, sim: Simulation) -> None:
        s = sim.state
        force = getattr(sim, "last_force", None)
        checks = (("centre", s.center, "particle"), ("rotation", s.rotation, "particle"),
                  ("force", force, "particle"), ("spike length", s.length, "spike"),
                  ("spike force", s.force, "spike"))
        if force is not None and _all_finite(s.center.reshape(-1), s.rotation, force.reshape(-1),
                                             s.length, s.force):
            return
        for label, arr, per in checks:
            if arr is None or np.all(np.isfinite(arr)):
                continue
            k = _first_bad_row(np.asarray(arr))
            value = np.asarray(arr)[k]
            where = f"particle {k}" if per == "particle" else self._spike(sim, k)
            raise self._fail(sim, f"{where}: {label} is not finite ({value!r}); the run blew up")

    def check_die(self, sim: Simulation) -> None:
        die = self._die_walls(sim)
        if die is None:
            return
        b, r, t, left = die
        p0 = sim.walls.p0.tolist()
        x0, x1, y0, y1 = p0[left][0], p0[r][0], p0[b][1], p0[t][1]
        c = sim.state.center
        if centres_inside(c, x0, x1, y0, y1):
            return
        x, y = c[:, 0], c[:, 1]
        out = np.flatnonzero((x < x0) | (x > x1) | (y < y0) | (y > y1))
        p = int(out[0])
        raise self._fail(sim, f"particle {p}: centre ({x[p]:.6g}, {y[p]:.6g}) m left the die "
                              f"[{x0:.6g}, {x1:.6g}] x [{y0:.6g}, {y1:.6g}] m ({len(out)} particle(s) "
                              "outside; docs/model.md §5: an error, not a result)",
                         dt_suggestion(sim) + "; or slow the punch (lower integrator.lambda or the stage "
                                              "velocity)")

    def check_indentation(self, sim: Simulation) -> None:
        """The explicit scheme's step-size check; an equilibrium increment may rearrange contacts at will."""
        if not regime.explicit(sim):
            return
        data = sim.last
        if data is None or not len(data.strain_increment):
            return
        inc = data.strain_increment
        m = float(inc.max())
        if not m > self.max_indentation:
            return
        k = int(np.argmax(inc))
        length = float(sim.state.ref_length[k])
        raise self._fail(sim, f"{self._spike(sim, k)}: strain increment {m:.4g} in one step exceeds "
                              f"guards.max_indentation = {self.max_indentation:g} (indented by "
                              f"{m * length:.4g} m of its {length:.4g} m length): the time step is too large")

    def __call__(self, sim: Simulation) -> bool:
        self.check_finite(sim)
        self.check_die(sim)
        self.check_indentation(sim)
        return False


__all__ = ["Guard", "GuardError", "dt_suggestion"]
