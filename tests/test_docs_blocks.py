"""The rules of the docs' Python blocks, which `python -m pytest` runs (pytest-markdown-docs).

Every Markdown file with a Python block is collected; options go in the brace form that both
pytest-markdown-docs and the site's Markdown (pymdownx.superfences) read; a block marked
``notest`` says why in an HTML comment right above it (docs/packaging.md).
"""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^\s*(```+|~~~+)\s*(\S.*)?$")
REASON = re.compile(r"^<!-- notest: \S.*-->$")
PYTHON = ("python", "py", "python3")


def _markdown_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.stdout.split()]


def _python_fences(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line number, info string, lines above) of every opening fence of a Python block."""
    lines = path.read_text().splitlines()
    found, inside = [], False
    for i, line in enumerate(lines):
        m = FENCE.match(line)
        if not m:
            continue
        if inside:
            inside = False
            continue
        inside = True
        info = (m[2] or "").strip()
        lang = info.strip("{}").split()[0].lstrip(".") if info else ""
        if lang in PYTHON:
            found.append((i + 1, info, lines[:i]))
    return found


def _collected(path: Path, testpaths: list[str]) -> bool:
    rel = path.relative_to(ROOT)
    return any(rel == Path(t) or Path(t) in rel.parents for t in testpaths)


def test_every_markdown_file_with_python_blocks_is_tested() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "--markdown-docs" in config["addopts"].split()
    files = [p for p in _markdown_files() if _python_fences(p)]
    assert ROOT / "README.md" in files and len(files) >= 5
    missing = [str(p.relative_to(ROOT)) for p in files if not _collected(p, config["testpaths"])]
    assert not missing, f"Markdown files with Python blocks that the doc check does not run: {missing}"


def _problems(path: Path) -> list[str]:
    problems = []
    for line, info, above in _python_fences(path):
        where = f"{path.name}:{line}"
        if len(info.split()) > 1 and not (info.startswith("{") and info.endswith("}")):
            problems.append(f"{where}: write options as ```{{.python OPTION}}, which the site's Markdown "
                            f"reads (it drops {info!r})")
        if "notest" in info.strip("{}").split():
            previous = next((ln.strip() for ln in reversed(above) if ln.strip()), "")
            if not REASON.match(previous):
                problems.append(f"{where}: a notest block needs <!-- notest: REASON --> right above it")
    return problems


@pytest.mark.parametrize("path", [p for p in _markdown_files() if _python_fences(p)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_block_options_use_braces_and_notest_says_why(path: Path) -> None:
    assert _problems(path) == []


def test_the_rules_catch_a_bare_option_and_a_notest_without_reason(tmp_path: Path) -> None:
    doc = tmp_path / "bad.md"
    doc.write_text("```python notest\nx = 1\n```\n\n```{.python notest}\ny = 2\n```\n\n"
                   "<!-- notest: needs a GPU -->\n```{.python notest}\nz = 3\n```\n\n```bash\nls\n```\n")
    problems = _problems(doc)
    assert [p.split(":")[1] for p in problems] == ["1", "1", "5"]
    assert "write options as" in problems[0] and "notest: REASON" in problems[1]
