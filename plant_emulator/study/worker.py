"""What a study puts on each Dask worker: a check that it runs this package, a warm-up, and
(on the embedded LocalCluster) deafness to Ctrl-C, which the study's own process handles.

Module-level and importable, so a worker of any cluster that has the package installed can
load them; nothing here is pickled by value.
"""

from __future__ import annotations

import contextlib
import signal
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from firmware_py import __version__
from plant_emulator.study.runs import ENGINE_VERSION


def worker_identity() -> tuple[str, int]:
    """What a worker runs (every worker must have this package, in this version)."""
    return __version__, ENGINE_VERSION


def warm_up() -> None:
    """Load the plant's compiled kernels (numba cache) and the firmware's objects once per
    worker process, so that a worker's first run costs what the others cost."""
    from firmware_py.core.controllers import ControllerKind
    from plant_emulator.closed_loop import run_closed_loop
    from plant_emulator.scenario import Scenario

    run_closed_loop(Scenario(road="flat", duration_s=0.05), ControllerKind.SMC_QFT)


def ignore_interrupts() -> None:
    """SIGINT ignored in this process: a terminal's Ctrl-C reaches the whole process group,
    and a local worker that died of it would print a traceback and lose its run while the
    study's process is closing the cluster in order anyway."""
    with contextlib.suppress(ValueError):  # not the main thread: nothing to do
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class StudyWorker(WorkerPlugin):
    """Attached to every worker, including those a nanny restarts after a crash."""

    name = "seat-study"

    def __init__(self, is_local: bool) -> None:
        self.is_local = is_local

    def setup(self, worker: Any) -> None:
        if self.is_local:
            ignore_interrupts()
        warm_up()
