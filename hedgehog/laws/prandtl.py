"""Perfectly plastic spring-friction element, the paper's Prandtl body (MODEL.md section 3)."""

from __future__ import annotations

from typing import ClassVar

import attrs
import numpy as np

from hedgehog.laws import SpikeLaw, State, parameter_field


@attrs.frozen
class Prandtl(SpikeLaw):
    """Linear spring in series with a rigid-perfectly-plastic friction slider.

    Return mapping (Simo and Hughes, ch. 1; MODEL.md section 3):
    ``s_tr = E (eps - eps_p)``; elastic if ``|s_tr| <= sigma_y``, else
    ``eps_p += (|s_tr| - sigma_y) / E * sign(s_tr)`` and ``s = sigma_y sign(s_tr)``.
    """

    E: float | np.ndarray = parameter_field("Pa", "Young's modulus")
    yield_stress: float | np.ndarray = parameter_field("Pa", "yield stress sigma_y")

    parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    positive_parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    units: ClassVar[dict[str, str]] = {"E": "Pa", "yield_stress": "Pa"}

    def initial_state(self, n: int) -> State:
        return {"plastic_strain": np.zeros(n)}

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        eps_p = state["plastic_strain"]
        trial = self.E * (strain - eps_p)
        excess = np.abs(trial) - self.yield_stress
        plastic = excess > 0
        sign = np.sign(trial)
        new_eps_p = np.where(plastic, eps_p + excess / self.E * sign, eps_p)
        s = np.where(plastic, self.yield_stress * sign, trial)
        return s, {**state, "plastic_strain": new_eps_p}

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s| <= sigma_y`` with a relative slack of 1e-12 for rounding."""
        return np.abs(stress) <= self.yield_stress * (1.0 + 1e-12)
