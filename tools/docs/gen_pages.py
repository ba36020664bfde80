"""Pages of the documentation site that are made from files outside ``docs/`` (mkdocs-gen-files).

Run by ``mkdocs build``/``mkdocs serve`` (mkdocs.yml, plugin ``gen-files``), never by hand:

- ``index.md`` from README.md and ``changelog.md`` from CHANGELOG.md;
- the gallery: one page per example in ``examples/`` (a config ``NAME.toml``, or a folder with a
  README.md) with its config and its figures ``docs/figures/NAME_*.png``, and ``gallery/index.md``;
- the API reference: one mkdocstrings page per public module of ``hedgehog`` and
  ``hedgehog_plugins`` under ``api/``, and ``api/SUMMARY.md``, its navigation (mkdocs-literate-nav).

Links in every page (these and the pages in ``docs/``) are resolved against the repository: a link
to README.md, CHANGELOG.md or an example's README.md goes to the page made from it, a link into
``docs/`` is made relative to the page's place in the site; any other link is left alone, so that
``mkdocs build --strict`` reports it.
"""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path, PurePosixPath

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
EXAMPLES = ROOT / "examples"
PACKAGES = {"hedgehog": ROOT / "hedgehog", "hedgehog_plugins": ROOT / "plugins" / "hedgehog_plugins"}

#: Repository files outside docs/ that are pages of the site: repository path -> site page.
PAGES: dict[str, str] = {"README.md": "index.md", "CHANGELOG.md": "changelog.md"}

_LINK = re.compile(r"(\]\()([^)\s]+)(\))")
_FENCE = re.compile(r"^(```|~~~)")


def _examples() -> list[tuple[str, Path]]:
    """(name, source) of every example: ``examples/NAME.toml`` or ``examples/NAME/README.md``."""
    found = [(p.stem, p) for p in EXAMPLES.glob("*.toml")]
    found += [(p.parent.name, p) for p in EXAMPLES.glob("*/README.md")]
    return sorted(found)


def _site_link(target: str, source: Path, page: str) -> str:
    """The link ``target`` written in repository file ``source``, seen from site page ``page``."""
    if re.match(r"^[a-z]+:|^#|^/", target):
        return target
    path, _, anchor = target.partition("#")
    repo_path = (source.parent / path).resolve()
    try:
        rel = repo_path.relative_to(ROOT).as_posix()
    except ValueError:
        return target
    if rel in PAGES:
        dest = PAGES[rel]
    elif repo_path.is_relative_to(DOCS):
        dest = repo_path.relative_to(DOCS).as_posix()
    else:
        return target
    up = PurePosixPath(page).parent
    hops = [".."] * len(up.parts)
    out = "/".join([*hops, dest]) if hops else dest
    return out + (f"#{anchor}" if anchor else "")


def relink(text: str, source: Path, page: str) -> str:
    """Rewrite the Markdown links of ``text`` (outside code fences) for its place in the site."""
    out, fenced = [], False
    for line in text.splitlines(keepends=True):
        if _FENCE.match(line.lstrip()):
            fenced = not fenced
        if not fenced:
            line = _LINK.sub(lambda m: m[1] + _site_link(m[2], source, page) + m[3], line)
        out.append(line)
    return "".join(out)


def _write(page: str, text: str, edit: Path | None = None) -> None:
    with mkdocs_gen_files.open(page, "w") as f:
        f.write(text)
    if edit is not None:
        mkdocs_gen_files.set_edit_path(page, edit.relative_to(ROOT).as_posix())


#: Captions of the figures ``hedgehog run`` draws (hedgehog.plotting), in gallery order.
CAPTIONS = {
    "snapshots": "Snapshots, coloured by each spike's plastic strain",
    "forces": "Wall forces over time",
    "compaction": "Axial stress against relative density",
    "area": "Total particle area over its initial value",
}


def _figures(name: str) -> list[Path]:
    """``docs/figures/NAME_*.png``, the figure kinds of CAPTIONS first, in its order."""
    order = list(CAPTIONS)
    kind = lambda f: f.stem.removeprefix(f"{name}_")  # noqa: E731
    return sorted(DOCS.glob(f"figures/{name}_*.png"),
                  key=lambda f: (order.index(kind(f)) if kind(f) in order else len(order), f.name))


def _caption(fig: Path, name: str) -> str:
    kind = fig.stem.removeprefix(f"{name}_")
    return CAPTIONS.get(kind, kind.replace("_", " "))


