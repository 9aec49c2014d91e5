"""Worker processes: map a function over items ('spawn' context) with a progress bar."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from tqdm.auto import tqdm

__all__ = ["available_cores", "parallel_map"]


def available_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def parallel_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    num_workers: int | None = None,
    desc: str = "",
    progress: bool = True,
    min_items_per_worker: int = 64,
) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(items[index]))`` as results complete.

    ``fn`` must be a module-level function that handles its own expected errors (return
    them as values): an exception it raises propagates. Processes are started with
    'spawn' because the parent may have imported JAX, which is not fork-safe.

    Args:
        fn: picklable function of one item.
        items: the work.
        num_workers: processes; ``1`` runs in this process; ``None`` uses the available
            cores, but no more than one per ``min_items_per_worker`` items (a spawned worker
            imports the package, JAX included: seconds).
        desc: progress-bar label.
        progress: show a tqdm bar.
        min_items_per_worker: see ``num_workers``.
    """
    n = len(items)
    if num_workers is None:
        workers = min(available_cores(), n // max(1, min_items_per_worker))
    else:
        workers = min(int(num_workers), n)
    workers = max(1, workers)
    bar = tqdm(total=n, desc=desc, disable=not progress or n == 0, unit="utt", leave=False)
    try:
        if workers == 1:
            for i, item in enumerate(items):
                result = fn(item)
                bar.update(1)
                yield i, result
            return
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for future in as_completed(futures):
                bar.update(1)
                yield futures[future], future.result()
    finally:
        bar.close()
