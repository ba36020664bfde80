"""The quasi-static solver's compiled vector work equals the numpy expressions it replaced (finite input),
and a NaN anywhere in a trial's residual makes it unconverged."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hedgehog.integrators import kernels


def _numpy_measures(force: np.ndarray, moment: np.ndarray, radius: np.ndarray, f_ref: np.ndarray,
                    length_out: np.ndarray, length: np.ndarray, tol: np.ndarray,
                    scale: np.ndarray) -> tuple[np.ndarray, float, float, int]:
    nq = 3 * len(force)
    res = np.empty(nq + len(length))
    res[0:nq:3], res[1:nq:3], res[2:nq:3] = force[:, 0], force[:, 1], moment
    res[nq:] = length_out - length
    lerr = res[nq:] / tol
    merit = math.sqrt(float(np.sum((res[:nq] / scale) ** 2)) + float(np.sum(lerr * lerr)))
    per = np.maximum(np.hypot(force[:, 0], force[:, 1]), np.abs(moment) / radius) / f_ref
    p = int(np.argmax(per)) if len(per) else -1
    worst = max(float(per[p]) if len(per) else 0.0, float(np.max(np.abs(lerr))) if len(lerr) else 0.0)
    return res, merit, worst, p


def _numpy_step(step_c: np.ndarray, step_phi: np.ndarray, k: np.ndarray, ratio: float, force: np.ndarray,
                moment: np.ndarray, fire: bool, m: float, v_c: np.ndarray, v_phi: np.ndarray, reach: float,
                limit: float, c: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, ...]:
    v_c, v_phi = v_c.copy(), v_phi.copy()
    if fire:
        back = np.sum(force * v_c, axis=1) + moment * v_phi < 0.0
        v_c[back] = 0.0
        v_phi[back] = 0.0
    elif float(np.sum(step_c * v_c * k[:, :2]) + np.sum(step_phi * v_phi * (k[:, 2] * ratio))) < 0.0:
        v_c[:] = 0.0
        v_phi[:] = 0.0
    v_c = m * v_c + step_c
    v_phi = m * v_phi + step_phi
    v_c *= np.minimum(1.0, reach / np.maximum(np.hypot(v_c[:, 0], v_c[:, 1]), 1e-300))[:, None]
    np.clip(v_phi, -limit, limit, out=v_phi)
    return c + v_c, phi + v_phi, v_c, v_phi


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 30), s=st.integers(0, 60), seed=st.integers(0, 2**32 - 1))
def test_trial_measures_equal_numpy(n: int, s: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    args = (rng.normal(size=(n, 2)), rng.normal(size=n), rng.uniform(0.5, 2, n), rng.uniform(0.1, 1, n),
            rng.normal(size=s), rng.normal(size=s), rng.uniform(0.01, 1, s), rng.uniform(0.1, 1, 3 * n))
    res, merit, worst, p = kernels.trial_measures(*args)
    ref = _numpy_measures(*args)
    assert np.array_equal(res, ref[0])
    assert math.isclose(merit, ref[1], rel_tol=1e-13)
    assert worst == ref[2] and p == ref[3]


def test_trial_measures_nan_is_never_converged() -> None:
    force, moment = np.array([[1.0, 0.0], [np.nan, 0.0], [5.0, 0.0]]), np.zeros(3)
    one = np.ones(3)
    _, merit, worst, p = kernels.trial_measures(force, moment, one, one, np.zeros(2), np.zeros(2),
                                                  np.ones(2), np.ones(9))
    assert p == 1 and math.isnan(worst) and math.isnan(merit)
    _, _, worst, p = kernels.trial_measures(force[[0, 2]], moment[:2], one[:2], one[:2],
                                            np.array([0.0, np.nan]), np.zeros(2), np.ones(2), np.ones(6))
    assert p == 1 and math.isnan(worst)
    nan_moment = np.array([0.0, np.nan])
    _, _, worst, p = kernels.trial_measures(np.array([[1.0, 0.0], [2.0, 0.0]]), nan_moment, one[:2], one[:2],
                                            np.zeros(1), np.zeros(1), np.ones(1), np.ones(6))
    assert p == 1 and math.isnan(worst)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 30), fire=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_relaxation_step_equals_numpy(n: int, fire: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    step_c, step_phi = rng.normal(size=(n, 2)), rng.normal(size=n)
    k = rng.uniform(0.1, 2.0, (n, 3))
    force, moment = rng.normal(size=(n, 2)), rng.normal(size=n)
    v_c, v_phi = rng.normal(size=(n, 2)), rng.normal(size=n)
    c, phi = rng.normal(size=(n, 2)), rng.normal(size=n)
    common = (step_c, step_phi, k, 0.7, force, moment, fire, 0.9)
    ref = _numpy_step(*common, v_c, v_phi, 1.0, 0.5, c, phi)
    kv_c, kv_phi = v_c.copy(), v_phi.copy()
    new_c, new_phi = kernels.relaxation_step(*common, kv_c, kv_phi, 1.0, 0.5, c, phi)
    assert np.array_equal(new_c, ref[0]) and np.array_equal(new_phi, ref[1])
    assert np.array_equal(kv_c, ref[2]) and np.array_equal(kv_phi, ref[3])


def test_average_in_place() -> None:
    mean, value = np.arange(6.0).reshape(3, 2), np.ones((3, 2))
    expected = mean + 0.25 * (value - mean)
    kernels.average(mean, value, 0.25)
    assert np.array_equal(mean, expected)
