"""The artefact store: files named by the hash of the inputs that made them, under a local directory or
any fsspec URL (s3://bucket/path, ...), so that workers on other machines share one store.

An artefact is a data file and its record (`<name>.json`, timings and counts), written in that order and
each atomically (a temporary name, then one rename), so an artefact counts as made only once its record is
there, and a killed worker leaves at most a `.part-*` file that nothing reads.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hapticli.errors import InputError


class Store:
    """Artefacts under `url`; picklable (each process opens the file system itself)."""

    def __init__(self, url: str) -> None:
        self.url = str(url)
        self._fs: Any = None
        self._root = ""
        self._local = False

    def __getstate__(self) -> dict[str, Any]:
        return {"url": self.url}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["url"])

    def _open(self) -> None:
        import fsspec
        from fsspec.implementations.local import LocalFileSystem

        try:
            self._fs, self._root = fsspec.core.url_to_fs(self.url)
        except (ImportError, ValueError) as exc:  # unknown protocol, or its package is not installed
            raise InputError(f"store {self.url}: {exc}") from None
        self._root = self._root.rstrip("/")
        self._local = isinstance(self._fs, LocalFileSystem)

    @property
    def fs(self) -> Any:
        if self._fs is None:
            self._open()
        return self._fs

    @property
    def local(self) -> bool:
        """Whether the store is a directory of this machine's file system (no copies needed)."""
        if self._fs is None:
            self._open()
        return self._local

    def path(self, name: str) -> str:
        """The full path of an artefact in the store's file system."""
        if self._fs is None:
            self._open()
        return f"{self._root}/{name}"

    def check(self) -> None:
        """Open the store (creating a local directory): a bad URL fails before any work."""
        try:
            self.fs.makedirs(self._root, exist_ok=True)
        except OSError as exc:
            raise InputError(f"store {self.url}: cannot create: {exc}") from None

    def exists(self, name: str) -> bool:
        return bool(self.fs.exists(self.path(name)))

    def read_json(self, name: str) -> dict[str, Any] | None:
        """A record, or None if it is not (completely) there."""
        try:
            with self.fs.open(self.path(name), "rb") as f:
                return json.loads(f.read())
        except FileNotFoundError:
            return None

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        with self.writing(name) as tmp:
            tmp.write_text(json.dumps(data, indent=1))

    def made(self, name: str) -> dict[str, Any] | None:
        """The record of artefact `name` if it was made completely (record there, data of its size)."""
        record = self.read_json(f"{name}.json")
        if record is None:
            return None
        data = record.get("file")
        if data is not None:
            try:
                if self.fs.size(self.path(data["name"])) != data["size"]:
                    return None
            except FileNotFoundError:
                return None
        return record

    @contextlib.contextmanager
    def writing(self, name: str) -> Iterator[Path]:
        """Yield a local path to write artefact `name` to (same file name, so writers that go by the
        suffix work); it enters the store atomically if the block succeeds: a local store renames it
        within its directory, another uploads it under a temporary name and then moves it."""
        final = self.path(name)
        folder, base = final.rsplit("/", 1)
        part = f"{folder}/{_part_name(base)}"
        if self.local:
            Path(folder).mkdir(parents=True, exist_ok=True)
            try:
                yield Path(part)
                os.replace(part, final)
            finally:
                Path(part).unlink(missing_ok=True)
            return
        with tempfile.TemporaryDirectory(prefix="hapticli-study-") as tmp:
            local = Path(tmp) / base
            yield local
            self.fs.put_file(str(local), part)
            self.fs.mv(part, final)

    @contextlib.contextmanager
    def reading(self, name: str) -> Iterator[Path]:
        """A local path holding artefact `name`: the file itself in a local store, else a copy kept in
        this machine's temporary directory (artefacts never change once made)."""
        if self.local:
            yield Path(self.path(name))
            return
        cache = Path(tempfile.gettempdir()) / "hapticli-study" / hashlib.sha256(self.url.encode()).hexdigest()[:16]
        local = cache / name
        if not local.exists():
            local.parent.mkdir(parents=True, exist_ok=True)
            part = local.with_name(_part_name(local.name))
            try:
                self.fs.get_file(self.path(name), str(part))
                os.replace(part, local)
            finally:
                part.unlink(missing_ok=True)
        yield local

    def put_input(self, source: Path, name: str) -> None:
        """Copy an input file (a mesh, arm, plan or sim file) into the store once."""
        if self.exists(name):
            return
        with self.writing(name) as tmp:
            tmp.write_bytes(source.read_bytes())


def _part_name(base: str) -> str:
    """A temporary name beside `base` that no artefact has and that keeps its suffix."""
    return f".part-{os.getpid()}-{uuid.uuid4().hex[:8]}-{base}"


def key_of(made_from: dict[str, Any]) -> str:
    """The cache key of an artefact: a hash of the canonical JSON of everything that made it."""
    text = json.dumps(made_from, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]
