"""What a sweep records per run, and how a rerun decides that a run is already done.

A run is *done* when its folder's ``run.json`` says ``status = "finished"`` and the
fingerprint of the resolved config it records (every default filled in, the seed included)
equals the fingerprint of the run the sweep would start now. The fingerprint is the SHA-256
of the canonical JSON of :meth:`hedgehog.config.Config.to_dict` without the two fields that
say where a run came from and where it writes (``source``, ``output.dir``), so a moved sweep
folder or a renamed base file still counts as the same run, but any changed value does not.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hedgehog.analysis import read_run_json
from hedgehog.io.runinfo import to_jsonable

#: Written into each run folder before the run starts: the swept values, seed and fingerprint.
POINT_FILE = "sweep_point.json"


def fingerprint(config_dict: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a resolved config (as in ``run.json["config"]``), location fields left out."""
    data = to_jsonable(config_dict)
    data.pop("source", None)
    if isinstance(data.get("output"), dict):
        data["output"] = {k: v for k, v in data["output"].items() if k != "dir"}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def is_done(run_dir: str | Path, expected: str) -> bool:
    """Whether ``run_dir`` holds a finished run of the config whose fingerprint is ``expected``."""
    info = read_run_json(run_dir)
    if info.get("status") != "finished" or not isinstance(info.get("config"), dict):
        return False
    return fingerprint(info["config"]) == expected
