"""Memory guards: refuse work whose estimated peak would not fit, before any of it is allocated.

A shared machine's free memory is what is available now (psutil), and an estimate is an estimate: one piece
of work may plan to use MEMORY_SHARE of it. Past that, one line with the estimate and the limit, instead of
a MemoryError half-way or the kernel's OOM killer.
"""

from __future__ import annotations

import psutil

from hapticli.errors import InputError

MEMORY_SHARE = 0.8
GIB = 2.0**30


def memory_limit() -> float:
    """The bytes one piece of work may plan to use now."""
    return MEMORY_SHARE * psutil.virtual_memory().available


def check_memory(need_bytes: float, what: str) -> None:
    """InputError if `need_bytes` (the estimated peak of `what`, e.g. '1e9 surface samples') will not fit."""
    limit = memory_limit()
    if need_bytes > limit:
        raise InputError(
            f"{what} need about {need_bytes / GIB:.3g} GiB, over the limit of {limit / GIB:.3g} GiB "
            f"({MEMORY_SHARE:.0%} of the memory available)"
        )
