"""Griffe extension: Sphinx cross-reference roles in docstrings become links of the API reference.

The docstrings write ``:class:`~hedgehog.simulation.Simulation``` and ``:meth:`step``` (Sphinx's
roles); Markdown has no such syntax. A role whose target resolves, from the docstring's object,
to a public object of the loaded packages becomes an autorefs link ``[`Simulation`][path]``
(``~`` keeps only the last name, as in Sphinx); any other role becomes inline code, so the
reference never shows a raw role and never links to a page that does not exist.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([\w.]+)(?:\(\))?`")


def _target(obj: griffe.Object, name: str, loader: griffe.GriffeLoader) -> str | None:
    """The full path of ``name`` as seen from ``obj``, if it is a public object the loader knows."""
    head, _, rest = name.partition(".")
    candidates = [name]
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            candidates.append(".".join(filter(None, (scope.resolve(head), rest))))
        except griffe.NameResolutionError:
            pass
        if scope.is_class or scope.is_module:
            candidates.append(f"{scope.path}.{name}")
        scope = scope.parent
    for path in candidates:
        try:
            found = loader.modules_collection[path]
        except (KeyError, ValueError, griffe.AliasResolutionError):
            continue
        if any(part.startswith("_") for part in path.split(".")):
            continue
        try:
            return found.canonical_path if not found.is_alias else found.final_target.path
        except griffe.AliasResolutionError:
            continue
    return None


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring of a package once it is loaded."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        self._walk(pkg, loader, set())

    def _walk(self, obj: griffe.Object, loader: griffe.GriffeLoader, seen: set[str]) -> None:
        if obj.path in seen:
            return
        seen.add(obj.path)
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(lambda m: self._link(obj, m, loader), obj.docstring.value)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(member, loader, seen)

    @staticmethod
    def _link(obj: griffe.Object, m: re.Match[str], loader: griffe.GriffeLoader) -> str:
        short, name = m[1] == "~", m[2]
        text = name.rsplit(".", 1)[-1] if short else name
        path = _target(obj, name, loader)
        return f"[`{text}`][{path}]" if path else f"`{text}`"
