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


#: The die compaction of :func:`compaction_run`: 20 particles of 12 spikes, packing 0.4 in a die 8 m wide,
#: compacted to a relative density of 0.72 (the die's affine background flow), held, unloaded.
COMPACTION = {"count": 20, "spikes": 12, "packing_fraction": 0.4, "until_density": 0.72, "hold_steps": 20,
              "integrator": 'kappa = 0.5\nlambda = 2.0\nbackground = "die"',
              "output": 'frame_period = 150\nhistory_period = 10\nformats = ["vtk", "history"]'}


@pytest.fixture(scope="session")
def compaction_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of a finished `hedgehog run` of :data:`COMPACTION` (frames every 150 steps; about 4 s).

    Its frames have contacts between particles and with all four walls (tests/test_vtk_output.py).
    """
    from hedgehog.config import parse_config
    from hedgehog.runner import run
    from tests.configs import die_config

    data = tomllib.loads(die_config(description="compaction fixture", **COMPACTION))
    data["die"]["width"] = 8.0
    out = tmp_path_factory.mktemp("compaction")
    run(parse_config(data), out, progress=False)
    return out
