"""One value per configuration object, made on first use: for the derived constants (a chain's transforms,
a sensor's mount rotation) that the per-sample paths ask for at 100 Hz."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

K = TypeVar("K")
V = TypeVar("V")


def per_object(make: Callable[[K], V]) -> Callable[[K], V]:
    """make(obj), computed once per object. Keyed by identity: the configurations are frozen dataclasses
    holding numpy arrays, so they do not hash; the cache keeps each object alive, so its id is never
    reused for another one."""
    cache: dict[int, tuple[K, V]] = {}

    @functools.wraps(make)
    def cached(obj: K) -> V:
        hit = cache.get(id(obj))
        if hit is not None and hit[0] is obj:
            return hit[1]
        value = make(obj)
        cache[id(obj)] = (obj, value)
        return value

    return cached
