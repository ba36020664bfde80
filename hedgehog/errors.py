"""The project's own exception types: every user-facing failure is one of these.

Each carries a message that names the offending file, key or argument and what is
allowed; :attr:`HedgehogError.suggestion` (may be empty) says what to do about it. The
command line prints the message as one line ``hedgehog: error: ...`` and the suggestion as
at most one more, ``hedgehog: suggestion: ...``, and exits with status 1
(docs/reliability.md).
"""

from __future__ import annotations


class HedgehogError(Exception):
    """Base class of every error hedgehog raises on purpose."""

    #: What to do about it, in one sentence ("" when the message says it all).
    suggestion: str = ""


class ValidationError(HedgehogError, ValueError):
    """Bad input, caught before any work starts.

    The message names the offending field (and, where it applies, the particle
    and spike) and the allowed range.
    """

    def __init__(self, field: str, message: str, suggestion: str = "") -> None:
        self.field = field
        self.suggestion = suggestion
        super().__init__(f"{field}: {message}")


class ConfigError(ValidationError):
    """A configuration file is malformed: unknown key, wrong type or value out of range."""


class ResourceError(ValidationError):
    """The run would not fit the machine: its memory estimate exceeds the memory available."""


class PluginError(HedgehogError):
    """A named implementation cannot be resolved or does not implement its interface."""


class SimulationError(HedgehogError, RuntimeError):
    """A run went wrong at run time (non-finite state, particle left the die, ...)."""


class OutputError(HedgehogError):
    """A file of a run folder cannot be written: the folder is unusable, the disk is full, ...

    ``path`` is the file or folder; the message names it, the operating system's reason and,
    when the run had started, what was saved.
    """

    def __init__(self, path: str, message: str, suggestion: str = "") -> None:
        self.path = path
        self.suggestion = suggestion
        super().__init__(f"{path}: {message}")


class RunFolderError(HedgehogError):
    """A run folder cannot be used as asked: in use by another run, holding an earlier run's
    outputs, or damaged in a way that resume must not continue silently."""

    def __init__(self, path: str, message: str, suggestion: str = "") -> None:
        self.path = path
        self.suggestion = suggestion
        super().__init__(f"{path}: {message}")


class CheckpointError(HedgehogError):
    """A checkpoint file cannot be used: truncated, corrupted, of another format or another run."""

    def __init__(self, path: str, message: str, suggestion: str = "") -> None:
        self.path = path
        self.suggestion = suggestion
        super().__init__(f"{path}: {message}")
