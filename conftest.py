"""Settings of the whole test run, and fixtures for the Python blocks of the docs (docs/packaging.md).

Every simulation of the test run uses one thread (``HEDGEHOG_THREADS``) unless a test asks
for more (tests/test_threads.py). A docs block asks for a fixture in its fence's info string,
e.g. ```` ```{.python fixture:powerlaw_installed} ````.
"""

from __future__ import annotations

import os
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from hedgehog import registry
from tests.fakedist import make_dist

os.environ["HEDGEHOG_THREADS"] = "1"

POWERLAW = Path(__file__).resolve().parent / "examples" / "plugin_powerlaw"


@pytest.fixture
def powerlaw_installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The example plugin as if `pip install ./examples/plugin_powerlaw` had run: its source and a
    distribution with the entry points of its pyproject.toml on sys.path, for this block only."""
    project = tomllib.loads((POWERLAW / "pyproject.toml").read_text())["project"]
    make_dist(tmp_path, project["name"], project["version"], project["entry-points"])
    monkeypatch.syspath_prepend(str(POWERLAW / "src"))
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.clear_cache()
    yield
    registry.clear_cache()
    for mod in [m for m in sys.modules if m == "hedgehog_powerlaw" or m.startswith("hedgehog_powerlaw.")]:
        del sys.modules[mod]
