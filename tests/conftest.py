"""Shared fixtures of the test suite, and the hypothesis profiles.

hypothesis runs derandomized (the profile ``ci``, loaded by default): every run of the suite
draws the same examples, so a test cannot fail at random. ``HYPOTHESIS_PROFILE=random``
draws new examples each run (to look for new failures by hand; never in CI).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from hedgehog import registry

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("random", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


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
