"""The bounded inbox between Zenoh's threads and an actor's loop: overflow policies."""
import asyncio
import threading
import time

import pytest

from pad.actors.inbox import Inbox


def test_drop_newest_and_drop_oldest_count_what_they_drop():
    new, old = Inbox(3), Inbox(3)
    for i in range(5):
        new.push(i, "drop_newest")
        old.push(i, "drop_oldest")
    assert [new.get_nowait() for _ in range(3)] == [0, 1, 2] and new.dropped == 2
    assert [old.get_nowait() for _ in range(3)] == [2, 3, 4] and old.dropped == 2


def test_block_waits_for_room_and_loses_nothing():
    box = Inbox(2)
    got = []

    async def consume():
        box.bind(asyncio.get_running_loop())
        threading.Thread(target=lambda: [box.push(i, "block") for i in range(1000)]).start()
        while len(got) < 1000:
            try:
                got.append(box.get_nowait())
            except IndexError:
                await box.wait(1.0)
            if len(got) % 100 == 0:
                await asyncio.sleep(0.001)  # a slow consumer

    asyncio.run(asyncio.wait_for(consume(), 30))
    assert got == list(range(1000)) and box.dropped == 0


def test_block_records_the_longest_wait_for_room():
    """``blocked_s``: how long the pushing thread (Zenoh's) waited on a full inbox — the figure
    to hold against Zenoh's link lease."""
    box = Inbox(1)
    box.push(0)
    assert box.blocked_s == 0.0
    t = threading.Thread(target=lambda: box.push(1, "block"))
    t.start()
    time.sleep(0.3)
    assert box.get_nowait() == 0
    t.join(5)
    assert box.get_nowait() == 1 and 0.25 <= box.blocked_s < 5


def test_wait_wakes_when_an_item_arrives_from_another_thread():
    box = Inbox(4)

    async def main():
        box.bind(asyncio.get_running_loop())
        t0 = time.monotonic()
        threading.Timer(0.05, lambda: box.push("x")).start()
        assert await box.wait(5.0)
        return time.monotonic() - t0

    assert asyncio.run(main()) < 4.0
    assert box.get_nowait() == "x"


def test_bad_capacity():
    with pytest.raises(ValueError, match="capacity"):
        Inbox(0)
