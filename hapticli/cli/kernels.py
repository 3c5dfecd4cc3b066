"""A one-line notice on stderr when numba compiles the numerical kernels.

The kernels (kinematics, rotations, the spring, the detector's channels, the simulator's surface queries)
are compiled on their first call and cached by numba in `__pycache__/`: the first run in a checkout spends
tens of seconds compiling, silently unless told. numba is imported only when a command needs it, so the
notice is armed by an import hook, and numba itself tells when it compiles (its "numba:compile" event,
which a cache hit does not send).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from types import ModuleType
from typing import Any

from hapticli.cli.common import progress

NOTICE = "compiling numerical kernels (first run only)"

_armed = False


def announce_kernel_compilation() -> None:
    """From now on, the first compilation in this process prints NOTICE (once; progress: not with -q)."""
    if _armed:
        return
    if "numba" in sys.modules:
        _listen()
    elif not any(isinstance(finder, _AfterNumbaImport) for finder in sys.meta_path):
        sys.meta_path.insert(0, _AfterNumbaImport())


class _AfterNumbaImport(importlib.abc.MetaPathFinder):
    """Finds numba as the other finders do, and arms the notice once numba's module has run."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if name != "numba":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        run_module = spec.loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run_module(module)
            _listen()

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def _listen() -> None:
    global _armed
    from numba.core import event

    class Notice(event.Listener):
        def on_start(self, _event: event.Event) -> None:
            event.unregister("numba:compile", self)
            progress(NOTICE)

        def on_end(self, _event: event.Event) -> None:
            pass

    event.register("numba:compile", Notice())
    _armed = True
