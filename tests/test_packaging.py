"""The distributions: names, version, dependencies of the core, and the kit's extra."""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
import sys

from packaging.requirements import Requirement

import hedgehog

CORE, PLUGINS = "hedgehog-dem", "hedgehog-dem-plugins"


def _requirements(dist: str) -> tuple[set[str], dict[str, set[str]]]:
    """(plain requirement names, {extra: names}) of an installed distribution."""
    plain: set[str] = set()
    extras: dict[str, set[str]] = {}
    for text in importlib.metadata.requires(dist) or []:
        req = Requirement(text)
        if req.marker is None or req.marker.evaluate({"extra": ""}):  # always, or on this platform
            plain.add(req.name)
            continue
        for extra in importlib.metadata.metadata(dist).get_all("Provides-Extra") or []:
            if req.marker.evaluate({"extra": extra}):
                extras.setdefault(extra, set()).add(req.name)
    return plain, extras


def test_the_version_comes_from_the_distribution_metadata() -> None:
    assert hedgehog.DISTRIBUTION == CORE
    assert hedgehog.__version__ == importlib.metadata.version(CORE)
    assert importlib.metadata.version(PLUGINS) == hedgehog.__version__


def test_the_core_depends_only_on_what_it_imports() -> None:
    plain, extras = _requirements(CORE)
    # tbb is not imported: it is numba's threading layer, where its wheels exist (x86-64)
    tbb = {"tbb"} if platform.machine() in ("x86_64", "AMD64") else set()
    # scipy and qdldl: the quasi-static integrator's sparse stiffness and its factorisations
    assert plain == {"numpy", "attrs", "matplotlib", "tqdm", "numba", "filelock", "scipy", "qdldl"} | tbb
    assert extras["testing"] == {"pytest", "hypothesis"}
    assert {"mkdocs", "mkdocs-material", "mkdocstrings"} <= extras["docs"]
    assert CORE in extras["dev"]  # dev pulls in testing and docs
    assert "vtk" in extras["dev"] and "vtk" not in extras["testing"]


def test_the_plugins_depend_on_the_core_under_its_own_name() -> None:
    plain, _ = _requirements(PLUGINS)
    assert CORE in plain and "hedgehog" not in plain


def test_the_kit_names_its_extra_when_hypothesis_is_missing() -> None:
    code = "import sys; sys.modules['hypothesis'] = None; import hedgehog.testing"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("ModuleNotFoundError: hedgehog.testing (the conformance kit) needs hypothesis")
    assert 'pip install "hedgehog-dem[testing]"' in last


def test_the_core_imports_without_the_kits_dependencies() -> None:
    code = ("import sys; sys.modules['hypothesis'] = None; sys.modules['pytest'] = None; "
            "import hedgehog, hedgehog.cli, hedgehog.runner, hedgehog.config, hedgehog_plugins.broadphase; "
            "print(hedgehog.__version__)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == hedgehog.__version__
