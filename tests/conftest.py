"""Shared fixtures of the test suite."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from hedgehog import registry


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A temporary site directory on sys.path; module and registry caches are cleaned afterwards."""
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.clear_cache()
    before = set(sys.modules)
    yield tmp_path
    for mod in set(sys.modules) - before:
        if mod.startswith("fake_"):
            del sys.modules[mod]
    registry.clear_cache()
