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
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

from hapticli.errors import OutputError, Terminated


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    target = Path(path)
    with sigterm_raises(), output_errors(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
        tmp = Path(tmp_name)
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes files owner-only; outputs get the usual permissions
            os.close(fd)
            yield tmp
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)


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
