"""atomic_output: an output file appears complete or not at all.

The data go to a hidden temporary file beside the target, renamed onto it only when the block succeeds;
on an error, Ctrl-C or SIGTERM the temporary file is removed, so a failed or killed run never leaves a
half-written output (nor a hidden `.part`) behind. Any OSError on the way (no space, no permission, the
target is a directory) becomes one OutputError naming the target.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType

from hapticli.errors import OutputError, Terminated


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    target = Path(path)
    with sigterm_raises(), output_errors(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        # a SIGTERM between the file's creation and the `try` that removes it would leave it behind: it is held
        # back until the `try` has begun
        with _held(signal.SIGTERM) as release:
            fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
            tmp = Path(tmp_name)
        try:
            release()
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes files owner-only; outputs get the usual permissions
            os.close(fd)
            yield tmp
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _held(signum: int) -> Iterator[Callable[[], None]]:
    """Within the block `signum` waits (blocked, where the platform can); it arrives when the yielded release()
    is called, or on leaving the block by an error. The mask is the main thread's, where Python runs signal
    handlers: in a process with other threads the kernel may hand the signal to one of them, and the handler
    runs at once (the commands that write outputs do so on their one thread)."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield lambda: None
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signum})

    def release() -> None:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    try:
        yield release
    except BaseException:
        release()
        raise


@contextlib.contextmanager
def output_errors(target: str | os.PathLike[str]) -> Iterator[None]:
    """Within the block an OSError is about writing `target`: one OutputError line instead of a traceback."""
    try:
        yield
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block SIGTERM raises Terminated, so that `finally` clauses run (SIGTERM's default action
    ends the process on the spot). Only in the main thread, and only where nobody else handles SIGTERM
    (the recorder turns it into a stop request of its own)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return

    def handler(_signum: int, _frame: FrameType | None) -> None:
        raise Terminated

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
