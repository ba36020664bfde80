"""Proof that an outsider can ship a plugin: install examples/plugin_powerlaw into a fresh venv and use it.

The venv sees hedgehog and its dependencies through ``--system-site-packages`` (plus a
``.pth`` to the running venv's site-packages when the tests run in a venv); the
example is installed with ``--no-deps`` (and ``--no-build-isolation`` when the venv can
build a wheel without downloading: setuptools >= 70.1 or the ``wheel`` package present;
otherwise pip fetches only the build backend from its configured index). In the venv:
the law resolves by name to the ``hedgehog-powerlaw`` distribution, ``hedgehog plugins``
lists it, a small die compaction runs from the example's config by name and records the
plugin in run.json, and the example's own kit-based tests pass. The interpreter running
this test does not see the plugin at all.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hedgehog import registry

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plugin_powerlaw"


def _run(cmd: list[str], cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def _can_build_offline(python: str, cwd: Path) -> bool:
    probe = textwrap.dedent("""
        import importlib.util, setuptools
        v = tuple(int(x) for x in setuptools.__version__.split(".")[:2])
        print(int(v >= (70, 1) or importlib.util.find_spec("wheel") is not None))
    """)
    return _run([python, "-c", probe], cwd).stdout.strip() == "1"


def _see_parent_environment(python: str, cwd: Path) -> None:
    """Make the running venv's packages visible in the new one (``--system-site-packages`` reaches
    only the base interpreter's), through a ``.pth`` that calls ``site.addsitedir`` so that the
    parent's own ``.pth`` files (editable installs) are processed too."""
    purelib = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd)
    lines = "; ".join(f"site.addsitedir({p!r})" for p in site.getsitepackages())
    (Path(purelib.stdout.strip()) / "_hedgehog_parent_env.pth").write_text(f"import site; {lines}\n")


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    root = tmp_path_factory.mktemp("outsider")
    pkg = root / "hedgehog-powerlaw"
    shutil.copytree(EXAMPLE, pkg, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__",
                                                                 ".pytest_cache", "*_out"))
    _run([sys.executable, "-m", "venv", "--system-site-packages", str(root / "venv")], root)
    python = str(root / "venv" / "bin" / "python")
    if sys.prefix != sys.base_prefix:
        _see_parent_environment(python, root)
    flags = ["--no-deps", "--no-input", "-q"]
    if _can_build_offline(python, root):
        flags.append("--no-build-isolation")
    _run([python, "-m", "pip", "install", *flags, str(pkg)], root, timeout=300.0)
    return python, pkg


def test_the_plugin_is_not_visible_outside_the_venv() -> None:
    registry.clear_cache()
    assert "powerlaw" not in registry.names("spike_law")


def test_law_resolves_by_name_and_is_listed(venv: tuple[str, Path]) -> None:
    python, pkg = venv
    script = textwrap.dedent("""
        import json
        from hedgehog import SimulationBuilder, registry
        from hedgehog.plugin_info import format_plugin_table, provenance
        cls = registry.load_class("spike_law", "powerlaw")
        b = SimulationBuilder().spike_law("powerlaw", E=100.0, yield_stress=1.0, exponent=0.4)
        print(json.dumps({"module": cls.__module__, "file": __import__(cls.__module__).__file__,
                          "provenance": provenance(b._law), "table": format_plugin_table()}))
    """)
    out = json.loads(_run([python, "-c", script], pkg.parent).stdout)
    assert out["provenance"] == {"kind": "spike_law", "name": "powerlaw", "distribution": "hedgehog-powerlaw",
                                 "version": "0.1.0", "class": "hedgehog_powerlaw.law:PowerLawHardening"}
    assert "site-packages" in out["file"]
    line = next(ln for ln in out["table"].splitlines() if ln.strip().startswith("powerlaw "))
    assert "hedgehog-powerlaw 0.1.0" in line
    assert any(ln.split()[:3] == ["exponent", "0.3", "1"] for ln in out["table"].splitlines())


def test_small_compaction_from_the_config_uses_the_law_by_name(venv: tuple[str, Path]) -> None:
    python, pkg = venv
    out_dir = pkg.parent / "run_out"
    script = ("import sys; from hedgehog.cli import main; "
              f"sys.exit(main(['run', {str(pkg / 'powerlaw_die.toml')!r}, '--out', {str(out_dir)!r}, "
              "'--no-progress']))")
    _run([python, "-c", script], pkg.parent, timeout=180.0)
    info = json.loads((out_dir / "run.json").read_text())
    assert info["status"] == "finished" and info["error"] is None
    (law,) = info["provenance"]["spike_laws"]
    assert (law["name"], law["distribution"], law["version"]) == ("powerlaw", "hedgehog-powerlaw", "0.1.0")
    assert info["config"]["materials"][0]["law"] == "powerlaw"
    assert info["steps"] > 100
    assert (out_dir / "history.csv").stat().st_size > 0


def test_the_example_packages_own_kit_tests_pass(venv: tuple[str, Path]) -> None:
    python, pkg = venv
    proc = _run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"], pkg, timeout=300.0)
    assert " passed" in proc.stdout and "failed" not in proc.stdout
