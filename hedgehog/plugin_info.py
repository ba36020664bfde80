"""What is installed: every registered implementation with its parameters, and run provenance.

``hedgehog plugins`` prints :func:`format_plugin_table`; a run records
:func:`provenance` of each of its operations and writers, and the distributions of the
hedgehog packages (:func:`installed_packages`), so that the metadata says which plugin,
from which distribution and version, built it.
"""

from __future__ import annotations

import importlib.metadata
import re
import sys
from typing import Any

import attrs

from hedgehog import registry
from hedgehog.errors import PluginError


@attrs.frozen
class ParameterInfo:
    """One constructor parameter: name, default (``None`` with ``required``), unit and description."""

    name: str
    default: Any
    required: bool
    unit: str = ""
    doc: str = ""

    def default_text(self) -> str:
        return "required" if self.required else repr(self.default)


@attrs.frozen
class PluginInfo:
    """One registered implementation (one entry point of one distribution).

    ``status`` is ``"ok"``, ``"broken"`` (fails to import or does not implement its
    interface; ``error`` says why) or ``"duplicate"`` (another distribution claims
    the same name; ``error`` names it; the name does not resolve).
    """

    group: str
    kind: str
    name: str
    distribution: str
    version: str
    class_path: str
    parameters: tuple[ParameterInfo, ...] = ()
    status: str = "ok"
    error: str | None = None
    summary: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


_ATTR_LINE = re.compile(r"^\s{4,}(\w+):\s*(.*)$")


def _docstring_attributes(cls: type) -> dict[str, str]:
    """``name: text`` entries of a Google-style ``Attributes:`` section of the class docstring."""
    doc = cls.__doc__ or ""
    out: dict[str, str] = {}
    in_section = False
    current: str | None = None
    for line in doc.splitlines():
        stripped = line.strip()
        if stripped in ("Attributes:", "Parameters:", "Args:"):
            in_section, current = True, None
            continue
        if not in_section:
            continue
        if not stripped:
            current = None
            continue
        m = _ATTR_LINE.match(line)
        if m and (current is None or len(line) - len(line.lstrip()) <= 8):
            current = m.group(1)
            out[current] = m.group(2).strip()
        elif current is not None:
            out[current] = f"{out[current]} {stripped}"
    return out


def parameters_of(cls: type) -> tuple[ParameterInfo, ...]:
    """Parameters of ``cls`` from its attrs fields: defaults, ``unit``/``doc`` metadata or ``units``."""
    units = dict(getattr(cls, "units", {}) or {})
    docs = _docstring_attributes(cls)
    out = []
    if attrs.has(cls):
        for f in attrs.fields(cls):
            if not f.init:
                continue
            key = f.alias or f.name
            default: Any = f.default
            required = default is attrs.NOTHING
            if required:
                default = None
            elif isinstance(default, attrs.Factory):  # type: ignore[arg-type]
                default = default.factory() if not default.takes_self else "<computed>"
            unit = str(f.metadata.get("unit", units.get(key, units.get(f.name, ""))))
            doc = str(f.metadata.get("doc", docs.get(key, docs.get(f.name, ""))))
            out.append(ParameterInfo(key, default, required, unit, doc))
    else:
        import inspect

        for p in inspect.signature(cls).parameters.values():
            if p.kind not in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
                continue
            required = p.default is p.empty
            out.append(ParameterInfo(p.name, None if required else p.default, required,
                                     str(units.get(p.name, "")), docs.get(p.name, "")))
    return tuple(out)


def short_doc(text: str, width: int = 100) -> str:
    """First sentence of ``text`` without reST markup, cut to ``width`` characters (for tables)."""
    text = re.sub(r":\w+:`~?([^`]*)`", r"\1", text.replace("``", "")).strip()
    first = re.split(r"(?<=[a-z)]\.)\s+(?=[A-Z])", text, maxsplit=1)[0]
    return first if len(first) <= width else first[: width - 3].rstrip() + "..."


def _summary(cls: type) -> str:
    doc = (cls.__doc__ or "").strip()
    return doc.splitlines()[0].strip() if doc else ""


def list_plugins(kind: str | None = None) -> list[PluginInfo]:
    """Every registered implementation (of ``kind``, or of every group), by group then name.

    Never raises for a broken or duplicated plugin: it is listed with its status and error.
    """
    kinds = [registry.kind_of(kind)] if kind is not None else list(registry.GROUPS)
    out: list[PluginInfo] = []
    for k in kinds:
        regs = registry.registrations(k)
        dups = registry.duplicates(regs)
        for r in regs:
            base: dict[str, Any] = dict(group=r.group, kind=k, name=r.name, distribution=r.distribution,
                        version=r.version, class_path=r.value)
            if r.name in dups:
                others = [f"{o.distribution} {o.version} ({o.value})" for o in dups[r.name] if o != r]
                out.append(PluginInfo(**base, status="duplicate",
                                      error=f"name {r.name!r} is also registered by {'; '.join(others)}"))
                continue
            try:
                cls = registry.load_registration(r)
            except PluginError as exc:
                out.append(PluginInfo(**base, status="broken", error=str(exc)))
                continue
            out.append(PluginInfo(**base, parameters=parameters_of(cls), summary=_summary(cls)))
    return out


