"""What a run will cost, from its config alone: memory, placement time, steps and step time.

:func:`estimate` needs no placement and no allocation, so ``hedgehog check`` answers at
once for a million particles. The figures are calibrated on the step of this version
(docs/reliability.md, "Memory and time"): about 700 bytes per spike at the peak of a step
(state, trial evaluation, crossings and the narrow phase's candidates), 2 kB per particle
while the particles are placed (their Python descriptions), 70 ns per spike and step with
the compiled kernels, and 1 ms + 0.02 ms per shake sweep for the placement of a particle.
They are estimates, good to a factor of about two. :func:`check_memory` refuses a run whose
memory estimate exceeds the memory this process can have (:func:`available_memory`) unless
forced.
"""

from __future__ import annotations

import math
import os
import resource
from pathlib import Path
from typing import TYPE_CHECKING

import attrs

from hedgehog.errors import ResourceError

if TYPE_CHECKING:
    from hedgehog.config import Config

BYTES_PER_SPIKE = 700.0
BYTES_PER_PARTICLE = 2000.0
BASE_BYTES = 250e6
STEP_SECONDS_PER_SPIKE = 70e-9
PLACE_SECONDS_PER_PARTICLE = 1.0e-3
SWEEP_SECONDS_PER_PARTICLE = 0.02e-3


@attrs.frozen
class Estimate:
    """A run's estimated cost (each good to a factor of about two)."""

    n_particles: int
    n_spikes: int
    memory: float  #: bytes at the peak of a step
    build_seconds: float  #: placing the particles and building the simulation (s)
    steps: float | None  #: steps to the end of the last stage (None: a stage ends on a force)
    step_seconds: float  #: one step, or one evaluation of a load increment (s)
    #: the steps are quasi-static load increments, each 10 to 10^5 evaluations (docs/quasistatic.md)
    increments: bool = False

    @property
    def run_seconds(self) -> float | None:
        """The whole run (s), None when the step count is unknown or the steps are load increments."""
        return None if self.steps is None or self.increments else self.steps * self.step_seconds

    def format(self) -> str:
        """One line: ``about 1.2 GB, placement 4 s, 12,000 steps of 3 ms (40 s)``."""
        run = self.run_seconds
        if self.increments:
            count = "" if self.steps is None else f"{self.steps:,.0f} "
            steps = (f"{count}load increments of 10 to 10^5 evaluations of {_duration(self.step_seconds)} "
                     "each (most near jamming, docs/quasistatic.md): no run time can be told in advance")
        elif run is not None:
            steps = f"{self.steps:,.0f} steps of {_duration(self.step_seconds)} ({_duration(run)})"
        else:
            steps = f"steps of {_duration(self.step_seconds)} (the step count depends on a force criterion)"
        return f"about {_bytes(self.memory)} of memory, placement {_duration(self.build_seconds)}, {steps}"


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _duration(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "unknown"
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0), ("s", 1.0)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s * 1e3:.3g} ms"


def _counts(cfg: Config) -> tuple[int, int]:
    pc = cfg.particles
    if pc.explicit is not None:
        return len(pc.explicit), sum(p.spikes if p.spikes is not None else pc.spikes for p in pc.explicit)
    return pc.count, pc.count * pc.spikes


def _steps(cfg: Config, n: int) -> float | None:
    """Steps of the stages: compaction from the initial density to ``until_density``, holds, unloads."""
    params = cfg.integrator_params()
    dt = params.get("dt")
    if not isinstance(dt, int | float) or not dt > 0:
        return None
    r = cfg.particles.mean_radius
    area = n * math.pi * r * r * 0.9
    width = cfg.die.width
    height = cfg.die.height if cfg.die.height is not None else area / (cfg.particles.packing_fraction * width)  # type: ignore[operator]
    total = 0.0
    for st in cfg.die.stages:
        if st.kind == "compact":
            if st.until_density is None:
                return None
            target = area / (st.until_density * width)
            n_steps = max(0.0, height - target) / (float(st.velocity) * dt)  # type: ignore[arg-type]
            height = min(height, target)
        elif st.kind == "hold":
            n_steps = st.steps if st.steps is not None else float(st.duration) / dt  # type: ignore[arg-type]
        else:
            n_steps = 0.02 * height / (float(st.velocity) * dt) + st.settle_steps  # type: ignore[arg-type]
        total += min(n_steps, st.max_steps) if math.isfinite(n_steps) else st.max_steps
    return total


def estimate(cfg: Config) -> Estimate:
    """The :class:`Estimate` of ``cfg``, without placing a particle."""
    n, s = _counts(cfg)
    sweeps = cfg.particles.shake_sweeps if cfg.particles.explicit is None else 0
    return Estimate(
        n_particles=n,
        n_spikes=s,
        memory=BASE_BYTES + BYTES_PER_SPIKE * s + BYTES_PER_PARTICLE * n,
        build_seconds=n * (PLACE_SECONDS_PER_PARTICLE + SWEEP_SECONDS_PER_PARTICLE * sweeps),
        steps=_steps(cfg, n),
        step_seconds=max(STEP_SECONDS_PER_SPIKE * s, 2e-5),
        increments=cfg.integrator.name == "quasi_static",
    )


def _meminfo_available() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def _cgroup_available() -> float | None:
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit == "max":
            return None
        used = float(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        return float(limit) - used
    except (OSError, ValueError):
        return None


def _rlimit_available() -> float | None:
    best = None
    for name in ("RLIMIT_AS", "RLIMIT_DATA"):
        soft, _ = resource.getrlimit(getattr(resource, name))
        if soft == resource.RLIM_INFINITY or soft < 0:
            continue
        try:
            used = float(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            used = 0.0
        free = float(soft) - used
        best = free if best is None else min(best, free)
    return best


def available_memory() -> float | None:
    """Bytes this process can still allocate: the least of the free memory, the cgroup's and the rlimits."""
    found = [m for m in (_meminfo_available(), _cgroup_available(), _rlimit_available()) if m is not None]
    return max(0.0, min(found)) if found else None


def check_memory(cfg: Config, *, force: bool = False, what: str = "the run") -> Estimate:
    """The estimate of ``cfg``; :class:`ResourceError` if its memory exceeds what is available, "
    "unless ``force``."""
    est = estimate(cfg)
    avail = available_memory()
    # The interpreter and its libraries (BASE_BYTES) are already loaded: only the arrays must still fit.
    if not force and avail is not None and est.memory - BASE_BYTES > avail:
        key = "particles.count" if cfg.particles.explicit is None else "particles.list"
        raise ResourceError(
            key,
            f"{est.n_particles:,} particles of {est.n_spikes:,} spikes need about "
            f"{_bytes(est.memory)} of memory for {what}; {_bytes(avail)} is available",
            suggestion="run fewer particles or spikes, on a larger machine, or force it "
            "(hedgehog run --force, force=True)",
        )
    return est


__all__ = ["Estimate", "available_memory", "check_memory", "estimate"]
