"""Running a study's missing cells on Dask: a LocalCluster on this machine's cores, or any scheduler.

The client submits one task per missing session, one detection per session and one score per cell
(reconstruct + evaluate), with the longest sessions first; it watches them, prints progress on stderr
and collects every cell's scores or its error. Cells whose scores are in the store are not submitted.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from hapticli.errors import InputError
from hapticli.study.cells import Cell, input_files, study_cells
from hapticli.study.file import Study
from hapticli.study.stages import StageError, detect, record, score, scores_name
from hapticli.study.store import Store, key_of

Report = Callable[[str], None]
PROGRESS_EVERY = 20.0  # s between progress lines while nothing fails
FIRST = 1_000_000  # priority of detection and scoring over recording: finish what was recorded first
LOCAL_CLUSTER = {
    # a worker holds only the task it runs: a lost worker loses no queue, and "running" means running
    "distributed.scheduler.worker-saturation": 1.0,
    # the cluster shares the cores with its own tasks: the nannies' and workers' psutil samples of
    # memory (every 100 ms by default) and of the system (every 500 ms) come each second instead, enough
    # for memory limits measured in minutes of work and for the dashboard's system pages
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    # nor does each process's event loop wake every 20 ms to check its own health, nor each worker sample
    # its threads' stacks every 10 ms for the dashboard's profile page: every such wake-up takes the GIL
    # from the task (and the lock-step recorder hands the GIL between its threads thousands of times a
    # second). Measured on a 2-worker study of 8 sessions: 4% less CPU, a third of it system time.
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.profile.enabled": False,
    # glibc's malloc in the workers: Dask's own MALLOC_TRIM_THRESHOLD_ of 64 KiB also fixes the mmap
    # threshold at 128 KiB, so every numpy temporary above it (an evaluation's 50,000 samples are 1.2 MB)
    # is a fresh mmap whose pages fault in again: 4.8x the page faults of a process-pool worker on the
    # same tasks, and twice its system time. Arrays below 32 MiB come from the heap instead, which keeps
    # up to 64 MiB free; the BLAS libraries stay single-threaded, one worker per core, as Dask sets them.
    "distributed.nanny.pre-spawn-environ": {
        "MALLOC_MMAP_THRESHOLD_": 32 * 2**20,
        "MALLOC_TRIM_THRESHOLD_": 64 * 2**20,
        "OMP_NUM_THREADS": 1,
        "MKL_NUM_THREADS": 1,
        "OPENBLAS_NUM_THREADS": 1,
    },
}


@dataclass
class StudyRun:
    """Every cell with its scores record or its error, and what this run computed."""

    cells: list[Cell]
    scores: dict[str, dict[str, Any]] = field(default_factory=dict)  # by cell id
    errors: dict[str, str] = field(default_factory=dict)  # by cell id: "stage: message"
    cached: int = 0  # cells whose scores were already in the store
    seconds: float = 0.0


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A client of the scheduler at `scheduler`, or of a LocalCluster with `workers` processes of one
    thread each (default: one per core)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    # the workers ignore Ctrl-C (they inherit an ignored SIGINT): the client stops them, without a
    # traceback from each; "port 8787 is in use": the dashboard's address is reported anyway
    interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with warnings.catch_warnings(), dask.config.set(LOCAL_CLUSTER):
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, silence_logs=logging.CRITICAL)
    finally:
        signal.signal(signal.SIGINT, interrupt)
    with cluster, Client(cluster) as client:
        yield client


def _submit(client: Any, cells: list[Cell], store: Store) -> dict[str, Any]:
    """Futures of the cells' score tasks by score key (and their sessions' and detections' tasks)."""
    sessions: dict[str, Any] = {}
    wanted: dict[str, dict[str, Any]] = {}  # session key -> contacts tasks by key
    for cell in cells:
        contacts = cell.score.contacts
        wanted.setdefault(contacts.session.key, {})[contacts.key] = contacts
        sessions[contacts.session.key] = contacts.session
    recorded, detected = {}, {}
    for key, session in sessions.items():
        recorded[key] = client.submit(record, session, store, key=f"record-{key}", priority=session.rays)
        tasks = list(wanted[key].values())
        detected[key] = client.submit(
            detect,
            session,
            tasks,
            store,
            recorded[key],
            key=f"detect-{key}-{key_of({'contacts': sorted(wanted[key])})[:8]}",
            priority=FIRST + session.rays,
        )
    futures = {}
    for cell in cells:
        task, session_key = cell.score, cell.score.contacts.session.key
        if task.key not in futures:
            futures[task.key] = client.submit(
                score,
                task,
                store,
                recorded[session_key],
                detected[session_key],
                key=f"score-{task.key}",
                priority=FIRST + cell.score.contacts.session.rays,
            )
    return futures


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, StageError):
        return str(exc)
    first = (str(exc).strip().splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}"[:400]


