"""Perzyna viscoplasticity on the Prandtl yield surface (docs/model.md §3; Simo and Hughes, ch. 1)."""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
import numpy as np

from hedgehog.errors import ValidationError
from hedgehog.laws import SpikeLaw, State, parameter_field

#: Relative slack of :meth:`Viscoplastic.admissible` for floating-point rounding.
ADMISSIBLE_RTOL = 1e-9


@attrs.frozen
class Viscoplastic(SpikeLaw):
    """Spring in series with a friction slider and a parallel dashpot (Perzyna over-stress).

    Flow rule (Perzyna; Simo and Hughes, ch. 1, one-dimensional viscoplasticity; docs/model.md §3):
    ``d(eps_p)/dt = <|s| - sigma_y> / eta * sign(s)``, ``<x> = max(x, 0)``: the stress may
    exceed the yield stress, by ``eta`` times the plastic strain rate. Backward Euler over
    the step ``dt``: trial ``s_tr = E (eps - eps_p)``, ``f_tr = |s_tr| - sigma_y``,
    ``dgamma = <f_tr> / (E + eta / dt)``, ``s = s_tr - E dgamma sign(s_tr)``,
    ``eps_p += dgamma sign(s_tr)``. ``eta = 0`` is exactly the Prandtl law; at held strain
    the over-stress decays geometrically by ``(eta/dt) / (E + eta/dt)`` per step, the
    backward-Euler image of ``exp(-E t / eta)``.

    State: ``plastic_strain`` only. A free spike (zero stress) is inside the yield surface,
    ``|0| - sigma_y < 0``, so its plastic strain rate is zero: :meth:`relax` is the
    inherited identity, and the engine skips it.
    """

    E: float | np.ndarray = parameter_field("Pa", "Young's modulus")
    yield_stress: float | np.ndarray = parameter_field("Pa", "yield stress sigma_y (static)")
    viscosity: float | np.ndarray = parameter_field(
        "Pa s", "Perzyna viscosity eta: over-stress per plastic strain rate; 0 is Prandtl")

    parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress", "viscosity")
    positive_parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    nonnegative_parameters: ClassVar[tuple[str, ...]] = ("viscosity",)
    units: ClassVar[dict[str, str]] = {"E": "Pa", "yield_stress": "Pa", "viscosity": "Pa s"}

    def initial_state(self, n: int) -> State:
        return {"plastic_strain": np.zeros(n)}

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        try:
            step_ok = math.isfinite(float(dt)) and float(dt) > 0
        except (TypeError, ValueError):
            step_ok = False
        if not step_ok:
            raise ValidationError("dt", f"the viscoplastic law needs a finite time step > 0 (s), got {dt!r}")
        eps_p = state["plastic_strain"]
        trial = self.E * (strain - eps_p)
        excess = np.abs(trial) - self.yield_stress
        plastic = excess > 0
        dgamma = np.where(plastic, excess, 0.0) / (self.E + self.viscosity / dt)
        step = dgamma * np.sign(trial)
        s = np.where(plastic, trial - self.E * step, trial)
        return s, {**state, "plastic_strain": np.where(plastic, eps_p + step, eps_p)}

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s| <= sigma_y`` up to rounding: where a long-held state must settle.

        A single step may end above it (the over-stress); the conformance kit checks this
        bound after holding the strain (:func:`hedgehog.testing.laws.converge`).
        """
        return np.abs(stress) <= self.yield_stress * (1.0 + ADMISSIBLE_RTOL)
