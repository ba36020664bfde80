"""Dotted config keys (``material.yield_stress``, ``material.mixture[0].E``) set in a TOML document.

A sweep or a calibration changes a base config only through these keys, so any key of
docs/config.md (and any table a later version adds, e.g. ``friction.mu``) can be swept or
fitted without code changes: the changed document is validated by
:func:`hedgehog.config.parse_config`, which names the key of a bad value.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

from hedgehog.errors import ConfigError

_NAME = r"[^.\[\]\s]+"
_KEY = re.compile(rf"{_NAME}(?:\.{_NAME}|\[\d+\])*")
_TOKEN = re.compile(rf"({_NAME})|\[(\d+)\]")


def parse_key(key: str) -> tuple[str | int, ...]:
    """``"material.mixture[0].E"`` -> ``("material", "mixture", 0, "E")``; ConfigError if malformed."""
    if not isinstance(key, str) or not _KEY.fullmatch(key):
        raise ConfigError(str(key), "is not a dotted config key (write e.g. 'material.yield_stress' or "
                                    "'material.mixture[0].E')")
    return tuple(m.group(1) if m.group(1) is not None else int(m.group(2)) for m in _TOKEN.finditer(key))


def set_key(document: Mapping[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``document`` with ``key`` set to ``value`` (missing tables are created)."""
    out = copy.deepcopy(dict(document))
    parts = parse_key(key)
    node: Any = out
    for k, part in enumerate(parts[:-1]):
        nxt = parts[k + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise ConfigError(key, f"index [{part}] is out of range in the base config")
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise ConfigError(key, f"{part!r} is inside a value that is not a table in the base config")
        if part not in node:
            if isinstance(nxt, int):
                raise ConfigError(key, f"the base config has no array {part!r} to index")
            node[part] = {}
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(key, f"index [{last}] is out of range in the base config")
        node[last] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(key, "the base config holds no table there")
    return out


def get_key(document: Mapping[str, Any], key: str, default: Any = None) -> Any:
    """The value at ``key`` in ``document`` (``default`` when absent)."""
    node: Any = document
    for part in parse_key(key):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return default
    return node


def apply(document: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """``document`` with every ``key: value`` of ``values`` set, in order."""
    out = copy.deepcopy(dict(document))
    for key, value in values.items():
        out = set_key(out, key, value)
    return out
