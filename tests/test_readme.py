"""The Python example of README.md runs as printed and compacts the powder."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs_and_compacts(capsys) -> None:
    code = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)[0]
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)
    sim = namespace["sim"]
    assert sim.timestep == 2000
    assert sim.plastic_strain.max() > 0.05
    assert sim.wall_force[0, 1] < 0.0  # the powder presses on the bottom wall
    assert np.all(sim.spike_force >= 0.0)
    assert capsys.readouterr().out.count("\n") >= 5
