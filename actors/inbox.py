"""A bounded queue from Zenoh's callback threads to an actor's asyncio loop.

Zenoh calls subscribers on its own threads. Handing every sample to asyncio with
``call_soon_threadsafe`` costs a self-pipe write and a loop wake-up each; instead samples go into a
deque and the loop is woken only when it is actually waiting, so a busy actor pays nothing extra.

Overflow policy, per subscription, when the inbox holds ``capacity`` items:

- ``block``: the Zenoh thread waits for room. With blocking congestion control on the publisher
  this is back-pressure end to end: nothing is lost, the publisher slows down — as long as the
  actor takes from its inbox within Zenoh's link lease (10 s): a thread blocked longer reads
  nothing from the link, the lease lapses and the link closes with what was in flight
  (``blocked_s`` is the longest wait, in each heartbeat).
- ``drop_oldest`` / ``drop_newest``: discard one sample and count it in ``dropped``.
"""
from __future__ import annotations

import asyncio
import threading
import time
from collections import deque
from typing import Any

POLICIES = ("block", "drop_oldest", "drop_newest")


class Inbox:
    def __init__(self, capacity: int = 4096):
        if capacity < 1:
            raise ValueError(f"inbox capacity must be ≥ 1, got {capacity}")
        self.capacity = capacity
        self.dropped = 0
        self.blocked_s = 0.0    # [s] the longest a pusher (Zenoh's thread) waited for room
        self._items: deque = deque()
        self._room = threading.Condition(threading.Lock())
        self._loop: asyncio.AbstractEventLoop | None = None
        self._waiter: asyncio.Future | None = None
        self._closed = False

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def __len__(self) -> int:
        return len(self._items)

    def push(self, item: Any, policy: str = "block") -> None:
        """Called from any thread."""
        items = self._items
        if len(items) >= self.capacity:
            if policy == "block":
                t0 = time.monotonic()
                with self._room:
                    while len(items) >= self.capacity and not self._closed:
                        self._room.wait(0.1)
                self.blocked_s = max(self.blocked_s, time.monotonic() - t0)
            elif policy == "drop_oldest":
                try:
                    items.popleft()
                except IndexError:
                    pass
                self.dropped += 1
            else:
                self.dropped += 1
                return
        items.append(item)
        waiter = self._waiter
        if waiter is not None and self._loop is not None:
            self._waiter = None
            self._loop.call_soon_threadsafe(_wake, waiter)

    def get_nowait(self) -> Any:
        """Next item or raise IndexError; call from the loop."""
        item = self._items.popleft()
        if len(self._items) == self.capacity - 1:
            with self._room:
                self._room.notify()
        return item

    async def wait(self, timeout: float | None = None) -> bool:
        """Wait until an item is there (True) or the timeout passed (False)."""
        if self._items:
            return True
        fut = asyncio.get_running_loop().create_future()
        self._waiter = fut
        if self._items:  # an item raced in before the waiter was visible
            self._waiter = None
            return True
        try:
            await asyncio.wait_for(fut, timeout)
            return True
        except asyncio.TimeoutError:
            return bool(self._items)
        finally:
            self._waiter = None

    def close(self) -> None:
        self._closed = True
        with self._room:
            self._room.notify_all()


def _wake(fut: asyncio.Future) -> None:
    if not fut.done():
        fut.set_result(None)
