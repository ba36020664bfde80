"""Combined isotropic/kinematic linear hardening (docs/model.md §3; Simo and Hughes, ch. 1, box 1.5)."""

from __future__ import annotations

from typing import ClassVar

import attrs
import numpy as np

from hedgehog.laws import SpikeLaw, State, parameter_field

#: Relative slack of :meth:`LinearHardening.admissible` for floating-point rounding.
ADMISSIBLE_RTOL = 1e-9


@attrs.frozen
class LinearHardening(SpikeLaw):
    """Elastic spring in series with a friction slider whose yield surface grows and moves.

    Yield function (Simo and Hughes, ch. 1, box 1.5; docs/model.md §3)
    ``f = |s - q| - (sigma_y + K alpha)`` with back stress ``q`` (Pa) and equivalent
    plastic strain ``alpha``. Backward-Euler return mapping, exact for linear hardening:
    trial ``s_tr = E (eps - eps_p)``, ``xi_tr = s_tr - q``, ``f_tr = |xi_tr| - (sigma_y + K alpha)``;
    if ``f_tr > 0``: ``dgamma = f_tr / (E + K + H)``, ``s = s_tr - E dgamma sign(xi_tr)``,
    ``eps_p += dgamma sign(xi_tr)``, ``q += H dgamma sign(xi_tr)``, ``alpha += dgamma``.
    On monotone loading past yield the tangent is ``E (K + H) / (E + K + H)``.

    State arrays: ``plastic_strain`` (eps_p, compression positive), ``alpha``
    (equivalent plastic strain, >= 0, never decreases) and ``back_stress`` (q, Pa).
    ``K = H = 0`` is the Prandtl law.
    """

    E: float | np.ndarray = parameter_field("Pa", "Young's modulus")
    yield_stress: float | np.ndarray = parameter_field("Pa", "initial yield stress sigma_y")
    isotropic_modulus: float | np.ndarray = parameter_field(
        "Pa", "isotropic hardening modulus K: the yield radius grows by K per unit alpha", default=0.0)
    kinematic_modulus: float | np.ndarray = parameter_field(
        "Pa", "kinematic hardening modulus H: the back stress moves by H per unit plastic strain",
        default=0.0)

    parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress", "isotropic_modulus", "kinematic_modulus")
    positive_parameters: ClassVar[tuple[str, ...]] = ("E", "yield_stress")
    nonnegative_parameters: ClassVar[tuple[str, ...]] = ("isotropic_modulus", "kinematic_modulus")
    units: ClassVar[dict[str, str]] = {"E": "Pa", "yield_stress": "Pa", "isotropic_modulus": "Pa",
                                       "kinematic_modulus": "Pa"}

    def initial_state(self, n: int) -> State:
        return {"plastic_strain": np.zeros(n), "alpha": np.zeros(n), "back_stress": np.zeros(n)}

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        eps_p, alpha, q = state["plastic_strain"], state["alpha"], state["back_stress"]
        K, H = self.isotropic_modulus, self.kinematic_modulus
        trial = self.E * (strain - eps_p)
        xi = trial - q
        f_trial = np.abs(xi) - (self.yield_stress + K * alpha)
        plastic = f_trial > 0
        dgamma = np.where(plastic, f_trial, 0.0) / (self.E + K + H)
        step = dgamma * np.sign(xi)
        new = {
            **state,
            "plastic_strain": np.where(plastic, eps_p + step, eps_p),
            "alpha": np.where(plastic, alpha + dgamma, alpha),
            "back_stress": np.where(plastic, q + H * step, q),
        }
        return np.where(plastic, trial - self.E * step, trial), new

    def trial_energy_density(self, strain: np.ndarray, state: State, dt: float) -> np.ndarray:
        """``psi = int_{eps_p}^{eps} s de`` (J/m^3) of the trial from ``state``, compression only (0 for
        ``eps <= eps_p``, where a spike is free).

        In the trial stress ``y = E (eps - eps_p)`` the return mapping's stress is piecewise linear:
        ``y`` on the elastic interval ``[q - R, q + R]`` (``R = sigma_y + K alpha``), slope ``m / E``
        outside it with ``m = E (K + H) / (E + K + H)`` the plastic tangent; ``psi = (G(y) - G(0)) / E``
        with ``G`` its antiderivative in ``y``.
        """
        E, K, H = self.E, self.isotropic_modulus, self.kinematic_modulus
        q = state["back_stress"]
        radius = self.yield_stress + K * state["alpha"]
        lo, hi, ratio = q - radius, q + radius, (K + H) / (E + K + H)

        def antiderivative(y: np.ndarray) -> np.ndarray:
            c = np.clip(y, lo, hi)
            over, under = np.maximum(y - hi, 0.0), np.minimum(y - lo, 0.0)
            return (0.5 * c * c + hi * over + 0.5 * ratio * over * over
                    + lo * under + 0.5 * ratio * under * under)

        y = E * np.maximum(strain - state["plastic_strain"], 0.0)
        return (antiderivative(y) - antiderivative(np.zeros_like(y))) / E

    def relax(self, state: State, dt: float) -> State:
        """A free spike carries zero stress: return its state onto the yield surface at ``s = 0``.

        Zero stress is admissible unless the back stress has outgrown the yield radius,
        ``|q| > sigma_y + K alpha`` (possible only with ``H > 0`` after a large plastic
        strain). Then the stress-controlled return at ``s = 0`` flows in reverse:
        ``dgamma = (|q| - sigma_y - K alpha) / (K + H)``, ``eps_p -= dgamma sign(q)``,
        ``q -= H dgamma sign(q)``, ``alpha += dgamma``. Otherwise the state is unchanged
        (docs/model.md §2.3: the state evolves as the law says for zero force).
        """
        eps_p, alpha, q = state["plastic_strain"], state["alpha"], state["back_stress"]
        K, H = self.isotropic_modulus, self.kinematic_modulus
        excess = np.abs(q) - (self.yield_stress + K * alpha)
        flows = excess > 0
        if not np.any(flows):
            return state
        modulus = np.where(flows, K + H, 1.0)
        dgamma = np.where(flows, excess, 0.0) / modulus
        step = dgamma * np.sign(q)
        return {
            **state,
            "plastic_strain": np.where(flows, eps_p - step, eps_p),
            "alpha": np.where(flows, alpha + dgamma, alpha),
            "back_stress": np.where(flows, q - H * step, q),
        }

    def admissible(self, stress: np.ndarray, state: State) -> np.ndarray:
        """``|s - q| <= sigma_y + K alpha`` up to rounding (the closed elastic domain)."""
        radius = self.yield_stress + self.isotropic_modulus * state["alpha"]
        return np.abs(stress - state["back_stress"]) <= radius * (1.0 + ADMISSIBLE_RTOL)

    def dissipation_density(self, stress: np.ndarray, state: State, new_state: State) -> np.ndarray:
        """Energy dissipated per unit volume in the step (J/m^3): ``sigma_y dgamma >= 0``.

        ``s d(eps_p)`` (docs/model.md §3's plastic work) also contains the energy put
        into hardening, ``K alpha dalpha + q d(eps_p)``; with kinematic hardening it is
        negative during reverse yielding at positive stress, the dissipation is not.
        """
        return self.yield_stress * (new_state["alpha"] - state["alpha"])
