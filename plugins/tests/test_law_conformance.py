"""The SpikeLaw conformance kit on every first-party law, and on broken laws it must reject."""

from __future__ import annotations

from collections.abc import Callable

import attrs
import numpy as np
import pytest
from hedgehog_plugins.laws import LinearHardening, Viscoplastic
from hypothesis import given, settings

import hedgehog as hh
from hedgehog.laws import SpikeLaw, State
from hedgehog.testing import laws as kit


def prandtl_bound(law: hh.Prandtl) -> kit.AdmissibleFn:
    """Prandtl's elastic domain ``|s| <= sigma_y`` (Prandtl itself keeps the default hook)."""
    return lambda s, state: np.abs(s) <= law.yield_stress * (1 + 1e-9)


GOOD: dict[str, Callable[[], SpikeLaw]] = {
    "prandtl": lambda: hh.Prandtl(E=100.0, yield_stress=1.0),
    "prandtl_arrays": lambda: hh.Prandtl(E=np.array([100.0, 10.0, 1e4]),
                                         yield_stress=np.array([1.0, 3.0, 0.2])),
    "hardening_none": lambda: LinearHardening(E=200.0, yield_stress=1.0),
    "isotropic": lambda: LinearHardening(E=200.0, yield_stress=1.0, isotropic_modulus=50.0),
    "kinematic": lambda: LinearHardening(E=200.0, yield_stress=1.0, kinematic_modulus=50.0),
    "kinematic_stiff": lambda: LinearHardening(E=200.0, yield_stress=1.0, kinematic_modulus=2000.0),
    "combined": lambda: LinearHardening(E=3e9, yield_stress=2e7, isotropic_modulus=1e8,
                                        kinematic_modulus=3e8),
    "hardening_arrays": lambda: LinearHardening(
        E=np.array([100.0, 200.0, 50.0, 80.0]), yield_stress=np.array([1.0, 2.0, 3.0, 0.5]),
        isotropic_modulus=np.array([0.0, 10.0, 5.0, 0.0]), kinematic_modulus=np.array([20.0, 0.0, 5.0, 0.0])),
    "viscoplastic_zero": lambda: Viscoplastic(E=100.0, yield_stress=1.0, viscosity=0.0),
    "viscoplastic": lambda: Viscoplastic(E=100.0, yield_stress=1.0, viscosity=0.05),
    "viscoplastic_slow": lambda: Viscoplastic(E=100.0, yield_stress=1.0, viscosity=50.0),
    "viscoplastic_arrays": lambda: Viscoplastic(E=np.array([100.0, 30.0, 1e3]),
                                                yield_stress=np.array([1.0, 2.0, 0.1]),
                                                viscosity=np.array([0.0, 1.0, 10.0])),
}


@pytest.mark.parametrize("name", list(GOOD))
def test_first_party_laws_pass_the_kit(name: str) -> None:
    law = GOOD[name]()
    admissible = prandtl_bound(law) if isinstance(law, hh.Prandtl) else None
    kit.check_spike_law(GOOD[name], admissible=admissible)


@pytest.mark.parametrize("dt", [1e-6, 1.0])
def test_viscoplastic_passes_the_kit_at_other_steps(dt: float) -> None:
    kit.check_spike_law(Viscoplastic(E=100.0, yield_stress=1.0, viscosity=0.3), dt=dt)


LAWS_FOR_PROPERTIES = [GOOD["combined"](), GOOD["kinematic_stiff"](), GOOD["viscoplastic"](),
                       hh.Prandtl(E=100.0, yield_stress=1.0)]


@settings(max_examples=25, deadline=None)
@given(path=kit.strain_paths(n_spikes=3, amplitude=0.08))
def test_checks_on_random_paths(path: np.ndarray) -> None:
    for law in LAWS_FOR_PROPERTIES:
        ey = float(np.max(kit.yield_strain(law, 3)))
        scaled = path * ey / 0.01           # the strategy's amplitude is 8 yield strains of E/sigma_y = 100
        kit.check_pure(law, scaled)
        kit.check_vectorised(law, scaled)
        kit.check_zero_increment(law, scaled)
        kit.check_admissible(law, scaled)
        kit.check_elastic_unloading(law, scaled)
        kit.check_dissipation(law, scaled)
        kit.check_relax(law, scaled)
        kit.check_trial_energy(law, scaled)


@settings(max_examples=15, deadline=None)
@given(path=kit.strain_paths(n_spikes=2, n_steps=10, amplitude=0.05, compressive=True))
def test_strain_paths_respect_their_bounds(path: np.ndarray) -> None:
    assert path.dtype == np.float64 and path.shape[1] == 2 and 1 <= path.shape[0] <= 10
    assert np.all((path >= 0.0) & (path <= 0.05))
    kit.check_shapes_and_dtypes(GOOD["viscoplastic"](), path)


def test_skip_names_are_checked() -> None:
    with pytest.raises(ValueError, match="unknown checks"):
        kit.check_spike_law(GOOD["prandtl"](), skip=("purity",))


