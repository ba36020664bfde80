"""Compiled twins of the quasi-static solver's vector work (docs/model.md §6.4, docs/quasistatic.md).

Between two evaluations the relaxation and each trial's bookkeeping made some forty numpy calls
on (N,)-sized arrays, each paying its dispatch; each kernel here is one pass with the same
arithmetic, element by element, as the numpy expressions it replaced, for finite input (on
die_1000 from D = 0.78 the same path and the same state to the last bit, 0.04 ms less per
evaluation of 2.4: docs/performance.md). Two differences: the sums are plain loops, whose rounding
may differ from numpy's pairwise sums in the last bits (only the merit and the sign of the
relaxation's power read them); and a NaN spike-length mismatch makes a trial's worst residual NaN,
so it is never converged (the numpy code's ``max(per[p], max |lerr|)`` dropped it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def trial_measures(force: np.ndarray, moment: np.ndarray, radius: np.ndarray, reference_force: np.ndarray,
                   length_out: np.ndarray, length: np.ndarray, length_tolerance: np.ndarray,
                   scale: np.ndarray) -> tuple[np.ndarray, float, float, int]:
    """``(residual, merit, worst, particle)`` of one trial (``_Trial``'s fields).

    ``residual`` (3N + S,): the particles' forces (N/m) and moments (N), then the length
    mismatches ``length_out - length`` (m); ``merit`` the 2-norm of the residual scaled by
    ``scale`` (forces, moments) and ``length_tolerance`` (lengths); ``worst`` the largest
    relative residual of §6.4, ``max(|F_p|, |m_p| / R_p) / f_ref`` over the particles and the
    scaled length mismatches (NaN where any is NaN); ``particle`` the particle with the largest
    force or moment residual, the first NaN one if any (-1 without particles).
    """
    n, s = force.shape[0], length.shape[0]
    nq = 3 * n
    res = np.empty(nq + s)
    sq = 0.0
    worst = 0.0
    p = -1
    top = -1.0
    for i in range(n):
        fx, fy, m = force[i, 0], force[i, 1], moment[i]
        res[3 * i], res[3 * i + 1], res[3 * i + 2] = fx, fy, m
        a, b, c = fx / scale[3 * i], fy / scale[3 * i + 1], m / scale[3 * i + 2]
        sq += a * a + b * b + c * c
        h, q = math.hypot(fx, fy), abs(m) / radius[i]
        per = (q if (q > h or q != q) else h) / reference_force[i]  # np.maximum's rule: NaN wins
        if per > top or per != per:
            if not (top != top):
                top, p = per, i
    if p >= 0:
        worst = top
    lw = 0.0
    for k in range(s):
        d = length_out[k] - length[k]
        res[nq + k] = d
        e = d / length_tolerance[k]
        sq += e * e
        if abs(e) > lw or e != e:
            lw = abs(e)
    if worst != worst or lw != lw:
        return res, math.sqrt(sq), math.nan, p
    return res, math.sqrt(sq), max(worst, lw), p


@nb.njit(cache=True, error_model="numpy")
def relaxation_step(step_c: np.ndarray, step_phi: np.ndarray, k: np.ndarray, ratio: float,
                    force: np.ndarray, moment: np.ndarray, fire: bool, momentum: float,
                    v_c: np.ndarray, v_phi: np.ndarray, reach: float, limit: float,
                    center: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The relaxation's move: restart, momentum, step limits; ``v_c``, ``v_phi`` updated in place.

    ``fire``: restart each particle whose power ``F . v + m omega`` is negative (the energy's
    descent, FIRE's rule); else set every velocity to zero if the stiffness-weighted power
    ``sum_p (k_x s_x v_x + k_y s_y v_y + ratio k_phi s_phi omega)`` of the step against the
    velocity is negative. Then ``v = momentum v +
    step``, ``|v_c|`` limited to ``reach`` (m) and ``|v_phi|`` to ``limit`` (rad). Returns the new
    centres (N, 2) and rotations (N,), fresh arrays (a trial keeps the ones it was given).
    """
    n = step_c.shape[0]
    if fire:
        for i in range(n):
            if force[i, 0] * v_c[i, 0] + force[i, 1] * v_c[i, 1] + moment[i] * v_phi[i] < 0.0:
                v_c[i, 0] = 0.0
                v_c[i, 1] = 0.0
                v_phi[i] = 0.0
    else:
        power = 0.0
        for i in range(n):
            power += (step_c[i, 0] * v_c[i, 0] * k[i, 0] + step_c[i, 1] * v_c[i, 1] * k[i, 1]
                      + step_phi[i] * v_phi[i] * (k[i, 2] * ratio))
        if power < 0.0:
            v_c[:] = 0.0
            v_phi[:] = 0.0
    c = np.empty((n, 2))
    phi = np.empty(n)
    for i in range(n):
        vx = momentum * v_c[i, 0] + step_c[i, 0]
        vy = momentum * v_c[i, 1] + step_c[i, 1]
        f = min(1.0, reach / max(math.hypot(vx, vy), 1e-300))
        vx *= f
        vy *= f
        w = min(max(momentum * v_phi[i] + step_phi[i], -limit), limit)
        v_c[i, 0], v_c[i, 1], v_phi[i] = vx, vy, w
        c[i, 0] = center[i, 0] + vx
        c[i, 1] = center[i, 1] + vy
        phi[i] = rotation[i] + w
    return c, phi


@nb.njit(cache=True)
def average(mean: np.ndarray, value: np.ndarray, weight: float) -> None:
    """``mean += weight (value - mean)`` in place, for flat or (N, 2) arrays of the same shape."""
    m, v = mean.reshape(-1), value.reshape(-1)
    for i in range(m.shape[0]):
        m[i] += weight * (v[i] - m[i])
