"""A real Dask cluster for tests: ``dask scheduler`` and ``dask worker`` as separate processes on loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT = 60.0  # s


class Cluster:
    """A scheduler process and its worker processes; ``address`` is the scheduler's ``tcp://`` address."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.scheduler_file = folder / "scheduler.json"
        self.scheduler: subprocess.Popen[bytes] | None = None
        self.workers: list[subprocess.Popen[bytes]] = []
        self.address = ""
        self._logs: list[IO[bytes]] = []

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen[bytes]:
        fh = open(self.folder / log, "wb")
        self._logs.append(fh)
        return subprocess.Popen([str(DASK), *args], stdout=fh, stderr=subprocess.STDOUT, cwd=self.folder,
                                start_new_session=True)

    def start_scheduler(self) -> None:
        self.scheduler = self._spawn(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(self.scheduler_file)], "scheduler.log")
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            if self.scheduler.poll() is not None:
                raise RuntimeError((self.folder / "scheduler.log").read_text())
            try:
                self.address = json.loads(self.scheduler_file.read_text())["address"]
                return
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        raise TimeoutError("dask scheduler did not start")

    def start_worker(self, name: str) -> subprocess.Popen[bytes]:
        """One single-threaded worker process without a nanny (killing it kills the worker)."""
        p = self._spawn(["worker", self.address, "--nthreads", "1", "--nworkers", "1", "--no-nanny",
                         "--no-dashboard", "--host", "127.0.0.1", "--name", name,
                         "--local-directory", str(self.folder / "dask-scratch")], f"worker-{name}.log")
        self.workers.append(p)
        return p

    def wait_for_workers(self, n: int) -> None:
        from dask.distributed import Client

        with Client(self.address, timeout=START_TIMEOUT) as c:
            c.wait_for_workers(n, timeout=START_TIMEOUT)

    def stop(self) -> None:
        for p in [*self.workers, *([self.scheduler] if self.scheduler else [])]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(15)
        for fh in self._logs:
            fh.close()


@contextmanager
def cluster(folder: Path, workers: int) -> Iterator[Cluster]:
    """A running scheduler with ``workers`` workers, torn down on exit."""
    c = Cluster(folder)
    try:
        c.start_scheduler()
        for k in range(workers):
            c.start_worker(f"w{k}")
        c.wait_for_workers(workers)
        yield c
    finally:
        c.stop()
