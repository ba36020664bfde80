"""Particle descriptions: what a user builds before the simulation packs them into arrays."""

from __future__ import annotations

import math
from typing import Any

import attrs
import numpy as np

from hedgehog._validate import integer_at_least, number, vector
from hedgehog.errors import ValidationError
from hedgehog.laws import SpikeLaw


def _vec(value: object, field: attrs.Attribute) -> np.ndarray:
    return vector(f"particle.{field.name}", value)


def _opt_vec(value: object, field: attrs.Attribute) -> np.ndarray | None:
    return None if value is None else _vec(value, field)


def _rotation(value: object) -> float:
    return number("particle.rotation", value)


def _law(instance: Any, attribute: attrs.Attribute, value: object) -> None:
    if value is not None and not isinstance(value, SpikeLaw):
        raise ValidationError("particle.law", f"must be a SpikeLaw instance (or None for the builder's), got "
                                              f"{type(value).__name__} {value!r}",
                              suggestion="give e.g. hedgehog.Prandtl(E=..., yield_stress=...), or name the "
                                         "law in builder.spike_law(\"prandtl\", ...)")


def _positive(field: str, value: object) -> float:
    x = number(field, value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValidationError(field, f"must be a finite number > 0, got {x!r}")
    return x


def _jitter(field: str, value: object) -> float:
    x = number(field, value)
    if not 0.0 <= x < 1.0:
        raise ValidationError(field, f"must be in [0, 1), got {x!r}")
    return x


def _seed(value: object) -> int | np.random.Generator | None:
    if value is None or isinstance(value, np.random.Generator):
        return value
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValidationError("seed", f"must be None, an integer >= 0 or a numpy Generator, got {value!r}")
    return int(value)


@attrs.frozen(eq=False)
class Particle:  # type: ignore[no-untyped-def]
    """One hedgehog: a star of ``n >= 3`` radial spikes about ``center`` (docs/model.md §1).

    Attributes:
        center: centre ``c_p`` (m), shape (2,).
        rotation: rotation ``phi_p`` (rad), counter-clockwise from the x-axis.
        angles: reference angles ``alpha_i`` (rad), strictly increasing in ``[0, 2 pi)``,
            every cyclic gap ``< pi`` (star-shaped).
        ref_lengths: reference lengths ``L_i`` (m), the paper's ``l^(0)``.
        cross_sections: cross-sections ``A_i`` (m per unit depth in 2D).
        law: the spike law of every spike of this particle (per-spike parameter arrays allowed).
        plastic_strain: optional initial plastic strain ``eps_p_i`` per spike (prepared state).
        lengths: optional initial current lengths ``l_i`` (m); default ``L_i (1 - eps_p_i)``.
        material: the particle's material (an index >= 0): friction between particles is set per
            pair of materials (docs/model.md §7).
    """

    center: np.ndarray = attrs.field(converter=attrs.Converter(_vec, takes_field=True))  # type: ignore[misc]
    angles: np.ndarray = attrs.field(converter=attrs.Converter(_vec, takes_field=True))  # type: ignore[misc]
    ref_lengths: np.ndarray = attrs.field(converter=attrs.Converter(_vec, takes_field=True))  # type: ignore[misc]
    cross_sections: np.ndarray = attrs.field(converter=attrs.Converter(_vec, takes_field=True))  # type: ignore[misc]
    law: SpikeLaw = attrs.field(validator=_law)
    rotation: float = attrs.field(default=0.0, converter=_rotation)
    plastic_strain: np.ndarray | None = attrs.field(default=None,
                                                    converter=attrs.Converter(_opt_vec, takes_field=True))  # type: ignore[misc]
    lengths: np.ndarray | None = attrs.field(default=None,
                                             converter=attrs.Converter(_opt_vec, takes_field=True))  # type: ignore[misc]
    material: int = attrs.field(default=0, converter=lambda v: integer_at_least("particle.material", v, 0))  # type: ignore[var-annotated]

    @property
    def n_spikes(self) -> int:
        return len(self.angles)

    @classmethod
    def regular(cls, n: int, radius: float, center: tuple[float, float], law: SpikeLaw, *,
                rotation: float = 0.0, cross_section: float | None = None) -> Particle:
        """A regular ``n``-gon of circumradius ``radius`` (m).

        The default cross-section ``A = 2 pi r / n`` (m) is the particle's perimeter share
        of one spike, the unit of docs/model.md §5.
        """
        n = integer_at_least("n", n, 3)
        radius = _positive("radius", radius)
        area = (2.0 * math.pi * radius / n if cross_section is None
                else _positive("cross_section", cross_section))
        return cls(center=center, angles=2.0 * np.pi * np.arange(n) / n,
                   ref_lengths=np.full(n, float(radius)), cross_sections=np.full(n, float(area)),
                   law=law, rotation=rotation)

    @classmethod
    def random_star(cls, n: int, radius: float, center: tuple[float, float], law: SpikeLaw, *,
                    seed: int | np.random.Generator | None = None, angle_jitter: float = 0.3,
                    length_jitter: float = 0.2, rotation: float | None = None,
                    cross_section: float | None = None) -> Particle:
        """A seeded random star-shaped particle (non-convex allowed).

        Angles are ``2 pi (i + delta_i) / n`` with ``delta_i`` uniform in
        ``[-angle_jitter/2, angle_jitter/2]`` (``angle_jitter`` in [0, 1)); lengths are
        ``radius (1 + u_i)`` with ``u_i`` uniform in ``[-length_jitter, length_jitter]``
        (``length_jitter`` in [0, 1)). Draws are repeated until every gap is ``< pi``.
        The rotation is uniform in ``[0, 2 pi)`` unless given.
        """
        angle_jitter = _jitter("angle_jitter", angle_jitter)
        length_jitter = _jitter("length_jitter", length_jitter)
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 3:
            raise ValidationError("n_spikes", f"must be an integer >= 3, got {n!r}")
        n = int(n)
        radius = _positive("radius", radius)
        if rotation is not None:
            rotation = number("rotation", rotation)
        if cross_section is not None:
            cross_section = _positive("cross_section", cross_section)
        rng = np.random.default_rng(_seed(seed))
        for _ in range(1000):
            delta = rng.uniform(-0.5 * angle_jitter, 0.5 * angle_jitter, n)
            angles = np.sort(np.mod(2.0 * np.pi * (np.arange(n) + delta) / n, 2.0 * np.pi))
            gaps = np.diff(np.append(angles, angles[0] + 2.0 * np.pi))
            if np.all(gaps < np.pi) and np.all(gaps > 0):
                break
        else:  # pragma: no cover - would need a pathological jitter
            raise ValidationError("angle_jitter", "could not draw a star-shaped particle")
        lengths = radius * (1.0 + rng.uniform(-length_jitter, length_jitter, n))
        rot = rng.uniform(0.0, 2.0 * np.pi) if rotation is None else rotation
        area = 2.0 * math.pi * radius / n if cross_section is None else cross_section
        return cls(center=center, angles=angles, ref_lengths=lengths,
                   cross_sections=np.full(n, float(area)), law=law, rotation=rot)
