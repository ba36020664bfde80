"""Conformance kit for any :class:`~hedgehog.laws.SpikeLaw` (docs/model.md §3; docs/laws.md).

A spike law maps the total compressive strain of many spikes and their state
to stresses (Pa) and a new state, vectorised and pure. This module checks, for
any law, the properties the engine relies on:

* :func:`check_initial_state` -- ``initial_state(n)`` holds ``plastic_strain`` and
  float64 arrays of shape ``(n,)``, fresh on every call;
* :func:`check_shapes_and_dtypes` -- stress and state keep shape ``(n,)``, float64 and keys;
* :func:`check_finite` -- finite outputs for finite inputs (also at 200 yield strains);
* :func:`check_pure` -- neither the strain nor the state (nor the law) is mutated;
* :func:`check_vectorised` -- all spikes at once equal each spike alone, and a law
  rebuilt with :meth:`~hedgehog.laws.SpikeLaw.concatenate` (as the engine groups laws)
  gives the same;
* :func:`check_zero_increment` -- repeating the strain of a converged state changes nothing;
* :func:`check_admissible` -- converged stresses satisfy
  :meth:`~hedgehog.laws.SpikeLaw.admissible` (or a bound passed in);
* :func:`check_elastic_unloading` -- after plastic flow, a strain step back by less than
  ``2 sigma_y / E`` changes the stress by exactly ``E`` times it and the state not at all;
* :func:`check_dissipation` -- the energy dissipated per step is never negative;
* :func:`check_relax` -- ``relax`` (free spikes, zero stress) is pure, keeps the state's
  layout, leaves a state alone when zero stress is admissible for it, and ends admissible.

"Converged" means held at its strain until the state stops changing (:func:`converge`):
a rate-independent law is converged after every step; a rate-dependent one (Perzyna)
relaxes its over-stress during the hold, done with the long step ``hold_dt``.

Dissipation: a law may define ``dissipation_density(stress, state, new_state)`` (J/m^3 per
step); otherwise the kit uses the plastic work ``s * d(eps_p)`` of docs/model.md §3.

Use from a plugin's test suite::

    from hedgehog.testing.laws import check_spike_law
    def test_my_law():
        check_spike_law(lambda: MyLaw(E=100.0, yield_stress=1.0, exponent=0.3))

Every check raises :class:`AssertionError` naming the check, the path, the step and
the spike. :func:`strain_paths` is a hypothesis strategy for property tests of single
checks, e.g. ``@given(strain_paths(amplitude=0.05)) def test(p): check_pure(law, p)``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Collection, Sequence
from typing import Any

import attrs
import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hedgehog.laws import SpikeLaw, State

__all__ = ["CHECKS", "AdmissibleFn", "LawFactory", "LawStep", "check_admissible", "check_dissipation",
           "check_elastic_unloading", "check_finite", "check_initial_state", "check_pure", "check_relax",
           "check_shapes_and_dtypes", "check_spike_law", "check_vectorised", "check_zero_increment",
           "converge", "run_path", "standard_paths", "strain_paths", "yield_strain"]

LawFactory = Callable[[], SpikeLaw]
Paths = np.ndarray | Sequence[np.ndarray]
AdmissibleFn = Callable[[np.ndarray, State], np.ndarray]

#: Names of the checks :func:`check_spike_law` runs (pass some as ``skip=``).
CHECKS: tuple[str, ...] = ("initial_state", "shapes_and_dtypes", "finite", "pure", "vectorised",
                           "zero_increment", "admissible", "elastic_unloading", "dissipation", "relax",
                           "trial_energy")


# -- strategies and standard paths --------------------------------------------------------
_SPIKES = st.integers(1, 4)
_STEPS = st.integers(1, 30)


@st.composite
def strain_paths(draw: st.DrawFn, n_spikes: int | st.SearchStrategy[int] = _SPIKES,
                 n_steps: int | st.SearchStrategy[int] = _STEPS, amplitude: float = 0.05,
                 max_increment: float | None = None, compressive: bool = False) -> np.ndarray:
    """Random strain paths, float64 arrays of shape ``(n_steps, n_spikes)`` (dimensionless).

    Row ``k`` is the total strain of every spike at step ``k`` (the path starts from the
    virgin state). Increments are uniform in ``[-max_increment, max_increment]``
    (default ``amplitude / 3``) with exact holds (zero increments) mixed in; the strain is
    clipped to ``[-amplitude, amplitude]`` (``[0, amplitude]`` with ``compressive``, the
    only strains the engine's contacts produce). Choose ``amplitude`` a few yield strains.
    """
    n = draw(n_spikes) if isinstance(n_spikes, st.SearchStrategy) else int(n_spikes)
    m = draw(n_steps) if isinstance(n_steps, st.SearchStrategy) else int(n_steps)
    inc = amplitude / 3.0 if max_increment is None else float(max_increment)
    unit = st.one_of(st.just(0.0), st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False))
    steps = draw(hnp.arrays(np.float64, (m, n), elements=unit))
    lower = 0.0 if compressive else -amplitude
    path = np.empty((m, n))
    current = np.zeros(n)
    for k in range(m):
        current = np.clip(current + inc * steps[k], lower, amplitude)
        path[k] = current
    return path


def yield_strain(law: SpikeLaw, n: int) -> np.ndarray:
    """``sigma_y / E`` of every spike (dimensionless), shape ``(n,)``."""
    p = law.broadcast(n)
    return np.asarray(p["yield_stress"] / p["E"], dtype=float)


def standard_paths(law: SpikeLaw, n: int, seed: int = 0) -> list[np.ndarray]:
    """The deterministic paths :func:`check_spike_law` uses, in units of each spike's yield strain.

    A cycle ``0 -> 3 -> 0 -> -3 -> 0`` (spike ``i`` scaled by ``1 + i / n``), a seeded random
    walk with holds, a compressive random walk with large jumps (engine-like), and a
    coarse excursion to +-200 yield strains.
    """
    ey = yield_strain(law, n)
    scale = ey * (1.0 + np.arange(n) / max(n, 1))
    legs = [np.linspace(a, b, 16)[1:] for a, b in ((0, 3), (3, 0), (0, -3), (-3, 0))]
    cycle = np.concatenate(legs)[:, None] * scale[None, :]
    rng = np.random.default_rng(seed)
    inc = rng.normal(0.0, 0.7, (80, n)) * (rng.random((80, n)) > 0.2)
    walk = np.cumsum(inc, axis=0) * ey
    jumps = rng.normal(0.0, 1.5, (60, n)) * (rng.random((60, n)) > 0.3)
    compressive = np.empty((60, n))
    current = np.zeros(n)
    for k in range(60):
        current = np.clip(current + jumps[k], 0.0, 8.0)
        compressive[k] = current
    compressive *= ey
    big = np.array([10.0, 50.0, 200.0, 200.0, 0.0, -200.0, 30.0])[:, None] * ey[None, :]
    return [cycle, walk, compressive, big]


# -- running a path -----------------------------------------------------------------------
@attrs.frozen
class LawStep:
    """One call of :meth:`~hedgehog.laws.SpikeLaw.stress` along a path."""

    strain: np.ndarray   #: (n,) total strain given
    before: State        #: state given
    stress: np.ndarray   #: (n,) stress returned (Pa)
    after: State         #: state returned


def run_path(law: SpikeLaw, path: np.ndarray, dt: float) -> list[LawStep]:
    """Drive ``law`` along ``path`` (``(n_steps, n)``) from its initial state with step ``dt`` (s)."""
    path = np.asarray(path, dtype=float)
    state = law.initial_state(path.shape[1])
    out = []
    for strain in path:
        eps = strain.copy()
        s, new = law.stress(eps, state, dt)
        out.append(LawStep(strain=eps, before=state, stress=np.asarray(s), after=new))
        state = new
    return out


def _scale(a: np.ndarray, b: np.ndarray) -> float:
    m = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    return m if m > 0 else 1.0


def _states_close(a: State, b: State, rtol: float) -> bool:
    if a.keys() != b.keys():
        return False
    return all(np.allclose(a[k], b[k], rtol=rtol, atol=rtol * _scale(a[k], b[k])) for k in a)


def converge(law: SpikeLaw, strain: np.ndarray, state: State, hold_dt: float, max_holds: int = 20,
             rtol: float = 1e-13) -> tuple[np.ndarray, State]:
    """Hold ``strain`` with steps ``hold_dt`` (s) until the state stops changing; (stress, state).

    A rate-independent law returns after one hold. The loop ends after ``max_holds``
    holds even if the state still moves (the later checks then report it).
    """
    s, new = law.stress(strain, state, hold_dt)
    for _ in range(max_holds):
        s2, newer = law.stress(strain, new, hold_dt)
        done = _states_close(new, newer, rtol)
        s, new = s2, newer
        if done:
            break
    return np.asarray(s), new


# -- helpers ------------------------------------------------------------------------------
def _as_law(law: SpikeLaw | LawFactory) -> SpikeLaw:
    if isinstance(law, SpikeLaw):
        return law
    made = law()
    if not isinstance(made, SpikeLaw):
        raise AssertionError(f"law factory returned {type(made).__name__}, not a SpikeLaw")
    return made


def _paths(law: SpikeLaw, paths: Paths | None, n: int | None = None, seed: int = 0) -> list[np.ndarray]:
    if paths is None:
        nv = law.n_values()
        return standard_paths(law, nv if nv is not None else (n or 4), seed)
    if isinstance(paths, np.ndarray):
        paths = [paths]
    out = []
    for p in paths:
        arr = np.asarray(p, dtype=float)
        if arr.ndim == 1:
            arr = arr[:, None]
        nv = law.n_values()
        if nv is not None and arr.shape[1] != nv:
            raise AssertionError(f"path has {arr.shape[1]} spikes, the law's parameter arrays {nv}")
        out.append(arr)
    return out


def _where(name: str, ip: int, k: int, mask: np.ndarray | None = None) -> str:
    spike = "" if mask is None or not np.any(mask) else f", spike {int(np.flatnonzero(mask)[0])}"
    return f"{name}: path {ip}, step {k}{spike}"


def _law_params(law: SpikeLaw) -> dict[str, Any]:
    return {f.name: copy.deepcopy(getattr(law, f.name)) for f in attrs.fields(type(law))}  # type: ignore[arg-type]


def _dissipation(law: SpikeLaw, stress: np.ndarray, before: State, after: State) -> np.ndarray:
    fn = getattr(law, "dissipation_density", None)
    if fn is not None:
        return np.asarray(fn(stress, before, after), dtype=float)
    return stress * (after["plastic_strain"] - before["plastic_strain"])


# -- the checks ---------------------------------------------------------------------------
def check_initial_state(law: SpikeLaw | LawFactory, n: int = 5) -> None:
    """``initial_state(n)``: a dict holding ``plastic_strain``; finite float64 arrays of shape ``(n,)``."""
    law = _as_law(law)
    n = law.n_values() or n
    st0 = law.initial_state(n)
    if not isinstance(st0, dict) or "plastic_strain" not in st0:
        raise AssertionError(f"initial_state: must be a dict containing 'plastic_strain', got {st0!r}")
    for key, arr in st0.items():
        if not isinstance(arr, np.ndarray) or arr.shape != (n,) or arr.dtype != np.float64:
            raise AssertionError(f"initial_state[{key!r}]: must be a float64 array of shape ({n},), "
                                 f"got {type(arr).__name__} {getattr(arr, 'shape', None)} "
                                 f"{getattr(arr, 'dtype', None)}")
        if not np.all(np.isfinite(arr)):
            raise AssertionError(f"initial_state[{key!r}]: must be finite")
    again = law.initial_state(n)
    for key in st0:
        if np.shares_memory(st0[key], again[key]):
            raise AssertionError(f"initial_state[{key!r}]: two calls share one array")


def check_shapes_and_dtypes(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3
                            ) -> int:
    """Stress and every state array stay float64 of shape ``(n,)``, with the initial state's keys."""
    law = _as_law(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        n = path.shape[1]
        keys = law.initial_state(n).keys()
        for k, step in enumerate(run_path(law, path, dt)):
            where = _where("shapes_and_dtypes", ip, k)
            if step.stress.shape != (n,) or step.stress.dtype != np.float64:
                raise AssertionError(f"{where}: stress has shape {step.stress.shape} and dtype "
                                     f"{step.stress.dtype}, expected ({n},) float64")
            if step.after.keys() != keys:
                raise AssertionError(f"{where}: state keys {sorted(step.after)} != {sorted(keys)}")
            for key, arr in step.after.items():
                arr = np.asarray(arr)
                if arr.shape != (n,) or arr.dtype != np.float64:
                    raise AssertionError(f"{where}: state[{key!r}] has shape {arr.shape} and dtype "
                                         f"{arr.dtype}, expected ({n},) float64")
            count += 1
    return count


def check_finite(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3) -> int:
    """Finite strains give finite stresses and states."""
    law = _as_law(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        for k, step in enumerate(run_path(law, path, dt)):
            bad = ~np.isfinite(step.stress)
            for key, arr in step.after.items():
                bad = bad | ~np.isfinite(arr)
                if np.any(bad):
                    raise AssertionError(f"{_where('finite', ip, k, bad)}: non-finite stress or "
                                         f"state[{key!r}] for strain {step.strain}")
            count += 1
    return count


def check_pure(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3) -> int:
    """``stress`` and ``relax`` mutate neither the strain, nor the state arrays, nor the law."""
    law = _as_law(law)
    params = _law_params(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        state = law.initial_state(path.shape[1])
        for k, strain in enumerate(path):
            eps = strain.copy()
            kept_eps, kept = eps.copy(), {key: np.array(v, copy=True) for key, v in state.items()}
            _, new = law.stress(eps, state, dt)
            where = _where("pure", ip, k)
            if not np.array_equal(eps, kept_eps):
                raise AssertionError(f"{where}: stress() mutated its strain argument")
            if state.keys() != kept.keys() or not all(np.array_equal(state[key], kept[key]) for key in kept):
                raise AssertionError(f"{where}: stress() mutated its state argument")
            kept_new = {key: np.array(v, copy=True) for key, v in new.items()}
            law.relax(new, dt)
            if new.keys() != kept_new.keys() or not all(np.array_equal(new[key], kept_new[key])
                                                        for key in kept_new):
                raise AssertionError(f"{where}: relax() mutated its state argument")
            state = new
            count += 1
    for name, value in params.items():
        if not np.array_equal(np.asarray(getattr(law, name)), np.asarray(value)):
            raise AssertionError(f"pure: the law's field {name!r} changed")
    return count


def check_vectorised(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                     rtol: float = 1e-12) -> int:
    """All spikes in one call equal each spike alone (``law.take([i])``), and equal a law
    rebuilt spike by spike with ``concatenate`` (the engine's grouping)."""
    law = _as_law(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        n = path.shape[1]
        whole = run_path(law, path, dt)
        parts = [law.take(np.array([i])) for i in range(n)]
        glued = type(law).concatenate(parts, [1] * n)
        for label, other in (("concatenated", run_path(glued, path, dt)),):
            _compare_runs(whole, other, rtol, f"vectorised ({label})", ip)
        for i, part in enumerate(parts):
            alone = run_path(part, path[:, i:i + 1], dt)
            for k, (a, b) in enumerate(zip(whole, alone, strict=True)):
                where = f"vectorised: path {ip}, step {k}, spike {i}"
                if not np.allclose(a.stress[i], b.stress[0], rtol=rtol,
                                   atol=rtol * _scale(a.stress, b.stress)):
                    raise AssertionError(f"{where}: stress {a.stress[i]!r} in the array, "
                                         f"{b.stress[0]!r} alone")
                for key in a.after:
                    if not np.allclose(a.after[key][i], b.after[key][0], rtol=rtol,
                                       atol=rtol * _scale(a.after[key], b.after[key])):
                        raise AssertionError(f"{where}: state[{key!r}] {a.after[key][i]!r} in the "
                                             f"array, {b.after[key][0]!r} alone")
                count += 1
    return count


def _compare_runs(a_run: list[LawStep], b_run: list[LawStep], rtol: float, name: str, ip: int) -> None:
    for k, (a, b) in enumerate(zip(a_run, b_run, strict=True)):
        bad = ~np.isclose(a.stress, b.stress, rtol=rtol, atol=rtol * _scale(a.stress, b.stress))
        if np.any(bad):
            raise AssertionError(f"{_where(name, ip, k, bad)}: stresses differ")
        if not _states_close(a.after, b.after, rtol):
            raise AssertionError(f"{_where(name, ip, k)}: states differ")


def check_zero_increment(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                         hold_dt: float | None = None, rtol: float = 1e-9) -> int:
    """From a converged state, a step at the same strain returns the same stress and state."""
    law = _as_law(law)
    hold = 1e12 * dt if hold_dt is None else hold_dt
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        for k, step in enumerate(run_path(law, path, dt)):
            s0, st0 = converge(law, step.strain, step.after, hold)
            s1, st1 = law.stress(step.strain.copy(), st0, dt)
            sig = _scale(law.broadcast(len(s0))["yield_stress"], s0)
            bad = ~np.isclose(s1, s0, rtol=rtol, atol=rtol * sig)
            if np.any(bad):
                raise AssertionError(f"{_where('zero_increment', ip, k, bad)}: stress {s0[bad][0]!r} "
                                     f"became {np.asarray(s1)[bad][0]!r} at unchanged strain")
            if not _states_close(st0, st1, rtol):
                raise AssertionError(f"{_where('zero_increment', ip, k)}: the state changed at "
                                     "unchanged strain")
            count += 1
    return count


def check_admissible(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                     hold_dt: float | None = None, admissible: AdmissibleFn | None = None) -> int:
    """Stresses lie in the admissible set (``law.admissible``, or ``admissible`` if given).

    Every converged stress must; on a path where the law is rate-independent (the same
    results with steps ``dt`` and ``1000 dt``) every stress returned must, too.
    """
    law = _as_law(law)
    test = law.admissible if admissible is None else admissible
    hold = 1e12 * dt if hold_dt is None else hold_dt
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        run = run_path(law, path, dt)
        slow = run_path(law, path, 1e3 * dt)
        rate_independent = all(np.array_equal(a.stress, b.stress) and _states_close(a.after, b.after, 0.0)
                               for a, b in zip(run, slow, strict=True))
        for k, step in enumerate(run):
            s, st_ = converge(law, step.strain, step.after, hold)
            candidates = [("converged", s, st_)]
            if rate_independent:
                candidates.append(("returned", step.stress, step.after))
            for label, stress, state in candidates:
                ok = np.asarray(test(stress, state), dtype=bool)
                if ok.shape != stress.shape:
                    raise AssertionError(f"admissible: returned shape {ok.shape}, expected {stress.shape}")
                if not np.all(ok):
                    raise AssertionError(f"{_where('admissible', ip, k, ~ok)}: {label} stress "
                                         f"{stress[~ok][0]!r} outside the admissible set")
            count += 1
    return count


def check_elastic_unloading(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                            hold_dt: float | None = None, fraction: float = 0.5, rtol: float = 1e-9
                            ) -> int:
    """After plastic flow, stepping the strain back by ``fraction * sigma_y / E`` is elastic.

    At every step where the converged state's plastic strain moved (direction ``d``), the
    strain goes back by ``delta = fraction * sigma_y / E`` (``fraction < 2``; the elastic
    range of a hardening law is at least ``2 sigma_y`` wide): the stress must change by
    ``-d E delta`` and the state not at all. Returns the number of spike-steps checked.
    """
    law = _as_law(law)
    hold = 1e12 * dt if hold_dt is None else hold_dt
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        n = path.shape[1]
        p = law.broadcast(n)
        delta = fraction * p["yield_stress"] / p["E"]
        for k, step in enumerate(run_path(law, path, dt)):
            s0, st0 = converge(law, step.strain, step.after, hold)
            flow = st0["plastic_strain"] - step.before["plastic_strain"]
            d = np.sign(flow)
            plastic = np.abs(flow) > 1e-9 * delta
            if not np.any(plastic):
                continue
            eps = np.where(plastic, step.strain - d * delta, step.strain)
            s1, st1 = law.stress(eps, st0, dt)
            expected = s0 - d * p["E"] * delta
            tol = rtol * p["yield_stress"]
            bad = plastic & ~(np.abs(s1 - expected) <= tol)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise AssertionError(f"{_where('elastic_unloading', ip, k, bad)}: unloading by "
                                     f"{delta[i]!r} from stress {s0[i]!r} gave {s1[i]!r}, expected "
                                     f"{expected[i]!r} (slope E = {p['E'][i]!r})")
            for key in st0:
                moved = plastic & ~np.isclose(st1[key], st0[key], rtol=rtol,
                                              atol=rtol * _scale(st0[key], st1[key]))
                if np.any(moved):
                    raise AssertionError(f"{_where('elastic_unloading', ip, k, moved)}: state[{key!r}] "
                                         "changed during elastic unloading")
            count += int(np.sum(plastic))
    return count


def check_dissipation(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3) -> int:
    """The energy dissipated per unit volume in every step is >= 0 (to rounding).

    It is ``law.dissipation_density(stress, state, new_state)`` if the law defines it,
    else the plastic work density ``s d(eps_p)`` (docs/model.md §3, per unit ``A L``).
    """
    law = _as_law(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        n = path.shape[1]
        p = law.broadcast(n)
        tol = 1e-12 * p["yield_stress"] * p["yield_stress"] / p["E"]
        for k, step in enumerate(run_path(law, path, dt)):
            dis = _dissipation(law, step.stress, step.before, step.after)
            bad = ~(dis >= -tol)
            if np.any(bad):
                raise AssertionError(f"{_where('dissipation', ip, k, bad)}: dissipated energy "
                                     f"{dis[bad][0]!r} J/m^3 < 0")
            count += 1
    return count


def check_relax(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                hold_dt: float | None = None, admissible: AdmissibleFn | None = None,
                rtol: float = 1e-12) -> int:
    """``relax(state, dt)`` of a free spike (zero stress) keeps the layout, ends with zero stress
    admissible, and leaves alone every spike for which zero stress was admissible already."""
    law = _as_law(law)
    test = law.admissible if admissible is None else admissible
    hold = 1e12 * dt if hold_dt is None else hold_dt
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        n = path.shape[1]
        zero = np.zeros(n)
        for k, step in enumerate(run_path(law, path, dt)):
            _, st0 = converge(law, step.strain, step.after, hold)
            st1 = law.relax(st0, dt)
            where = _where("relax", ip, k)
            if st1.keys() != st0.keys():
                raise AssertionError(f"{where}: relax changed the state keys")
            for key in st1:
                if np.shape(st1[key]) != (n,):
                    raise AssertionError(f"{where}: relax returned state[{key!r}] of shape "
                                         f"{np.shape(st1[key])}")
            before = np.asarray(test(zero, st0), dtype=bool)
            after = np.asarray(test(zero, st1), dtype=bool)
            if not np.all(after):
                raise AssertionError(f"{_where('relax', ip, k, ~after)}: zero stress is still "
                                     "inadmissible after relax")
            for key in st0:
                moved = before & ~np.isclose(st1[key], st0[key], rtol=rtol,
                                             atol=rtol * _scale(st0[key], st1[key]))
                if np.any(moved):
                    raise AssertionError(f"{_where('relax', ip, k, moved)}: relax changed state[{key!r}] "
                                         "of a spike whose zero stress was admissible")
            count += 1
    return count


def check_trial_energy(law: SpikeLaw | LawFactory, paths: Paths | None = None, dt: float = 1e-3,
                       rtol: float = 1e-6) -> int:
    """Where the law gives :meth:`~hedgehog.laws.SpikeLaw.trial_energy_density`: it is 0 at ``eps_p``, not
    negative where zero stress is admissible (``law.admissible``), and its derivative is the stress of the
    same trial at every compressive trial (strain above ``eps_p``) along the paths, from every state the
    paths reach: central differences of step ``h = 1e-7 sigma_y / E``, to ``rtol`` times the larger of
    ``sigma_y`` and the stress, plus their rounding (``1e-14 |psi| / h``). A law without it passes (0
    checks)."""
    law = _as_law(law)
    count = 0
    for ip, path in enumerate(_paths(law, paths)):
        p = law.broadcast(path.shape[1])
        sy = np.asarray(p["yield_stress"], dtype=float)
        h = 1e-7 * sy / np.asarray(p["E"], dtype=float)
        for k, step in enumerate(run_path(law, path, dt)):
            st = step.before
            psi = law.trial_energy_density(step.strain, st, dt)
            if psi is None:
                return count
            ep = np.asarray(st["plastic_strain"], dtype=float)
            at_rest = np.asarray(law.trial_energy_density(ep.copy(), st, dt))
            unloaded = np.asarray(law.admissible(np.zeros_like(ep), st), dtype=bool)
            if np.any(np.abs(at_rest) > rtol * sy * h) or np.any(unloaded & (np.asarray(psi) < 0.0)):
                raise AssertionError(f"{_where('trial_energy', ip, k)}: the trial energy is not 0 at eps_p "
                                     "or is negative where zero stress is admissible")
            up = np.asarray(law.trial_energy_density(step.strain + h, st, dt))
            down = np.asarray(law.trial_energy_density(step.strain - h, st, dt))
            stress = np.asarray(law.stress(step.strain, st, dt)[0])
            on = step.strain - ep > 2.0 * h
            allowed = rtol * np.maximum(sy, np.abs(stress)) + 1e-14 * np.maximum(np.abs(up), np.abs(down)) / h
            bad = on & ~(np.abs((up - down) / (2.0 * h) - stress) <= allowed)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                slope = float((up[i] - down[i]) / (2.0 * h[i]))
                raise AssertionError(f"{_where('trial_energy', ip, k, bad)}: d psi / d eps {slope!r} Pa "
                                     f"against the stress {float(stress[i])!r} Pa")
            count += 1
    return count


def check_spike_law(law: SpikeLaw | LawFactory, *, paths: Paths | None = None, n_spikes: int = 4,
                    dt: float = 1e-3, hold_dt: float | None = None, seed: int = 0,
                    admissible: AdmissibleFn | None = None, unload_fraction: float = 0.5,
                    skip: Collection[str] = ()) -> None:
    """Run every check of this module on ``law`` (an instance or a factory of one).

    ``paths`` default to :func:`standard_paths` (``n_spikes`` spikes, or as many as the
    law's per-spike parameter arrays); ``dt`` (s) is the step of every call, ``hold_dt``
    (s, default ``1e12 dt``) the step used to converge a state; ``admissible`` overrides
    ``law.admissible``; ``skip`` names checks of :data:`CHECKS` not to run. The law must
    validate. The elastic unloading check must find plastic flow on the paths.
    """
    unknown = set(skip) - set(CHECKS)
    if unknown:
        raise ValueError(f"skip: unknown checks {sorted(unknown)}; known: {list(CHECKS)}")
    law = _as_law(law)
    law.validate()
    ps = _paths(law, paths, n_spikes, seed)
    runs: dict[str, Callable[[], Any]] = {
        "initial_state": lambda: check_initial_state(law, n_spikes),
        "shapes_and_dtypes": lambda: check_shapes_and_dtypes(law, ps, dt),
        "finite": lambda: check_finite(law, ps, dt),
        "pure": lambda: check_pure(law, ps, dt),
        "vectorised": lambda: check_vectorised(law, ps, dt),
        "zero_increment": lambda: check_zero_increment(law, ps, dt, hold_dt),
        "admissible": lambda: check_admissible(law, ps, dt, hold_dt, admissible),
        "elastic_unloading": lambda: check_elastic_unloading(law, ps, dt, hold_dt, unload_fraction),
        "dissipation": lambda: check_dissipation(law, ps, dt),
        "relax": lambda: check_relax(law, ps, dt, hold_dt, admissible),
        "trial_energy": lambda: check_trial_energy(law, ps, dt),
    }
    for name in CHECKS:
        if name in skip:
            continue
        result = runs[name]()
        if name == "elastic_unloading" and result == 0:
            raise AssertionError("elastic_unloading: no plastic flow on the paths; give paths "
                                 "beyond the yield strain")


