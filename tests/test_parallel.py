"""core/parallel: pool_map (threads) and process_map: results in order, nested calls inline,
errors raised."""
import math
import threading

import pytest

from pad.core.parallel import pool_map, process_map


def test_results_come_in_the_order_of_the_items():
    assert pool_map(lambda x: x * x, range(20)) == [x * x for x in range(20)]
    assert pool_map(lambda x: x, []) == [] and pool_map(lambda x: x + 1, [1]) == [2]


def test_a_pooled_function_that_maps_again_runs_on_its_own_thread():
    def outer(x):
        me = threading.get_ident()
        inner = pool_map(lambda y: threading.get_ident(), range(3))
        return set(inner) == {me}
    assert all(pool_map(outer, range(4)))


def test_an_error_in_one_item_is_raised():
    def f(x):
        if x == 3:
            raise ValueError("item 3")
        return x
    with pytest.raises(ValueError, match="item 3"):
        pool_map(f, range(6))


def test_process_map_gives_the_serial_results_in_order_with_progress():
    items = [30, 3, 25, 1, 12, 7]        # uneven work: later items finish first
    seen = []
    got = process_map(math.factorial, items, workers=2, progress=lambda d, n: seen.append((d, n)))
    assert got == [math.factorial(x) for x in items] == process_map(math.factorial, items, 1)
    assert seen == [(k, 6) for k in range(1, 7)]
    assert process_map(math.factorial, []) == []
    with pytest.raises(ValueError):
        process_map(math.factorial, [3, -1], workers=2)


def test_an_interrupted_process_map_stops_its_workers_at_once():
    """Ctrl-C in the parent (here: raised from the progress callback after the first item) ends
    the map now: the queued items do not run and the running ones are stopped, where the
    executor's `with` would have waited for all of them (session 32: `pad eval breakfast` ran
    on 45 s after a Ctrl-C)."""
    import time

    def stop(done, total):
        raise KeyboardInterrupt

    import multiprocessing as mp

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        process_map(time.sleep, [0.0, 30.0, 30.0, 30.0], workers=2, progress=stop)
    assert time.monotonic() - t0 < 20      # (spawning two workers takes a few seconds)
    deadline = time.monotonic() + 5       # the workers are gone (reaped within a moment)
    while [p for p in mp.active_children() if p.is_alive()] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in mp.active_children() if p.is_alive()]
