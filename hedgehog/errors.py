"""The project's own exception types: every user-facing failure is one of these."""

from __future__ import annotations


class HedgehogError(Exception):
    """Base class of every error hedgehog raises on purpose."""


class ValidationError(HedgehogError, ValueError):
    """Bad input, caught before any work starts.

    The message names the offending field (and, where it applies, the particle
    and spike) and the allowed range.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class ConfigError(ValidationError):
    """A configuration file is malformed: unknown key, wrong type or value out of range."""


class PluginError(HedgehogError):
    """A named implementation cannot be resolved or does not implement its interface."""


class SimulationError(HedgehogError, RuntimeError):
    """A run went wrong at run time (non-finite state, particle left the die, ...)."""


class CheckpointError(HedgehogError):
    """A checkpoint file cannot be used: truncated, corrupted, of another format or another run."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")
