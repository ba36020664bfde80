"""The ``[output]`` table: which writers a run attaches, by registered name, and their parameters.

``output.formats`` lists writer names (the ``hedgehog.writers`` entry-point group, so a
third-party writer is usable from a config, or a ``"package.module:Class"`` path); the
``checkpoint`` writer is attached to every run (docs/reliability.md) whether listed or not.
A writer's parameters come from its own table ``[output.<name>]``; the built-in writers'
parameters also have the shorthand keys of :data:`SHORTHANDS` (``frame_period`` is
``[output.vtk] period``). Every parameter is checked against the writer's class, and every
writer the listed ones read (:attr:`hedgehog.writers.Writer.requires`) must be listed too.
"""

from __future__ import annotations

from typing import Any

from hedgehog import registry
from hedgehog.config.reader import Table
from hedgehog.config.resolve import check_params, instantiate
from hedgehog.config.schema import OutputConfig
from hedgehog.errors import ConfigError, PluginError
from hedgehog.writers.vtk import COMPRESSIONS as VTK_COMPRESSIONS

#: ``output.formats`` when the key is absent.
DEFAULT_FORMATS = ("vtk", "history", "figures")
#: Writers every run attaches, listed or not.
ALWAYS = ("checkpoint",)
#: Shorthand key of ``[output]`` -> (writer, parameter) it sets.
SHORTHANDS: dict[str, tuple[str, str]] = {
    "frame_period": ("vtk", "period"), "vtk_compression": ("vtk", "compression"),
    "history_period": ("history", "period"), "checkpoint_period": ("checkpoint", "period"),
    "checkpoint_interval": ("checkpoint", "interval")}
#: The keys of ``[output]`` besides the writers' tables.
KEYS = ("dir", "formats", "progress_period", *SHORTHANDS)


def _writer_class(name: str, key: str) -> type:
    """The writer class registered as ``name``; ConfigError under ``key`` naming the installed ones."""
    if name in KEYS:
        raise ConfigError(key, f"writer name {name!r} is also the key output.{name}; register the "
                               "writer under another name")
    try:
        return registry.load_class("writer", name)
    except PluginError as exc:
        if ":" in name or name in registry.names("writer"):
            raise ConfigError(key, str(exc)) from None
        raise ConfigError(key, f"must be one of {registry.names('writer')} (the installed writers) or a "
                               f"'package.module:Class' path, got {name!r}") from None


def parse_output(t: Table) -> OutputConfig:
    """The ``[output]`` table: its own keys, then each writer's class and parameters."""
    directory = t.string("dir", None)
    shorthand = {"frame_period": t.number("frame_period", 100, ge=1, integer=True),
                 "history_period": t.number("history_period", 10, ge=1, integer=True),
                 "checkpoint_period": t.number("checkpoint_period", 1000, ge=0, integer=True),
                 "checkpoint_interval": t.number("checkpoint_interval", 600.0, ge=0),
                 "vtk_compression": t.string("vtk_compression", "none", choices=VTK_COMPRESSIONS)}
    progress = t.number("progress_period", 50, ge=1, integer=True)
    formats = t.raw("formats", list(DEFAULT_FORMATS))
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise ConfigError(t.key("formats"), f"must be a list of strings, writer names such as "
                                            f"{list(DEFAULT_FORMATS)}")
    classes = {name: _writer_class(name, f"{t.key('formats')}[{k}]") for k, name in enumerate(formats)}
    for name in ALWAYS:
        classes.setdefault(name, _writer_class(name, t.key("formats")))
    for name, cls in classes.items():
        for needed in cls.requires:  # type: ignore[attr-defined]
            if needed not in classes:
                raise ConfigError(t.key("formats"), f"{name!r} reads what {needed!r} writes: add {needed!r}")
    writers = {name: _writer_params(t, name, shorthand) for name in classes}
    t.done()

    def param(writer: str, key: str) -> Any:
        return writers.get(writer, {}).get(SHORTHANDS[key][1], shorthand[key])

    return OutputConfig(dir=directory, frame_period=param("vtk", "frame_period"),
                        history_period=param("history", "history_period"),
                        formats=tuple(dict.fromkeys(formats)), progress_period=progress,
                        checkpoint_period=param("checkpoint", "checkpoint_period"),
                        vtk_compression=param("vtk", "vtk_compression"), writers=writers)


def _writer_params(t: Table, name: str, shorthand: dict[str, Any]) -> dict[str, Any]:
    """The parameters of writer ``name``: its shorthand keys, then its table ``[output.<name>]``."""
    params = {p: shorthand[key] for key, (w, p) in SHORTHANDS.items() if w == name}
    own = Table(t.raw(name, {}), t.key(name))
    for key, value in own.data.items():
        given = [s for s, (w, p) in SHORTHANDS.items() if w == name and p == key and t.has(s)]
        if given:
            raise ConfigError(own.key(key), f"is given twice: also as {t.key(given[0])}; keep one")
        params[key] = value
    check_params("writer", name, params, own.prefix)
    instantiate("writer", name, params, own.prefix)
    return params
