"""Worker processes for independent, seeded episodes (one numba thread each)."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def pool_map(fn: Callable[[Any], Any], tasks: Iterable[Any], jobs: int) -> Iterator[Any]:
    """``map(fn, tasks)`` in ``jobs`` forkserver worker processes (in-process for 1), the
    results in task order. ``fn`` must be a module-level function and the tasks picklable.
    """
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"jobs = {jobs!r} must be an integer >= 1")
    if jobs == 1:
        yield from map(fn, tasks)
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("forkserver")) as ex:
        yield from ex.map(fn, tasks)
