"""The study engine: runs on Dask distributed, results streamed into the run dataset.

    with Engine(workers=2) as engine:                 # an embedded LocalCluster
        for spec, row in engine.stream(specs, dataset, total=len(specs)):
            ...

* Where: `Engine(workers=N)` starts a `LocalCluster` of N worker processes with one thread
  each (the plant's step is compiled, single-threaded code: processes, not threads, scale
  it); `Engine(scheduler="tcp://HOST:8786")` uses an existing cluster, whose workers need only
  this package installed (`execute_run` and the specs are pickled by reference).
* Streaming: at most `window` runs are in flight (submitted, not yet back); each finished run is
  added to the dataset at once (a Parquet part every few seconds) and handed to the caller. A
  run already finished in the dataset is handed over without running (resume; a tuning trial
  that repeats a configuration). The window keeps a 10^5-run study's memory and the
  scheduler's task table small, and makes Ctrl-C cheap.
* Faults: a worker that dies mid-run loses only the runs it held; the scheduler runs them again
  on another worker (or on the one its nanny restarts), up to
  `distributed.scheduler.allowed-failures` times (3) before the run is recorded "lost". A run
  that raises or diverges comes back as a "failed" row (`runs.execute_run`). Ctrl-C or SIGTERM
  (`run_command` turns both into exceptions here): the in-flight runs are cancelled, finished
  rows are written, the client and the LocalCluster (its nanny and worker processes) are
  closed, and the exception goes on to the command's one error path.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from firmware_py.core.errors import UnavailableError, UsageError
from firmware_py.runtime.command import threading_is_main
from plant_emulator.study.dataset import RunDataset
from plant_emulator.study.runs import RunSpec, execute_run, failed_row

log = logging.getLogger("seat.study")


@contextlib.contextmanager
def _interrupts_ignored() -> Iterator[None]:
    if not threading_is_main():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _interrupt_latch() -> Iterator[Callable[[], None]]:
    """Remember a SIGINT or SIGTERM while a study runs; yields the check the run loop calls.

    The handlers act as before (KeyboardInterrupt; the command's Terminated), except while
    the main thread is inside a `__del__`: Python prints an exception raised there with its
    traceback and drops it, and the study would run on to the end as if never interrupted
    (Dask's `Future.__del__` runs in the loop every time a finished run's future is let go;
    a Ctrl-C landed there in tests/test_study.py's interrupt test). The signal is then only
    latched, and the check, right after, runs the handler. Only handlers that are Python
    callables are wrapped (a default SIGTERM still kills the process)."""
    caught: list[int] = []
    if not threading_is_main():
        yield lambda: None
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def handle(signum: int, frame: Any) -> None:
        handler = previous[signal.Signals(signum)]
        if callable(handler):
            handler(signum, frame)

    def latch(signum: int, frame: Any) -> None:
        f = frame
        while f is not None:
            if f.f_code.co_name == "__del__":
                caught.append(signum)  # raised here, it would be dropped: check() raises it
                return
            f = f.f_back
        handle(signum, frame)

    def check() -> None:
        if caught:
            handle(caught.pop(0), None)

    try:
        for sig, handler in previous.items():
            if callable(handler):
                signal.signal(sig, latch)
        yield check
    finally:
        for sig, handler in previous.items():
            if callable(handler):
                signal.signal(sig, handler)


def _dask() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise UsageError("studies need Dask: pip install 'active-truck-seat[study]'") from err
    return distributed


class Engine:
    """Dask client (and, by default, the LocalCluster it owns); see the module docstring.

    workers: local worker processes (default: the machine's cores); ignored with `scheduler`.
    window: runs in flight at most (default: 4 per worker thread, at least 8).
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 window: int | None = None, progress: bool = True) -> None:
        if workers is not None and workers < 1:
            raise UsageError(f"--workers: must be >= 1, got {workers}")
        self.scheduler = scheduler
        self.workers = workers or os.cpu_count() or 1
        self._window = window
        self.progress = progress
        self.client: Any = None
        self.cluster: Any = None
        self._threads, self._threads_at = 0, -math.inf
        # the last stream's counts: runs run here, rows reused from the dataset, not ok
        self.counts = {"ran": 0, "reused": 0, "not_ok": 0}

    # --- lifetime -----------------------------------------------------------------------------
    def __enter__(self) -> Engine:
        # opened at the first run that needs a worker: a resumed study whose runs are all in
        # its dataset starts no cluster
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Start the LocalCluster or connect to the scheduler, and check the workers.

        Raises:
            UnavailableError: the scheduler cannot be reached, or its workers lack this
                package (or run another version of it).
        """
        distributed = _dask()
        for name in ("distributed", "tornado", "bokeh"):
            if log.getEffectiveLevel() > logging.DEBUG:
                logging.getLogger(name).setLevel(logging.ERROR)
        from plant_emulator.study.worker import StudyWorker, worker_identity

        try:
            if self.scheduler is None:
                # the workers start with SIGINT ignored (a spawned Python keeps an ignored
                # SIGINT ignored): a terminal's Ctrl-C is this process's to handle
                with _interrupts_ignored():
                    self.cluster = distributed.LocalCluster(
                        n_workers=self.workers, threads_per_worker=1, processes=True,
                        dashboard_address=":0", silence_logs=logging.CRITICAL)
                self.client = distributed.Client(self.cluster)
            else:
                self.client = distributed.Client(self.scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            self.close()
            where = f"--scheduler {self.scheduler}" if self.scheduler else "local cluster"
            raise UnavailableError(f"{where}: cannot start or reach it ({err})") from err
        try:
            found = self.client.run(worker_identity)
        except Exception as err:  # noqa: BLE001 - a worker without the package fails to unpickle
            self.close()
            raise UnavailableError(
                f"--scheduler {self.scheduler}: its workers cannot run this package's "
                f"functions ({type(err).__name__}: {err}); install active-truck-seat[study] "
                "on every worker") from err
        mine = worker_identity()
        other = {addr: tuple(v) for addr, v in found.items() if tuple(v) != mine}
        if other:
            self.close()
            raise UnavailableError(f"--scheduler {self.scheduler}: workers run another version "
                                   f"of this package: {other} (here: {mine})")
        # on every worker, also those started later (a nanny's restart, a cluster that grows)
        self.client.register_plugin(StudyWorker(is_local=self.cluster is not None))
        self._threads_at = -math.inf  # the window follows the workers found
        log.debug("study engine: %s, %d worker threads", self.client, self.threads)

    def close(self) -> None:
        """Close the client and, if this engine started it, the LocalCluster with its
        processes. Safe to call twice."""
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        try:
            if client is not None:
                client.close(timeout=10)
        finally:
            if cluster is not None:
                cluster.close(timeout=20)

    @property
    def threads(self) -> int:
        return sum(self.client.nthreads().values()) if self.client is not None else 0

    @property
    def window(self) -> int:
        """4 runs in flight per worker thread: enough that no worker waits for the client; the
        thread count is asked again every 5 s (a cluster's workers come and go)."""
        if self._window:
            return self._window
        now = time.monotonic()
        if now - self._threads_at > 5.0:
            self._threads, self._threads_at = self.threads, now
        return max(8, 4 * self._threads)

    # --- runs ---------------------------------------------------------------------------------
    def stream(self, specs: Iterable[RunSpec], dataset: RunDataset | None = None, *,
               total: int | None = None, desc: str = "runs"
               ) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
        """Yield (spec, row) for every spec, in the order the runs finish; runs already
        finished in `dataset` first and without running. `specs` is read lazily, as the
        window has room (a tuning study asks its next trial only then). Duplicates run once.

        Raises:
            KeyboardInterrupt, Terminated: passed on after the in-flight runs are cancelled
                and the finished rows written.
        """
        from tqdm import tqdm

        distributed = _dask()
        bar = tqdm(total=total, desc=desc, unit="run", disable=not self.progress,
                   mininterval=0.5, dynamic_ncols=True)
        source = iter(specs)
        waiting: dict[str, list[RunSpec]] = {}
        futures: dict[Any, str] = {}
        done: Any = None  # as_completed needs a client: made at the first submit
        failed = 0
        counts = self.counts = {"ran": 0, "reused": 0, "not_ok": 0}
        latch = _interrupt_latch()
        check_interrupt = latch.__enter__()
        try:
            exhausted = False
            while True:
                check_interrupt()
                window = self.window
                while not exhausted and len(futures) < window:
                    spec = next(source, None)
                    if spec is None:
                        exhausted = True
                        break
                    run_id = spec.run_id
                    if dataset is not None and dataset.is_finished(run_id):
                        counts["reused"] += 1
                        bar.update(1)
                        yield spec, dataset.rows[run_id]
                        continue
                    if run_id in waiting:
                        waiting[run_id].append(spec)
                        continue
                    waiting[run_id] = [spec]
                    if self.client is None:
                        self.open()
                    if done is None:
                        done = distributed.as_completed(with_results=True, raise_errors=False)
                    future = self.client.submit(execute_run, spec, key=f"seat-run-{run_id}",
                                           pure=False)
                    futures[future] = run_id
                    done.add(future)
                if not futures:
                    break
                future, result = next(done)
                check_interrupt()
                run_id = futures.pop(future)
                specs_of_run = waiting.pop(run_id)
                if future.status != "finished":  # the scheduler gave up on it (KilledWorker)
                    row = failed_row(specs_of_run[0], "lost",
                                     f"{type(result).__name__}: {result}")
                else:
                    row = result
                future.release()
                counts["ran"] += 1
                if row["status"] != "ok":
                    counts["not_ok"] += 1
                    failed += 1
                    bar.set_postfix(failed=failed, refresh=False)
                    log.debug("run %s %s: %s", run_id, row["status"], row["error"])
                if dataset is not None:
                    dataset.add(row)
                for spec in specs_of_run:
                    bar.update(1)
                    yield spec, row
        finally:
            latch.__exit__(None, None, None)
            bar.close()
            if futures:
                self.client.cancel(list(futures), force=True)
            if dataset is not None:
                dataset.compact()
            log.debug("%s: ran %d, reused %d from the dataset, %d not ok", desc,
                      counts["ran"], counts["reused"], counts["not_ok"])

    def run(self, specs: list[RunSpec], dataset: RunDataset | None = None, *,
            desc: str = "runs") -> dict[str, dict[str, Any]]:
        """Every spec's row, by run_id (the whole list; `stream` for one at a time)."""
        return {spec.run_id: row
                for spec, row in self.stream(specs, dataset, total=len(specs), desc=desc)}


def scheduler_overhead(engine: Engine, tasks: int = 2000) -> dict[str, float]:
    """The scheduler's cost per task, measured with tasks that do nothing: wall time per task
    with all worker threads busy, through the same submit/as_completed path the studies use."""
    distributed = _dask()
    if engine.client is None:
        engine.open()
    client = engine.client
    started = time.perf_counter()
    from plant_emulator.study.worker import worker_identity

    futures = [client.submit(worker_identity, key=f"seat-noop-{i}", pure=False)
               for i in range(tasks)]
    for _ in distributed.as_completed(futures):
        pass
    wall = time.perf_counter() - started
    client.cancel(futures)
    return {"tasks": tasks, "wall_s": wall, "per_task_s": wall / tasks,
            "per_task_per_thread_s": wall * max(engine.threads, 1) / tasks,
            "threads": float(engine.threads)}
