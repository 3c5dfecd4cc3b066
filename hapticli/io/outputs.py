"""The output-file policy that every command follows, in one place.

- An output is never an input of the same command (the same file after following links, or the same inode
  through a hard link), nor another output of the same command.
- Its suffix names the format that is written: `detect -o c.xyz` is refused, not written as PLY.
- It is checked before any work: not a directory, in a directory that exists or can be made.
- It is written atomically (hapticli.io.atomic) or, for a recording, in place by one writer at a time
  (InPlaceOutput), and never through a symbolic link.
- Any OSError becomes one OutputError line naming the file (exit 2).

A command lists its outputs and inputs once, before any work:
`check_outputs([Output("-o", path, CONTACT_SUFFIXES, stream=True)], [session])`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from hapticli.errors import OutputError
from hapticli.io.atomic import output_errors

CONTACT_SUFFIXES = (".ply", ".csv")
MESH_SUFFIXES = (".stl", ".ply", ".obj", ".glb")
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
SESSION_SUFFIXES = (".mcap",)

STREAM = "-"  # stdout for an output, stdin for an input


@dataclass(frozen=True)
class Output:
    """One output a command was asked for: the option that names it (for messages), its path (None: not
    asked for), the suffixes of the formats the command writes there, and whether '-' (stdout) may be
    given instead of a file."""

    option: str
    path: str | os.PathLike[str] | None
    suffixes: tuple[str, ...]
    stream: bool = False


def check_outputs(outputs: Iterable[Output], inputs: Iterable[str | os.PathLike[str] | None] = ()) -> None:
    """Refuse, before any work is done, outputs that the policy forbids (see the module docstring)."""
    outputs = [o for o in outputs if o.path is not None]
    for out in outputs:
        if str(out.path) == STREAM and not out.stream:
            raise OutputError(f"{out.option} -: this output cannot go to stdout; name a {'/'.join(out.suffixes)} file")
    named = [o for o in outputs if str(o.path) != STREAM]
    sources = [Path(p) for p in inputs if p is not None and str(p) != STREAM]
    for i, out in enumerate(named):
        path = Path(out.path)  # type: ignore[arg-type]
        for source in sources:
            if same_file(path, source):
                raise OutputError(f"{out.option} {path}: is the input {source} (an output never replaces an input)")
        for other in named[:i]:
            if same_file(path, Path(other.path)):  # type: ignore[arg-type]
                raise OutputError(f"{other.option} and {out.option} name the same file {path}")
        suffix = path.suffix.lower()
        if suffix not in out.suffixes:
            raise OutputError(
                f"{out.option} {path}: {f'suffix {suffix!r}' if suffix else 'no suffix'} does not name a format "
                f"written here (use {', '.join(out.suffixes)})"
            )
        if path.is_dir():
            raise OutputError(f"{out.option} {path}: is a directory")
        _check_directory(path, out.option)


def same_file(a: Path, b: Path) -> bool:
    """The same file: one inode (hard links, symbolic links followed) or, for what does not exist yet,
    the same path once links are resolved."""
    with contextlib.suppress(OSError):
        return os.path.samefile(a, b)
    return os.path.realpath(a) == os.path.realpath(b)


def _check_directory(path: Path, option: str) -> None:
    """The first existing ancestor must be a directory that can be written (the rest is made on write)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{option} {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: cannot write in {parent} (Permission denied)")


def check_new_file(path: str | os.PathLike[str], replace: bool, option: str = "-o") -> None:
    """An in-place output (a recording) is not a symbolic link, exists only if it may be replaced, and is
    not being written by another process (InPlaceOutput takes the lock; this only looks, to fail early)."""
    p = Path(path)
    with output_errors(p), contextlib.suppress(FileNotFoundError):
        _unlock(_lock(_lock_path(p), p, create=False), remove=False)
    _check_target(p, replace, option)


def _check_target(p: Path, replace: bool, option: str = "-o") -> None:
    if p.is_symlink():
        raise OutputError(f"{option} {p}: is a symbolic link (to {os.readlink(p)}); name the file itself")
    if p.exists() and not replace:
        raise OutputError(f"{option} {p}: exists (use --force to replace it)")


def _lock_path(target: Path) -> Path:
    return target.with_name(f".{target.name}.lock")


class InPlaceOutput:
    """A file written in place over a long time (a recording), by one writer at a time.

    The data go to a hidden `.NAME.part` beside the target; `keep()` renames it onto the target once it
    holds something worth keeping, and from then on the writer goes on writing the file at its final name
    (a killed writer leaves what it wrote there, for `hapticli recover`). A writer that never calls keep()
    leaves an existing target untouched. An exclusive lock on `.NAME.lock` (flock, released by the kernel
    when a process dies) makes a second writer of the same target fail at once; only a killed writer leaves
    the lock file (and a part that was never kept) behind, and the next writer reuses both.
    """

    def __init__(self, path: str | os.PathLike[str], replace: bool = False) -> None:
        self.path = Path(path)
        self.replace = replace
        self.kept = False
        with output_errors(self.path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._lock = _lock(_lock_path(self.path), self.path)
            try:
                _check_target(self.path, replace)
                self._part = self.path.with_name(f".{self.path.name}.part")
                flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC
                self.file: BinaryIO = os.fdopen(os.open(self._part, flags, 0o666), "wb")
            except BaseException:
                _unlock(self._lock)
                raise

    def keep(self) -> None:
        """Put the file at its name now (once); an existing target is replaced only if allowed."""
        if self.kept:
            return
        with output_errors(self.path):
            _check_target(self.path, self.replace)
            os.replace(self._part, self.path)
        self.kept = True

    def close(self, keep: bool) -> None:
        """Close the file; keep it (see keep()) or remove it; release the lock. Idempotent."""
        if self._lock is None:
            return
        try:
            try:
                with output_errors(self.path):
                    self.file.close()
            finally:  # what could be written is kept even if the last of it could not
                if keep:
                    self.keep()
        finally:
            if not self.kept:
                self._part.unlink(missing_ok=True)
            _unlock(self._lock)
            self._lock = None


@dataclass
class _Lock:
    path: Path
    fd: int


def _lock(lock_path: Path, target: Path, create: bool = True) -> _Lock:
    """An exclusive lock on `lock_path`, or OutputError if another process holds it. The file is removed on
    unlock, so a writer that got the lock on a file that was removed meanwhile tries again on the new one."""
    while True:
        fd = os.open(lock_path, os.O_RDWR | (os.O_CREAT if create else 0) | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(f"{target}: another recorder is writing it (lock {lock_path})") from None
        except BaseException:
            os.close(fd)
            raise
        with contextlib.suppress(FileNotFoundError):
            if os.stat(lock_path).st_ino == os.fstat(fd).st_ino:
                return _Lock(lock_path, fd)
        os.close(fd)


def _unlock(lock: _Lock, remove: bool = True) -> None:
    if remove:
        with contextlib.suppress(OSError):
            lock.path.unlink()
    os.close(lock.fd)
