"""First-party constraints: area preservation (``area_plastic``, ``area_pressure``; ``docs/isochoric.md``)."""

from hedgehog_plugins.constraints.area import PlasticAreaConstraint, PressureAreaConstraint

__all__ = ["PlasticAreaConstraint", "PressureAreaConstraint"]
