"""Power-law isotropic hardening (Swift's law) for hedgehog spikes.

A spring of modulus ``E`` (Pa) in series with a friction slider whose yield
stress grows with the equivalent plastic strain ``alpha``:

    sigma_Y(alpha) = sigma_y (1 + alpha / eps0) ** m        (Swift 1952)

with initial yield stress ``sigma_y`` (Pa), reference strain ``eps0`` and
exponent ``0 <= m <= 1`` (``m = 0`` is the Prandtl law of hedgehog's core).
Return mapping (Simo and Hughes, Computational Inelasticity, ch. 1, box 1.4,
with a nonlinear hardening function): trial ``s_tr = E (eps - eps_p)``,
``f_tr = |s_tr| - sigma_Y(alpha)``; if ``f_tr > 0`` solve

    g(dgamma) = |s_tr| - E dgamma - sigma_Y(alpha + dgamma) = 0

for ``dgamma > 0``, then ``eps_p += dgamma sign(s_tr)``, ``alpha += dgamma``,
``s = s_tr - E dgamma sign(s_tr)``. For ``m <= 1`` ``sigma_Y`` is concave, ``g`` is
convex and decreasing, and Newton's method from ``dgamma = 0`` climbs monotonically
to the root: no overshoot, no line search.
"""

from __future__ import annotations

from typing import ClassVar

import attrs
import numpy as np

from hedgehog.errors import ValidationError
from hedgehog.laws import SpikeLaw, State, parameter_field

#: Newton iterations stop for a spike once ``|g| <= NEWTON_RTOL * sigma_Y``.
NEWTON_RTOL = 1e-13
MAX_NEWTON = 60
#: Relative slack of :meth:`PowerLawHardening.admissible` for rounding.
ADMISSIBLE_RTOL = 1e-9


@attrs.frozen
class PowerLawHardening(SpikeLaw):
    """Elastic spring in series with a slider of yield stress ``sigma_y (1 + alpha / eps0)^m``.

    State arrays: ``plastic_strain`` (eps_p, compression positive) and ``alpha``
    (equivalent plastic strain, >= 0, never decreases). Every parameter is a
    float or an array with one value per spike.
    """

    E: float | np.ndarray = parameter_field("Pa", "Young's modulus")
    yield_stress: float | np.ndarray = parameter_field("Pa", "initial yield stress sigma_y")
    eps0: float | np.ndarray = parameter_field("1", "reference strain of the hardening curve", default=0.01)
    exponent: float | np.ndarray = parameter_field("1", "hardening exponent m in [0, 1]", default=0.3)

    parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress", "eps0", "exponent")
    positive_parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress", "eps0")
    nonnegative_parameters: ClassVar[tuple[str, ...]] = ("exponent",)
    units: ClassVar[dict[str, str]] = {"E": "Pa", "yield_stress": "Pa", "eps0": "1", "exponent": "1"}

    def validate(self, field_prefix: str = "law") -> None:
        """The core checks, plus ``exponent <= 1`` (the concavity the return mapping relies on)."""
        super().validate(field_prefix)
        m = np.asarray(self.exponent, dtype=float)
        if np.any(m > 1.0):
            raise ValidationError(f"{field_prefix}.exponent", f"must be in [0, 1], got {float(m.max())!r}")

    def hardening(self, alpha: np.ndarray) -> np.ndarray:
        """Current yield stress ``sigma_Y(alpha)`` (Pa)."""
        return self.yield_stress * (1.0 + alpha / self.eps0) ** self.exponent

    def hardening_slope(self, alpha: np.ndarray) -> np.ndarray:
        """``d sigma_Y / d alpha`` (Pa), finite at ``alpha = 0``."""
        return (self.yield_stress * self.exponent / self.eps0
                * (1.0 + alpha / self.eps0) ** (self.exponent - 1.0))

    def initial_state(self, n: int) -> State:
        return {"plastic_strain": np.zeros(n), "alpha": np.zeros(n)}

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        eps_p, alpha = state["plastic_strain"], state["alpha"]
        n = np.shape(strain)[0]
        p = self.broadcast(n)
        law = attrs.evolve(self, **p)
        trial = p["E"] * (strain - eps_p)
        plastic = np.abs(trial) - law.hardening(alpha) > 0
        dgamma = np.zeros(n)
        idx = np.flatnonzero(plastic)
        if len(idx):
            sub = law.take(idx)
            dgamma[idx] = sub._return_map(np.abs(trial[idx]), alpha[idx])
        sign = np.sign(trial)
        new = {**state, "plastic_strain": eps_p + dgamma * sign, "alpha": alpha + dgamma}
        return trial - p["E"] * dgamma * sign, new

    def _return_map(self, abs_trial: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """``dgamma`` solving ``g = 0`` by Newton from 0, spike by spike until converged (vectorised)."""
        E = np.asarray(self.E, dtype=float)
        dgamma = np.zeros_like(abs_trial)
        upper = abs_trial / E
        todo = np.ones(len(dgamma), dtype=bool)
        for _ in range(MAX_NEWTON):
            a = alpha + dgamma
            g = abs_trial - E * dgamma - self.hardening(a)
            todo &= np.abs(g) > NEWTON_RTOL * self.hardening(a)
            if not np.any(todo):
                break
            step = g / (E + self.hardening_slope(a))
            dgamma = np.where(todo, np.clip(dgamma + step, 0.0, upper), dgamma)
        return dgamma

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s| <= sigma_Y(alpha)`` up to rounding: the closed elastic domain."""
        return np.abs(stress) <= self.hardening(state["alpha"]) * (1.0 + ADMISSIBLE_RTOL)
