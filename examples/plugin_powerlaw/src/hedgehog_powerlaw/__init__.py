"""hedgehog-powerlaw: a power-law (Swift) hardening spike law, registered as ``powerlaw``."""

from hedgehog_powerlaw.law import PowerLawHardening

__version__ = "0.1.0"

__all__ = ["PowerLawHardening", "__version__"]
