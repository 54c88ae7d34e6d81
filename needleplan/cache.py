"""A thread-safe map that builds each value once (solvers, planners, feasibility grids)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class BuildOnce(Generic[K, V]):
    """``get(key)`` returns the value built by ``build(key)`` on the first request.

    Builds run under the map's lock, so concurrent first requests build a value once and
    every thread gets the same object. One lock for all keys, not one per key: it also keeps
    two path NLPs from being built at once, which CasADi does not survive (eight threads
    building PathNLPs at once abort the process; a lock per key aborted
    tests/test_concurrency.py).
    """

    def __init__(self, build: Callable[[K], V]) -> None:
        self._build = build
        self._values: dict[K, V] = {}
        self._lock = threading.Lock()

    def get(self, key: K) -> V:
        with self._lock:
            if key not in self._values:
                self._values[key] = self._build(key)
            return self._values[key]
