"""Run a die compaction from a :class:`~hedgehog.config.Config`: build, write, report.

:func:`build_simulation` places the particles and builds the
:class:`~hedgehog.simulation.Simulation`; :func:`run` attaches the writers the config names
(:mod:`hedgehog.writers`: VTK frames and their ``.pvd`` series, ``history.csv``, checkpoints,
figures), the stage controller and the diagnostics monitor, shows a tqdm progress bar,
writes ``run.json`` and returns a :class:`RunResult` whose :meth:`~RunResult.summary` is
what ``hedgehog run`` prints; :func:`resume` continues a run from its checkpoint exactly
(docs/reliability.md).

One job per module: :mod:`.build` (config -> simulation, folder and writers), :mod:`.loop`
(the run loop, failures, signals), :mod:`.callbacks` (the loop's own callbacks: progress
bar, stopper, stage-end checkpoints, snapshots), :mod:`.folder` (the run folder's checks,
lock, cleaning and identity), :mod:`.estimate` (memory and time before any allocation) and
:mod:`.report` (``run.json`` and :class:`RunResult`).
"""

from hedgehog.runner.build import build_simulation, default_out_dir, make_writers
from hedgehog.runner.callbacks import Interrupted
from hedgehog.runner.folder import RunFolder, check_out_dir, fingerprint
from hedgehog.runner.loop import SKIPPED, resume, run
from hedgehog.runner.report import RunResult
from hedgehog.runner.resources import Estimate, available_memory, check_memory, estimate

__all__ = ["SKIPPED", "Estimate", "Interrupted", "RunFolder", "RunResult", "available_memory",
           "build_simulation", "check_memory", "check_out_dir", "default_out_dir", "estimate",
           "fingerprint", "make_writers", "resume", "run"]
