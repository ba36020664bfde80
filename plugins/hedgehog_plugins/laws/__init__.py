"""First-party spike laws: linear hardening and Perzyna viscoplasticity (docs/laws.md)."""

from hedgehog_plugins.laws.hardening import LinearHardening
from hedgehog_plugins.laws.viscoplastic import Viscoplastic

__all__ = ["LinearHardening", "Viscoplastic"]
