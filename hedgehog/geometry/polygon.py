"""Per-step derived geometry of all particles at once (docs/model.md §1)."""

from __future__ import annotations

import attrs
import numpy as np


@attrs.frozen(eq=False)
class FrozenGeometry:
    """Geometry read by the broad and narrow phases of one step (frozen, docs/model.md §2).

    All arrays are views of one step's state; spikes are stored particle by particle.
    """

    center: np.ndarray        #: (N, 2) particle centres (m)
    rotation: np.ndarray      #: (N,) rotations (rad)
    first: np.ndarray         #: (N + 1,) offsets: spikes of p are first[p]:first[p+1]
    owner: np.ndarray         #: (S,) particle of each spike
    angle: np.ndarray         #: (S,) reference angles alpha_i (rad)
    sector_key: np.ndarray    #: (S,) owner * 4 pi + alpha_i: sorted, for angular sector look-ups
    direction: np.ndarray     #: (S, 2) unit directions u_i
    probe_length: np.ndarray  #: (S,) l_probe_i = max(L_i, l_free_i) (m)
    tip: np.ndarray           #: (S, 2) current tips T_i (m)
    next_spike: np.ndarray    #: (S,) index of the spike after i on its polygon (edge i joins i, next)
    radius: np.ndarray        #: (N,) enveloping radii R_p = max_i l_probe_i (m)
    cos_rotation: np.ndarray | None = None  #: (N,) cos(phi_p), for the compiled sector look-ups
    sin_rotation: np.ndarray | None = None  #: (N,) sin(phi_p)

    @property
    def count(self) -> np.ndarray:
        """Spikes per particle."""
        return np.diff(self.first)


def spike_directions(cos_rotation: np.ndarray, sin_rotation: np.ndarray, owner: np.ndarray,
                     cos_angle: np.ndarray, sin_angle: np.ndarray) -> np.ndarray:
    """(S, 2) unit directions ``u_i = R(phi_p) (cos alpha_i, sin alpha_i)``.

    The rotation of the reference direction costs two trigonometric evaluations per particle
    instead of two per spike; it equals ``(cos(phi + alpha), sin(phi + alpha))`` to rounding.
    """
    c = cos_rotation[owner]
    s = sin_rotation[owner]
    direction = np.empty((len(owner), 2))
    direction[:, 0] = c * cos_angle - s * sin_angle
    direction[:, 1] = s * cos_angle + c * sin_angle
    return direction


def frozen_geometry(center: np.ndarray, rotation: np.ndarray, first: np.ndarray, owner: np.ndarray,
                    angle: np.ndarray, sector_key: np.ndarray, next_spike: np.ndarray,
                    ref_length: np.ndarray, plastic_strain: np.ndarray,
                    length: np.ndarray, angle_trig: np.ndarray | tuple[np.ndarray, np.ndarray] | None = None
                    ) -> FrozenGeometry:
    """Directions, probe lengths, tips and enveloping radii from the state left by the last step.

    ``angle_trig`` is ``(cos(angle), sin(angle))`` if the caller keeps it (the angles never change).
    """
    ca, sa = angle_trig if angle_trig is not None else (np.cos(angle), np.sin(angle))
    cr, sr = np.cos(rotation), np.sin(rotation)
    direction = spike_directions(cr, sr, owner, ca, sa)
    probe = np.maximum(ref_length, ref_length * (1.0 - plastic_strain))
    tip = center[owner] + length[:, None] * direction
    if len(first) > 1:
        radius = np.maximum.reduceat(probe, first[:-1])
    else:
        radius = np.empty(0)
    return FrozenGeometry(center=center, rotation=rotation, first=first, owner=owner, angle=angle,
                          sector_key=sector_key, direction=direction, probe_length=probe, tip=tip,
                          next_spike=next_spike, radius=radius, cos_rotation=cr, sin_rotation=sr)