def gallery() -> None:
    cards = ["# Gallery\n\n",
             "The examples that ship in `examples/`, each with its config and the figures `hedgehog run` "
             "draws for it (with `output.formats` including `\"figures\"`); the results are discussed "
             "in [Examples](../examples.md).\n\n", '<div class="grid cards" markdown>\n\n']
    for name, source in _examples():
        page = f"gallery/{name}.md"
        figs = _figures(name)
        if source.suffix == ".toml":
            config: Path | None = source
            description = tomllib.loads(source.read_text()).get("description", name)
            run = f"hedgehog run examples/{name}.toml        # writes ./{name}_out/\n"
            body = [f"# `{name}.toml`\n\n{description[:1].upper() + description[1:]}.\n\n",
                    "```bash\n", run, "```\n\n"]
        else:
            readme = relink(source.read_text(), source, page)
            titles = [ln[2:] for ln in readme.splitlines() if ln.startswith("# ")]
            description = titles[0] if titles else name
            body = [readme.rstrip() + "\n\n"]
            configs = [p for p in sorted(source.parent.glob("*.toml")) if p.name != "pyproject.toml"]
            config = configs[0] if configs else None
        if figs:
            body.append("## Figures\n\n")
            body += [f"![{_caption(f, name)}](../figures/{f.name})\n\n*{_caption(f, name)}*\n\n"
                     for f in figs]
        if config is not None:
            rel = config.relative_to(ROOT).as_posix()
            body += [f"## `{rel}`\n\n", "```toml\n", config.read_text().rstrip() + "\n", "```\n"]
        _write(page, "".join(body), source)
        cards.append(f"-   [**{name}**]({name}.md)\n\n")
        if figs:
            cards.append(f"    ![{name}](../figures/{figs[0].name})\n\n")
        cards.append(f"    {description}\n\n")
    cards.append("</div>\n")
    _write("gallery/index.md", "".join(cards))
    with mkdocs_gen_files.open("gallery/SUMMARY.md", "w") as f:
        f.write("* [Overview](index.md)\n")
        f.writelines(f"* [{name}]({name}.md)\n" for name, _ in _examples())


def _package_page(ident: str, init: Path) -> str:
    """A package's page: its docstring and own members, and a table of the names it re-exports
    (linked to their pages, where they are documented once)."""
    tree = ast.parse(init.read_text())
    exported: list[str] | None = None
    own: list[str] = []
    imported: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                imported[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.ClassDef | ast.FunctionDef):
            own.append(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [t.id for t in targets if isinstance(t, ast.Name)]
            if "__all__" in names and isinstance(node.value, ast.List | ast.Tuple):
                exported = [e.value for e in node.value.elts if isinstance(e, ast.Constant)]
            own += names
    public = [n for n in dict.fromkeys(own) if not n.startswith("_")]
    reexports = {n: t for n, t in imported.items()
                 if (n in exported if exported is not None else not n.startswith("_"))
                 and t.split(".")[0] in PACKAGES and n not in public}
    members = "[" + ", ".join(public) + "]" if public else "false"
    text = f"# `{ident}`\n\n::: {ident}\n    options:\n      members: {members}\n"
    if reexports:
        text += "\n## Re-exported names\n\n| name | defined in |\n| --- | --- |\n"
        text += "".join(f"| [`{n}`][{t}] | `{t.rsplit('.', 1)[0]}` |\n" for n, t in reexports.items())
    return text


def api_reference() -> None:
    nav = mkdocs_gen_files.Nav()
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = (package, *path.relative_to(folder).with_suffix("").parts)
            package_page = parts[-1] == "__init__"
            if package_page:
                parts = parts[:-1]
            if any(p.startswith("_") for p in parts):
                continue
            ident = ".".join(parts)
            page = (PurePosixPath(*parts) / "index.md" if package_page
                    else PurePosixPath(*parts).with_suffix(".md")).as_posix()
            nav[parts] = page
            text = (_package_page(ident, path) if path.name == "__init__.py"
                    else f"# `{ident}`\n\n::: {ident}\n")
            _write(f"api/{page}", text, path)
    with mkdocs_gen_files.open("api/SUMMARY.md", "w") as f:
        f.writelines(nav.build_literate_nav())


def pages_from_the_repository() -> None:
    for rel, page in PAGES.items():
        _write(page, relink((ROOT / rel).read_text(), ROOT / rel, page), ROOT / rel)
    for path in sorted(DOCS.rglob("*.md")):
        page = path.relative_to(DOCS).as_posix()
        text = path.read_text()
        new = relink(text, path, page)
        if new != text:
            _write(page, new, path)


for _name, _source in _examples():
    if _source.name == "README.md":
        PAGES[_source.relative_to(ROOT).as_posix()] = f"gallery/{_name}.md"
pages_from_the_repository()
gallery()
api_reference()
