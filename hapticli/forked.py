"""Work split over forked processes: the local experts' fit and evaluation, and the sharp features, on every
core.

The experts' work is hundreds of small numpy and LAPACK calls, and those hold Python's lock: their thread
pools had used 1.1 of 2 cores. A forked child shares the parent's memory (copy on write) and needs no
start-up, so each part of the work runs in a child with the data it needs already in place, and only its
results travel back, pickled through a pipe. Where fork is unavailable or unsafe the parts run here, one
after another: not on POSIX, or with other threads running (a fork copies the locks they hold as held, so
a child could wait for ever on one; in a Dask worker the cells already use the cores).
"""

from __future__ import annotations

import os
import pickle
import threading
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Generic, TypeVar

from hapticli.errors import NumericalError

CORES = os.cpu_count() or 1  # work is split into one part per core
Part = TypeVar("Part")
Result = TypeVar("Result")


def can_fork() -> bool:
    """A fork here is safe: POSIX, and this is the only thread of the process."""
    return hasattr(os, "fork") and threading.active_count() == 1


def forked_map(fn: Callable[[Part], Result], parts: Sequence[Part]) -> list[Result]:
    """[fn(part) for part in parts], parts[1:] each in a forked child while this process runs parts[0].

    fn must not rely on side effects: a child's writes stay in the child; only its return value (which
    must pickle) comes back. An exception in a child is raised here, after every child has ended."""
    if len(parts) <= 1 or not can_fork():
        return [fn(part) for part in parts]
    children = [_start(fn, part) for part in parts[1:]]
    try:
        first = fn(parts[0])
    finally:
        outcomes = [_collect(pid, fd) for pid, fd in children]
    for ok, value in outcomes:
        if not ok:
            raise value
    return [first, *(value for _, value in outcomes)]


class Pending(Generic[Result]):
    """fn(*args) running in a forked child while this process goes on (or already run here, where a fork is
    unsafe); `result()` waits for it. A context manager, so that the child is waited for on every way out."""

    def __init__(self, fn: Callable[..., Result], *args: object) -> None:
        self._child = _start(lambda _: fn(*args), None) if can_fork() else None
        self._outcome: tuple[bool, object] | None = None if self._child else (True, fn(*args))

    def result(self) -> Result:
        if self._outcome is None:
            self._outcome = _collect(*self._child)
        ok, value = self._outcome
        if not ok:
            raise value
        return value

    def __enter__(self) -> Pending[Result]:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        if self._outcome is None:
            self._outcome = _collect(*self._child)


def _start(fn: Callable[[Part], Result], part: Part) -> tuple[int, int]:
    """Fork a child that runs fn(part) and writes (ok, result or exception) to a pipe: its pid and the pipe."""
    read, write = os.pipe()
    pid = os.fork()
    if pid:
        os.close(write)
        return pid, read
    os.close(read)
    try:
        try:
            payload = pickle.dumps((True, fn(part)), pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # every failure goes back to the parent, which raises it
            try:
                payload = pickle.dumps((False, exc), pickle.HIGHEST_PROTOCOL)
            except Exception:  # an exception that does not pickle: its text
                payload = pickle.dumps((False, NumericalError(f"{type(exc).__name__}: {exc}")))
        with os.fdopen(write, "wb") as pipe:
            pipe.write(payload)
    finally:
        os._exit(0)  # no atexit handlers, no flushing of the parent's buffers


def _collect(pid: int, fd: int) -> tuple[bool, object]:
    """A child's (ok, value), after it has ended."""
    with os.fdopen(fd, "rb") as pipe:
        payload = pipe.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not payload:  # killed, perhaps half-way through writing
        return False, NumericalError(f"a worker process ended without a result (wait status {status})")
    return pickle.loads(payload)