def format_plugin_table(kind: str | None = None) -> str:
    """The plain-text listing of ``hedgehog plugins``: by group, name, distribution, version, parameters."""
    infos = list_plugins(kind)
    lines: list[str] = []
    groups = [registry.GROUPS[registry.kind_of(kind)]] if kind is not None else list(registry.GROUPS.values())
    for group in groups:
        members = [i for i in infos if i.group == group]
        lines.append(f"{group} ({len(members)})")
        if not members:
            lines.append("  (none installed)")
        for info in members:
            flag = "" if info.ok else f"  [{info.status.upper()}]"
            lines.append(f"  {info.name}  {info.distribution} {info.version}  {info.class_path}{flag}")
            if info.summary:
                lines.append(f"      {short_doc(info.summary)}")
            if not info.ok:
                lines.append(f"      error: {info.error}")
                continue
            if not info.parameters:
                lines.append("      (no parameters)")
                continue
            w_name = max(len(p.name) for p in info.parameters)
            w_def = max(len(p.default_text()) for p in info.parameters)
            w_unit = max(len(p.unit or "-") for p in info.parameters)
            for p in info.parameters:
                row = (f"      {p.name:<{w_name}}  {p.default_text():<{w_def}}  {p.unit or '-':<{w_unit}}"
                       f"  {short_doc(p.doc)}")
                lines.append(row.rstrip())
        lines.append("")
    return "\n".join(lines).rstrip()


#: Import names of the hedgehog packages whose distributions a run records.
PACKAGES = ("hedgehog", "hedgehog_plugins")


def _distributions(top: str) -> list[str]:
    """The installed distributions that provide the top-level import name ``top``."""
    try:
        return list(dict.fromkeys(importlib.metadata.packages_distributions().get(top, [])))
    except Exception:
        return []


def _distribution_of_module(module: str) -> tuple[str | None, str | None]:
    for d in _distributions(module.split(".")[0]):
        try:
            return d, importlib.metadata.version(d)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None, None


def installed_packages(import_names: tuple[str, ...] = PACKAGES) -> dict[str, list[dict[str, str]]]:
    """For each import name, the distributions installing it with their versions (empty if none).

    Looked up with :func:`importlib.metadata.packages_distributions`, so a renamed
    distribution (``hedgehog-dem`` for ``hedgehog``) is found by what it installs.
    """
    out: dict[str, list[dict[str, str]]] = {}
    for top in import_names:
        found = []
        for d in _distributions(top):
            try:
                found.append({"distribution": d, "version": importlib.metadata.version(d)})
            except importlib.metadata.PackageNotFoundError:
                continue
        out[top] = found
    return out


def _targets(reg: registry.Registration, cls: type, path: str) -> bool:
    ep = reg.entry_point
    if f"{ep.module}:{ep.attr}" == path:
        return True
    module = sys.modules.get(ep.module)
    if module is None:
        return False
    target: Any = module
    for part in ep.attr.split("."):
        target = getattr(target, part, None)
    return target is cls


def provenance(obj: Any) -> dict[str, Any]:
    """Which plugin built ``obj`` (an instance or a class): kind, name, distribution, version, class.

    ``name`` is the entry-point name whose target is the object's class (``None`` for an
    unregistered class, e.g. one given as ``module:Class``; then the distribution is the
    one that installed its top-level package, if any).
    """
    cls = obj if isinstance(obj, type) else type(obj)
    path = f"{cls.__module__}:{cls.__qualname__}"
    kind = None
    for k in registry.GROUPS:
        if issubclass(cls, registry.interface(k)):
            kind = k
            break
    if kind is not None:
        for r in registry.registrations(kind):
            if _targets(r, cls, path):
                return {"kind": kind, "name": r.name, "distribution": r.distribution,
                        "version": r.version, "class": path}
    dist, version = _distribution_of_module(cls.__module__)
    return {"kind": kind, "name": None, "distribution": dist, "version": version, "class": path}


__all__ = ["PACKAGES", "ParameterInfo", "PluginInfo", "format_plugin_table", "installed_packages",
           "list_plugins", "parameters_of", "provenance", "short_doc"]