# -- broken laws: every check must be able to fail ------------------------------------------
@attrs.frozen
class Mutating(hh.Prandtl):
    """Updates the plastic strain in place."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        state["plastic_strain"][...] = new["plastic_strain"]
        return s, state


@attrs.frozen
class MutatingStrain(hh.Prandtl):
    """Clips its strain argument in place."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        np.clip(strain, 0.0, None, out=strain)
        return super().stress(strain, state, dt)


@attrs.frozen
class Backwards(hh.Prandtl):
    """Plastic flow against the stress: negative dissipation."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        flow = new["plastic_strain"] - state["plastic_strain"]
        return s, {**new, "plastic_strain": state["plastic_strain"] - flow}


@attrs.frozen
class Coupled(hh.Prandtl):
    """The stress of one spike depends on the others' strains (not element-wise)."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        return s + 0.01 * self.E * np.mean(strain), new


@attrs.frozen
class Creeping(hh.Prandtl):
    """The plastic strain creeps every call, also at an unchanged strain."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        return s, {**new, "plastic_strain": new["plastic_strain"] + 1e-6}


@attrs.frozen
class SoftUnloading(hh.Prandtl):
    """Unloads with half the Young's modulus (a damaged spring)."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        elastic = np.abs(s) < self.yield_stress
        return np.where(elastic & (state["plastic_strain"] != 0), 0.5 * s, s), new


@attrs.frozen
class Uncapped(hh.Prandtl):
    """Flows plastically but returns the trial stress (outside the yield surface)."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        _, new = super().stress(strain, state, dt)
        return self.E * (strain - state["plastic_strain"]), new


@attrs.frozen
class Overflowing(hh.Prandtl):
    """Returns NaN beyond 100 yield strains."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        return np.where(np.abs(strain) > 100 * self.yield_stress / self.E, np.nan, s), new


@attrs.frozen
class Single(hh.Prandtl):
    """Returns float32 stresses."""

    def stress(self, strain: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, State]:
        s, new = super().stress(strain, state, dt)
        return s.astype(np.float32), new


@attrs.frozen
class NoPlasticStrain(hh.Prandtl):
    """Names its state array differently."""

    def initial_state(self, n: int) -> State:
        return {"eps_p": np.zeros(n)}


@attrs.frozen
class Healing(hh.Prandtl):
    """Free spikes forget their plastic strain (shape memory), though zero stress is admissible."""

    def relax(self, state: State, dt: float) -> State:
        return {**state, "plastic_strain": 0.5 * state["plastic_strain"]}


@attrs.frozen
class WrongEnergy(hh.Prandtl):
    """Its trial energy is 1 % too stiff: d psi / d eps is not the stress."""

    def trial_energy_density(self, strain: np.ndarray, state: State, dt: float) -> np.ndarray:
        return 1.01 * super().trial_energy_density(strain, state, dt)


@attrs.frozen
class OffsetEnergy(hh.Prandtl):
    """Its trial energy has the right slope but is not 0 at the plastic strain."""

    def trial_energy_density(self, strain: np.ndarray, state: State, dt: float) -> np.ndarray:
        return super().trial_energy_density(strain, state, dt) + 1e-3


BROKEN = [
    (Mutating, "pure", "mutated its state"),
    (MutatingStrain, "pure", "mutated its strain"),
    (Backwards, "dissipation", "< 0"),
    (Coupled, "vectorised", "alone"),
    (Creeping, "zero_increment", "at unchanged strain"),
    (SoftUnloading, "elastic_unloading", "slope E"),
    (Uncapped, "admissible", "outside the admissible set"),
    (Overflowing, "finite", "non-finite"),
    (Single, "shapes_and_dtypes", "float64"),
    (NoPlasticStrain, "initial_state", "plastic_strain"),
    (Healing, "relax", "zero stress was admissible"),
    (WrongEnergy, "trial_energy", "d psi / d eps"),
    (OffsetEnergy, "trial_energy", "not 0 at eps_p"),
]


@pytest.mark.parametrize(("cls", "check", "message"), BROKEN, ids=[b[0].__name__ for b in BROKEN])
def test_the_kit_rejects_a_broken_law(cls: type[hh.Prandtl], check: str, message: str) -> None:
    law = cls(E=100.0, yield_stress=1.0)
    fn = getattr(kit, f"check_{check}")
    kwargs = {"admissible": prandtl_bound(law)} if check in ("admissible", "relax") else {}
    args = (law, 4) if check == "initial_state" else (law, kit.standard_paths(law, 4))
    with pytest.raises(AssertionError, match=message):
        fn(*args, **kwargs)
    with pytest.raises(AssertionError):
        kit.check_spike_law(law, admissible=prandtl_bound(law))


def test_the_sound_prandtl_passes_where_the_broken_ones_fail() -> None:
    law = hh.Prandtl(E=100.0, yield_stress=1.0)
    paths = kit.standard_paths(law, 4)
    assert kit.check_elastic_unloading(law, paths) > 0
    assert kit.check_trial_energy(law, paths) > 0
    assert kit.check_admissible(law, paths, admissible=prandtl_bound(law)) == sum(len(p) for p in paths)
