"""kappa and Lambda (docs/model.md §5): the formulas, their inverses, and one value in config, diagnostics
and guards."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog import regime
from hedgehog.config import parse_config
from hedgehog.guards import dt_suggestion
from hedgehog.runner import build_simulation
from tests.configs import die_config

positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(derandomize=True)
@given(n=st.integers(3, 200), E=positive, sigma_y=positive, r=positive, v=positive,
       kappa=st.floats(0.01, 1.99), lam=st.floats(1e-3, 1e3))
def test_derived_resistance_and_dt_hit_their_targets(n, E, sigma_y, r, v, kappa, lam) -> None:
    A = 2.0 * math.pi * r / n
    r_t = regime.resistance_for(lam, sigma_y, A, v)
    dt = regime.dt_for(kappa, r_t, r, n, E, A)
    assert regime.Lambda(r_t, v, sigma_y, A) == pytest.approx(lam, rel=1e-12)
    assert regime.kappa(n, E, A, r, dt, r_t) == pytest.approx(kappa, rel=1e-12)


def test_law_bounds_take_the_extremes_of_every_spike() -> None:
    import numpy as np

    from hedgehog import Prandtl

    laws = [Prandtl(E=np.array([100.0, 300.0]), yield_stress=np.array([6.0, 3.0])),
            Prandtl(E=50.0, yield_stress=4.0)]
    assert regime.law_bounds(laws) == (300.0, 3.0, 0.01)
    assert regime.law_bounds([]) == (0.0, math.inf, math.inf)


def test_config_diagnostics_and_guards_agree_on_one_kappa_and_lambda() -> None:
    """Spikes exactly ``r`` long: the built simulation has the config's targets, and the guard's
    dt_max is the dt at kappa = 1."""
    data = tomllib.loads(die_config(integrator="kappa = 0.4\nlambda = 1.5"))
    data["particles"].update(angle_jitter=0.0, length_jitter=0.0, radius=0.8)
    cfg = parse_config(data)
    sim = build_simulation(cfg)
    d = regime.numbers(sim, cfg.compact_velocity)
    assert d["kappa"] == pytest.approx(0.4, rel=1e-12) and d["Lambda"] == pytest.approx(1.5, rel=1e-12)
    dt_max, kappa = regime.stable_dt(sim)
    assert kappa == pytest.approx(0.4, rel=1e-12) and dt_max == pytest.approx(sim.dt / 0.4, rel=1e-12)
    assert f"{dt_max:.4g} s" in dt_suggestion(sim)
