"""Independent work on a local process pool, in order, with a progress line.

Workers are spawned, not forked: a forked child inherits the parent's solver and OpenGL state
(Clarabel was seen to deadlock in a child after the parent had solved).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from typing import Callable, Sequence

from mjquad.core.progress import Progress


def pool_map(fn: Callable, points: Sequence, workers: int | None = None, label: str = "work", progress: bool = False) -> list:
    """``[fn(p) for p in points]``; ``fn`` must be picklable (a module-level function)."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(points)))
    out: list = [None] * len(points)
    with Progress(len(points), label, " runs", force=progress) as bar:
        if workers == 1:
            for i, p in enumerate(points):
                out[i] = fn(p)
                bar.update(i + 1)
            return out
        with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(fn, p): i for i, p in enumerate(points)}
            for done, fut in enumerate(cf.as_completed(futures), 1):
                out[futures[fut]] = fut.result()
                bar.update(done)
    return out


def process_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A spawned process pool of ``workers`` for work that submits as it goes (``pool_map``'s
    context, for callers that cannot list their points up front)."""
    return cf.ProcessPoolExecutor(max(1, int(workers)), mp_context=mp.get_context("spawn"))
