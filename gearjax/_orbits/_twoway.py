"""Two independent pieces of work at once, one on each core: the two directions of a
search, or a kernel's first compile and the drawing of initial conditions."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

A = TypeVar("A")
B = TypeVar("B")


def two_ways(here: Callable[[], A], there: Callable[[], B], cancel: threading.Event | None = None) -> tuple[A, B]:
    """`(here(), there())`, with `there` run on a second thread while `here` runs on this
    one: a compiled JAX call releases the GIL while it runs, so on two cores the two
    searches of a line (its two directions) or of a curve take the time of the longer.

    The results are those of the calls made one after the other (each search is
    deterministic and shares nothing but counters with the other). `cancel`, when
    given, is set if `here` raises (or is interrupted), so that a `there` that watches it
    stops after its current evaluation; it is `there`'s to watch, and `here`'s to set
    when `there`'s work is no longer wanted."""
    cancel = threading.Event() if cancel is None else cancel
    pool = ThreadPoolExecutor(1, thread_name_prefix="gearjax-search")
    try:
        job = pool.submit(there)
        try:
            a = here()
        except BaseException:
            cancel.set()
            raise
        return a, job.result()
    finally:
        pool.shutdown(wait=True)


class Counts(dict):
    """The evaluations and integrations of a search, counted from two threads."""

    def __init__(self):
        super().__init__(evaluations=0, integrations=0)
        self._lock = threading.Lock()

    def add(self, evaluations: int, integrations: int) -> None:
        with self._lock:
            self["evaluations"] += evaluations
            self["integrations"] += integrations
