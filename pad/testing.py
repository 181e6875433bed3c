"""Test doubles for actors, in the manner of dora's ``MockNode``.

``FakeNode(inputs)`` feeds scripted ``(key, message[, t_src])`` items (or raw bytes) to an actor's
``run(node, cfg)`` through the same decoding and validation as the real :class:`Node`, then stops;
what the actor publishes is captured per key in ``node.outputs``. No Zenoh session is opened.
"""
from __future__ import annotations

import asyncio
import time
from collections import defaultdict
from typing import Any

from pad import schemas as S
from pad.actors.runtime import Counters
from pad.bus import keys


class _FakePublisher:
    def __init__(self, node: "FakeNode", key: str, schema: type):
        self.node, self.key, self.schema, self.seq, self.muted = node, key, schema, 0, 0
        self.catching_up = False   # (a test double is never a restart regenerating its outputs)

    def put(self, msg: Any, t_src: int | None = None) -> bool:
        if type(msg) is not self.schema:
            raise TypeError(f"{self.key} carries {self.schema.SCHEMA}, not {type(msg).__name__}")
        now = time.time_ns()
        payload = S.encode(msg, src=self.node.name, seq=self.seq,
                           t_src=now if t_src is None else t_src, t_pub=now)
        self.seq += 1
        self.node.outputs[self.key].append(S.decode(payload, self.key))
        return True


class FakeNode:
    def __init__(self, inputs: list[tuple[str, Any]], name: str = "fake",
                 drain_takes_all: bool = False):
        self.name = name
        self.inputs = inputs
        # drain()/pending() take every scripted input not yet read, as if it had all arrived
        # while the actor was busy (else they return nothing: inputs come through messages())
        self.drain_takes_all = drain_takes_all
        self._script = self._scripted()
        self.outputs: dict[str, list[tuple[S.Header, Any]]] = defaultdict(list)
        self.rejections: list[S.SchemaError] = []
        self.degradations: list[tuple[str, str, bool]] = []
        self.counters = Counters()
        self.last_arrival_ns = 0
        self.restarts = 0   # as Node: never a restart
        self._subs: list[tuple[str, tuple[type, ...], bool]] = []
        self._stop = False
        self.is_ready = False
        self.sources_finished = False
        self._callbacks: list[tuple[str, tuple[type, ...], Any]] = []

    def on_message(self, key: str, callback, *schemas: type, replay: bool = False) -> None:
        self._callbacks.append((key, schemas, callback))   # (a test double never restarts)

    def subscribe(self, key: str, *schemas: type, policy: str = "block", raw: bool = False) -> None:
        self._subs.append((key, schemas, raw))

    def publisher(self, key: str, schema: type, *, lossless: bool = True) -> _FakePublisher:
        return _FakePublisher(self, key, schema)

    async def ready(self) -> None:
        self.is_ready = True

    async def started(self) -> bool:
        self.is_ready = True
        return True

    def models_ready(self) -> None:
        self.models_declared = True

    async def wait_for_models(self, actors) -> bool:
        """No other actors here: the models of whatever is named count as learned."""
        self.waited_for_models = [a for a in actors if a]
        return not self._stop

    @property
    def stopping(self) -> bool:
        return self._stop

    def keep_stops_graceful(self) -> None:   # (no signals here)
        pass

    def request_stop(self) -> None:
        self._stop = True

    async def sleep(self, seconds: float) -> bool:
        await asyncio.sleep(0)
        return not self._stop

    def pending(self) -> list:
        return list(self.drain())

    def drain(self):
        return self._script if self.drain_takes_all else iter(())

    def queries(self, key: str) -> asyncio.Queue:
        return asyncio.Queue()   # nobody asks a test double for its history

    def reject(self, e: S.SchemaError) -> None:
        self.counters.rejected += 1
        self.rejections.append(e)

    def degraded(self, what: str, problem: str, recovered: bool = False) -> None:
        self.counters.degraded += 0 if recovered else 1
        self.degradations.append((what, problem, recovered))

    async def messages(self, idle_s: float | None = None, *, drain_on_stop: bool = True):
        for item in self._script:
            if self._stop and not drain_on_stop:
                return
            yield item
        self._stop = True

    def _scripted(self):
        for seq, (key, item, *when) in enumerate(self.inputs):
            t_src = when[0] if when else seq
            sub = next((s for s in self._subs if keys.glob_match(key, s[0])), None)
            payload = item if isinstance(item, bytes) else S.encode(
                item, src="script", seq=seq, t_src=t_src, t_pub=t_src)
            for ck, cs, cb in self._callbacks:
                if keys.glob_match(key, ck):
                    try:
                        cb(*S.decode(payload, key, cs or None))
                    except S.SchemaError:
                        pass
            if sub is None:
                continue
            if sub[2]:
                self.counters.msgs_in += 1
                self.last_arrival_ns = t_src
                yield key, None, payload
                continue
            try:
                hdr, msg = S.decode(payload, key, sub[1] or None)
            except S.SchemaError as e:
                self.reject(e)
                continue
            self.counters.msgs_in += 1
            yield key, hdr, msg


class StopsAtRead(FakeNode):
    """A FakeNode whose ``stopping`` turns true at its ``at``-th read (or on request), as a
    stop signal that comes while the actor computes: ``reads`` counts how often it asked."""

    def __init__(self, inputs: list[tuple[str, Any]], at: int, name: str = "fake"):
        super().__init__(inputs, name)
        self.at, self.reads = at, 0

    @property
    def stopping(self) -> bool:
        self.reads += 1
        self._stop = self._stop or self.reads >= self.at
        return self._stop


def run_actor(run, cfg, inputs: list[tuple[str, Any]], name: str = "fake",
              drain_takes_all: bool = False) -> FakeNode:
    """Run an actor to completion on scripted inputs; returns the node with its outputs."""
    node = FakeNode(inputs, name, drain_takes_all)
    asyncio.run(run(node, cfg))
    return node
