"""Independent pieces of one computation on two threads (the machine PAD is built for has two
cores). For work whose numpy and scipy KD-tree parts run without the GIL: the registration's
RANSAC hypotheses and ICP starts (`pad bench registration` measures them against one thread;
an object's templates tried on one cluster measured no faster, so they stay on one). Work that
holds the GIL (rendering simulated sessions, hmmlearn's EM) goes to processes instead
(:func:`process_map`). Each result is what the function alone gives, in the order of the items,
so neither threads nor processes ever change an answer."""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

__all__ = ["pool_map", "process_map", "THREADS"]

T = TypeVar("T")
R = TypeVar("R")


def _threads(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"PAD_THREADS must be a whole number ≥ 1, got {text!r}")
    return n


#: worker threads (``PAD_THREADS`` overrides; 1 runs everything on the caller's thread)
THREADS = _threads(os.environ.get("PAD_THREADS") or "2")

_POOL: ThreadPoolExecutor | None = None
_LOCK = threading.Lock()
_INSIDE = threading.local()


def pool_map(fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
    """``[fn(x) for x in items]``, on :data:`THREADS` threads. A call from inside a pooled
    function runs on its own thread (no pool waits on itself)."""
    items = list(items)
    if len(items) < 2 or THREADS < 2 or getattr(_INSIDE, "on", False):
        return [fn(x) for x in items]
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(THREADS, thread_name_prefix="pad-core")

    def run(x):
        _INSIDE.on = True
        try:
            return fn(x)
        finally:
            _INSIDE.on = False
    return list(_POOL.map(run, items))


def process_map(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None,
                progress: Callable[[int, int], None] = lambda done, total: None) -> list[R]:
    """``[fn(x) for x in items]`` on ``workers`` processes (default: one per core, at most one
    per item; spawned, so ``fn`` must be importable), in the order of the items whatever
    finishes first; ``progress(done, total)`` after each."""
    items = list(items)
    workers = workers or min(len(items), os.cpu_count() or 1)
    if workers <= 1:
        out = []
        for x in items:
            out.append(fn(x))
            progress(len(out), len(items))
        return out
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    res: list = [None] * len(items)
    ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                             initializer=_leave_ctrl_c_to_the_parent)
    try:
        futs = {ex.submit(fn, x): i for i, x in enumerate(items)}
        for n, fut in enumerate(as_completed(futs)):
            res[futs[fut]] = fut.result()
            progress(n + 1, len(items))
    except BaseException:
        # Ctrl-C (or a worker's error): stop now, not after every queued item has run —
        # `with` would wait for them. Python 3.14 has terminate_workers(); before it, the
        # executor's own process table, read before shutdown() empties it.
        if hasattr(ex, "terminate_workers"):
            ex.terminate_workers()
        else:
            procs = list((getattr(ex, "_processes", None) or {}).values())
            for proc in procs:
                if proc.is_alive():
                    proc.terminate()
            ex.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.join(timeout=5)
        raise
    ex.shutdown()
    return res


def _leave_ctrl_c_to_the_parent() -> None:
    """A worker's start: Ctrl-C reaches the whole process group, and the parent stops the
    workers; a worker of its own would print a KeyboardInterrupt traceback each."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
