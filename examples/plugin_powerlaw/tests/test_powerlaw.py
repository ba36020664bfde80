"""Tests of the power-law hardening spike law: hedgehog's conformance kit plus closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hedgehog_powerlaw import PowerLawHardening
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog import Prandtl, ValidationError
from hedgehog.registry import load_class
from hedgehog.testing import check_spike_law


# -- the conformance kit: every property hedgehog relies on, in three lines ------------------
@pytest.mark.parametrize("exponent", [0.0, 0.3, 1.0])
def test_conformance_kit(exponent: float) -> None:
    check_spike_law(lambda: PowerLawHardening(E=100.0, yield_stress=1.0, eps0=0.01, exponent=exponent))


def test_conformance_kit_with_per_spike_parameters() -> None:
    check_spike_law(lambda: PowerLawHardening(E=[100.0, 300.0, 50.0], yield_stress=[1.0, 2.0, 0.5],
                                              eps0=[0.01, 0.1, 0.002], exponent=[0.1, 0.5, 0.9]))


# -- registration ------------------------------------------------------------------------------
def test_registered_by_entry_point() -> None:
    assert load_class("spike_law", "powerlaw") is PowerLawHardening


# -- closed forms ------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(1e-3, 0.1), st.floats(0.0, 0.5))
def test_monotone_loading_stays_on_the_hardening_curve(m: float, eps0: float, strain: float) -> None:
    """One step to ``eps`` past yield: ``s = sigma_Y(alpha)`` with ``alpha = eps - s / E``."""
    E, sy = 100.0, 1.0
    law = PowerLawHardening(E=E, yield_stress=sy, eps0=eps0, exponent=m)
    s, state = law.stress(np.array([strain]), law.initial_state(1), 1e-3)
    if strain <= sy / E:
        assert s[0] == pytest.approx(E * strain, rel=1e-14) and state["alpha"][0] == 0.0
    else:
        alpha = strain - s[0] / E
        assert state["alpha"][0] == pytest.approx(alpha, rel=1e-9, abs=1e-15)
        assert s[0] == pytest.approx(sy * (1.0 + alpha / eps0) ** m, rel=1e-11)


def test_zero_exponent_is_prandtl() -> None:
    path = np.concatenate([np.linspace(0, 0.05, 20), np.linspace(0.05, -0.03, 30)])
    a = PowerLawHardening(E=100.0, yield_stress=1.0, exponent=0.0)
    b = Prandtl(E=100.0, yield_stress=1.0)
    sa, sb = a.initial_state(1), b.initial_state(1)
    for eps in path:
        stress_a, sa = a.stress(np.array([eps]), sa, 1e-3)
        stress_b, sb = b.stress(np.array([eps]), sb, 1e-3)
        assert stress_a[0] == pytest.approx(stress_b[0], rel=1e-12, abs=1e-15)


def test_hardening_raises_the_reload_yield_stress() -> None:
    law = PowerLawHardening(E=100.0, yield_stress=1.0, eps0=0.01, exponent=0.5)
    s1, st1 = law.stress(np.array([0.1]), law.initial_state(1), 1e-3)
    s2, st2 = law.stress(np.array([0.1 - 0.5 * s1[0] / 100.0]), st1, 1e-3)
    assert s2[0] == pytest.approx(0.5 * s1[0], rel=1e-12)
    assert st2["alpha"][0] == st1["alpha"][0]
    assert s1[0] > 1.0


def test_exponent_above_one_is_rejected() -> None:
    with pytest.raises(ValidationError, match=r"law\.exponent"):
        PowerLawHardening(E=1.0, yield_stress=1.0, exponent=1.5).validate()
