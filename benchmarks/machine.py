"""What a benchmark records about the machine and the code it ran on: commit, CPU, load, hhref's data.

Figures from different runs of this noisy machine do not compare, so every table says
when, on which commit and under which load it was measured.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent


def commit() -> str:
    """The short hash of the checked-out commit, or ``unknown``."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def load() -> str:
    """The 1, 5 and 15 minute load averages, ``"a b c"``."""
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def cpu_model() -> str:
    """The CPU's model name from ``lscpu``, or ``unknown``."""
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return "unknown"


def hhref_data(arg: str | None) -> Path:
    """The folder hhref's ``make_data.sh`` wrote, from ``--data`` or ``HHREF_DATA`` (exits if absent)."""
    data = Path(arg or os.environ.get("HHREF_DATA", ""))
    if not (data / "dense").is_dir():
        raise SystemExit("give make_data.sh's output folder with --data DIR or HHREF_DATA=DIR")
    return data