def _duration(seconds: float) -> str:
    minutes, s = divmod(round(seconds), 60)
    return f"{minutes} min {s} s" if minutes else f"{s} s"


class _Progress:
    """Cells done, running and failed, and the time left (from the work done so far, a cell weighted by
    its share of its session's rays, a running one counted half done), on stderr."""

    def __init__(self, cells: list[Cell], run: StudyRun, report: Report) -> None:
        share: dict[str, int] = {}
        for cell in cells:
            key = cell.score.contacts.session.key
            share[key] = share.get(key, 0) + 1
        self.weight = {c.id: c.score.contacts.session.rays / share[c.score.contacts.session.key] + 1 for c in cells}
        self.cells, self.run, self.report = cells, run, report
        self.started = self.last = time.perf_counter()

    def line(self, client: Any, finished: set[str]) -> None:
        busy = {key.split("-")[1] for keys in client.processing().values() for key in keys}  # session, score keys
        running = {
            c.id
            for c in self.cells
            if c.id not in finished and (c.score.contacts.session.key in busy or c.score.key in busy)
        }
        done = sum(self.weight[c] for c in finished) + 0.5 * sum(self.weight[c] for c in running)
        left = sum(self.weight.values()) - done
        elapsed = time.perf_counter() - self.started
        eta = f", about {_duration(elapsed * left / done)} left" if done and left else ""
        failed = len(self.run.errors)
        self.report(
            f"study: {len(finished) - failed + self.run.cached}/{len(self.cells) + self.run.cached} cells done, "
            f"{len(running)} running, {failed} failed, {_duration(elapsed)}{eta}"
        )
        self.last = time.perf_counter()


def _watch(client: Any, futures: dict[str, Any], cells: list[Cell], run: StudyRun, report: Report) -> None:
    from distributed import wait

    by_key: dict[str, list[Cell]] = {}
    for cell in cells:
        by_key.setdefault(cell.score.key, []).append(cell)
    progress, finished = _Progress(cells, run, report), set()
    pending = set(futures.values())
    while pending:
        try:
            done, pending = wait(pending, timeout=PROGRESS_EVERY, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for future in done:
            for cell in by_key[future.key.split("-")[1]]:
                finished.add(cell.id)
                if future.status == "finished":
                    run.scores[cell.id] = future.result()
                else:
                    run.errors[cell.id] = _error_text(future.exception())
                    report(f"study: {cell.id} failed: {run.errors[cell.id]}")
        if time.perf_counter() - progress.last >= PROGRESS_EVERY or not pending:
            progress.line(client, finished)


def run_study(
    study: Study, store: Store, scheduler: str | None = None, workers: int | None = None, report: Report = print
) -> StudyRun:
    """Every cell of the study: read from the store, or computed on Dask."""
    started = time.perf_counter()
    cells = study_cells(study)
    run = StudyRun(cells)
    store.check()
    missing = []
    for cell in cells:
        made = store.read_json(scores_name(cell.score))
        if made is None:
            missing.append(cell)
        else:
            run.scores[cell.id] = made
    run.cached = len(cells) - len(missing)
    report(f"study {study.name}: {len(cells)} cells, {run.cached} in the store {store.url}, {len(missing)} to compute")
    if missing:
        for file in input_files(study):
            store.put_input(file.path, file.stored)
        with dask_client(scheduler, workers) as client:
            report(f"study: Dask dashboard {client.dashboard_link}")
            _watch(client, _submit(client, missing, store), missing, run, report)
    run.seconds = time.perf_counter() - started
    return run
