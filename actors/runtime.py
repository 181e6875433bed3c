"""The actor runtime: what every PAD actor process runs around its ``async def run(node, cfg)``.

A :class:`Node` is the actor's handle on the bus:

- ``node.subscribe(key, *schemas)`` declares a subscription whose samples flow into the node's
  bounded :class:`~pad.actors.inbox.Inbox`; ``async for key, hdr, msg in node.messages()`` yields
  them decoded and validated. A message that fails validation never reaches the actor: it is
  counted and reported on ``pad/error/<actor>`` with the reason.
- ``node.publisher(key, schema)`` returns a :class:`~pad.bus.Publisher` that stamps the header.
- ``await node.ready()`` declares the liveliness token ``pad/alive/<actor>`` (call it once every
  subscription is declared: the launcher starts sources only when all tokens are up);
  ``await node.started()`` waits for the launcher's go (``pad/control/started``). Sources call both.
- ``node.sources_finished`` turns true once the launcher declares ``pad/control/finished`` (the
  graph's ``stop_when`` sources are done and the rest is idle): an actor holding work back
  (messages waiting for another stream, an open step) releases it then, while the graph still
  runs, instead of at stop.
- ``node.stopping`` turns true on SIGINT/SIGTERM; ``messages()`` then ends after the samples
  already queued, and ``await node.sleep(dt)`` returns False.

The runner publishes a heartbeat on ``pad/status/<actor>`` every 0.5 s and a last one on stop,
then undeclares everything and closes the session.

**A restarted actor rebuilds its state** (``PAD_RESTARTS`` > 0, set by the launcher): in
``ready()`` it asks the recorder for the history of the keys it subscribes and for how many
messages its killed predecessor published (:mod:`pad.bus.history`). ``messages()`` then yields
the recorded inputs first, then what arrived live meanwhile (held, not queued, so Zenoh's thread
never blocks on it), then the inbox, dropping any live message the history already held (same
key, source and sequence number). Its publishers regenerate the first outputs unpublished
(``Publisher.suppress``), so nothing downstream sees a message twice or misses one. While it
replays, ``sources_finished`` stays False and rejections are counted but not reported again.
With no recorder in the graph it starts empty, as before, and says so.

**A gap is filled from the recording**: when a source's sequence numbers on a lossless key jump
(Zenoh closes a link whose blocking queue stays full too long, and what was queued is lost), the
node asks the recorder for the missing messages and yields them before the one that showed the
gap; what the recorder does not have either is reported on ``pad/degraded/<actor>``.
"""
from __future__ import annotations

import asyncio
import logging
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, AsyncIterator, Callable, Iterator

import zenoh

from pad import schemas as S
from pad.bus import BusConfig, Publisher, keys, open_session, replaced_keys
from pad.bus import history as H

from .inbox import POLICIES, Inbox

log = logging.getLogger("pad.actor")

HEARTBEAT_S = 0.5
_RAW = ("raw",)  # inbox tag: deliver bytes undecoded
_STATUS_PREFIX = keys.STATUS.format(actor="")
STOP_GRACE_S = 5.0
#: actors that do not rebuild by replaying their inputs: the recorder resumes its own file, the
#: replayer is itself a replay
NO_REBUILD = ("recorder", "replayer")
HISTORY_TIMEOUT_S = 60.0
LINGER_S = 2.0   # [s] a finished actor not under a launcher keeps its session this long


@dataclass
class Counters:
    msgs_in: int = 0
    msgs_out: int = 0
    rejected: int = 0
    degraded: int = 0   # times an input was declared missing (pad/degraded/<actor>)


@dataclass
class Rebuild:
    """How a restarted actor rebuilt its state (logged when its replay is done)."""

    state: str = "asking"   # asking → replaying → done (or "none": no recorder answered)
    replayed: int = 0       # recorded inputs fed through the actor again
    held: int = 0           # live messages that arrived while it asked and replayed
    duplicates: int = 0     # live messages the history already had, dropped
    outputs: int = 0        # outputs its predecessor had published (regenerated unpublished)
    took_s: float = 0.0     # [s] restart → its history replayed
    caught_up_s: float | None = None   # [s] restart → every earlier output regenerated


class Node:
    def __init__(self, session: zenoh.Session, name: str, kind: str, *, inbox_capacity: int = 4096,
                 wait_for_start: bool = True):
        self.session, self.name, self.kind = session, keys.check_actor_name(name), kind
        self.inbox = Inbox(inbox_capacity)
        self.counters = Counters()
        self._subs: list[Any] = []
        self._pubs: list[Publisher] = []
        self._decoders: dict[str, tuple[type, ...] | None] = {}
        self._token: Any = None
        self._models_token: Any = None
        self._finished_sub: Any = None
        self._sources_finished = False
        self._replaced = replaced_keys(session)
        self._stop = asyncio.Event()
        self._wait_for_start = wait_for_start
        self._t0 = time.monotonic()
        self.state = "starting"
        self.last_arrival_ns = 0
        #: how often the launcher has restarted this actor (0: its first start, or not launched)
        self.restarts = int(os.environ.get("PAD_RESTARTS", "0") or 0)
        self._degraded: Publisher | None = None
        self._sub_tags: list[tuple[str, Any]] = []
        self._replay_callbacks: list[tuple[str, Callable, Any]] = []
        #: the state rebuild of a restarted actor (None on a first start)
        #: (the launcher says PAD_HISTORY=0 when the graph has no recorder to rebuild it from)
        self._no_recorder = os.environ.get("PAD_HISTORY", "1") == "0"
        self.rebuild: Rebuild | None = (Rebuild() if self.restarts and kind not in NO_REBUILD
                                        and not self._no_recorder else None)
        self._holding = self.rebuild is not None   # live samples go to _held, not the inbox
        self._held: deque = deque()
        self._hold_lock = threading.Lock()
        self._replay: deque = deque()
        self._replayed_seq: dict[tuple[str, str], int] = {}
        self._rebuild_t0 = 0.0
        self._own: dict[str, int] | None = None   # a restart's earlier outputs not yet matched
        self._from_history = False   # the sample being taken is a replayed one
        self._front: deque = deque()   # samples to take before anything else (a gap filled)
        self._last_seq: dict[tuple[str, str], int] = {}   # lossless (key, source) → last seq
        self._gaps_tried: set[tuple[str, str, int, int]] = set()
        self._gap_ok: dict[tuple[str, str], int] = {}   # (key, source) → seq taken despite a gap
        self._errors = Publisher(session, keys.ERROR.format(actor=name), S.Rejection, name)
        # what this actor published in the last 30 s, for a restarted recorder (bus.history);
        # answered on Zenoh's thread, so an actor whose loop is busy still answers
        self._cache_q = session.declare_queryable(keys.CACHE.format(actor=name), self._on_cache)
        self._status = Publisher(session, keys.STATUS.format(actor=name), S.Status, name,
                                 lossless=False)

    # --- subscriptions -------------------------------------------------------------------------
    def subscribe(self, key: str, *schemas: type, policy: str = "block", raw: bool = False) -> None:
        """Receive samples on ``key`` (a key expression); only ``schemas`` are accepted there.

        ``raw=True`` skips decoding: :meth:`messages` then yields ``(key, None, payload_bytes)``
        (the recorder, which stores bytes as they came), and ``node.last_arrival_ns`` is the
        wall-clock time [ns] that sample arrived from the bus.
        """
        if policy not in POLICIES:
            raise ValueError(f"policy {policy!r} is not one of {', '.join(POLICIES)}")
        push, inbox = self.inbox.push, self.inbox
        tag = _RAW if raw else schemas
        self._sub_tags.append((key, tag))
        if self._holding:   # a restart: held until the history is replayed
            held, lock = self._held, self._hold_lock
            _push = push

            def push(item, policy):
                if self._holding:
                    with lock:
                        if self._holding:
                            held.append(item)
                            return
                _push(item, policy)

        if raw:   # stamp the arrival here, not when the actor gets to it (the recorder's clock)
            def on_sample(sample: zenoh.Sample) -> None:
                push((str(sample.key_expr), (sample.payload.to_bytes(), time.time_ns()), tag),
                     policy)
        else:
            def on_sample(sample: zenoh.Sample) -> None:
                push((str(sample.key_expr), sample.payload.to_bytes(), tag), policy)

        inbox.bind(asyncio.get_running_loop())
        self._subs.append(self.session.declare_subscriber(key, on_sample))

    def on_message(self, key: str, callback: Callable[[S.Header, Any], None],
                   *schemas: type, replay: bool = False) -> None:
        """``callback(hdr, msg)`` on Zenoh's own thread for each valid sample on ``key`` — for
        what cannot wait for the actor's loop (an emergency stop while a step runs). Invalid
        samples are ignored here; subscribe the key as well to have them counted and reported.
        With ``replay``, a restarted actor's callback also gets the key's recorded messages, all
        at once before its replay begins (the robot Xtion's answers to the looks a replayed step
        makes again; not an emergency stop, which would act before the steps it came after)."""
        if replay:
            self._replay_callbacks.append((key, callback, schemas or None))

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                hdr, msg = S.decode(sample.payload.to_bytes(), str(sample.key_expr),
                                    schemas or None)
            except S.SchemaError:
                return
            callback(hdr, msg)

        self._subs.append(self.session.declare_subscriber(key, on_sample))

    def queries(self, key: str) -> "asyncio.Queue[zenoh.Query]":
        """Declare a queryable on ``key``: its queries are queued for the actor's loop (which
        replies with ``query.reply(query.key_expr, payload)``; the query ends when dropped)."""
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue = asyncio.Queue()
        self._subs.append(self.session.declare_queryable(
            key, lambda q: loop.call_soon_threadsafe(queue.put_nowait, q)))
        return queue

    async def messages(self, idle_s: float | None = None
                       ) -> AsyncIterator[tuple[str | None, S.Header | None, Any]]:
        """Decoded messages in arrival order, until stop (the queue is drained first).

        With ``idle_s``, ``(None, None, None)`` is yielded whenever nothing came for that long,
        so an actor can do periodic work (the recorder flushes) without a second task.
        """
        inbox = self.inbox
        while True:
            try:
                item = self._next_item()
            except IndexError:
                if self._stop.is_set():
                    return
                if not await inbox.wait(idle_s or 0.2) and idle_s:
                    yield None, None, None
                continue
            out = self._take(*item)
            if out is not None:
                yield out

    def pending(self) -> list[tuple[str, S.Header | None, Any]]:
        """Every message queued now, decoded (invalid ones rejected and counted), without
        waiting — for an actor that publishes for a while without reading: its inbox keeps
        moving, so Zenoh's thread never blocks on it for long."""
        return list(self.drain())

    def drain(self) -> Iterator[tuple[str, S.Header | None, Any]]:
        """:meth:`pending` one at a time (for a raw subscriber, ``last_arrival_ns`` is each
        one's own arrival)."""
        while True:
            try:
                item = self._next_item()
            except IndexError:
                return
            got = self._take(*item)
            if got is not None:
                yield got

    def _next_item(self):
        """The next sample to take: a gap's recovered messages, a restart's recorded inputs,
        then the live ones held meanwhile, then the inbox; IndexError when there is none."""
        if self._front:
            self._from_history = False
            return self._front.popleft()
        if self.rebuild is not None and self._holding:
            if self._replay:
                self.rebuild.replayed += 1
                self._from_history = True
                return self._replay.popleft()
            self._from_history = False
            if self.rebuild.state == "replaying":
                with self._hold_lock:
                    if self._held:
                        self.rebuild.held += 1
                        return self._held.popleft()
                    self._holding = False
                self._rebuilt()
        return self.inbox.get_nowait()

    def _take(self, key: str, payload: Any, expect: Any):
        if expect is _RAW:
            # heartbeats are not counted, so counts say whether *data* is still flowing
            if not key.startswith(_STATUS_PREFIX):
                self.counters.msgs_in += 1
            payload, self.last_arrival_ns = payload
            return key, None, payload
        try:
            hdr, msg = S.decode(payload, key, expect or None)
        except S.SchemaError as e:
            self.reject(e)
            return None
        if self._replayed_seq and not self._from_history:   # live: did the history have it already?
            last = self._replayed_seq.get((key, hdr.src))
            if last is not None and hdr.seq <= last:
                self.rebuild.duplicates += 1
                return None
        if key in keys.LOSSLESS:
            k = (key, hdr.src)
            last = self._last_seq.get(k)
            if (last is not None and hdr.seq > last + 1 and self._gap_ok.get(k) != hdr.seq
                    and self._fill_gap(key, hdr.src, last + 1, hdr.seq - 1,
                                       (key, payload, expect))):
                return None   # the recovered messages come first, then this one again
            if last is None or hdr.seq > last:
                self._last_seq[k] = hdr.seq
        if not key.startswith(_STATUS_PREFIX):
            self.counters.msgs_in += 1
        return key, hdr, msg

    def _fill_gap(self, key: str, src: str, first: int, last: int, item) -> bool:
        """Messages ``first``…``last`` of ``src`` on ``key`` never arrived: ask the recorder
        (a few tries: it may be a moment behind) and queue what it has before ``item``. True
        when something was queued. Each gap is asked about once."""
        gap = (key, src, first, last)
        if gap in self._gaps_tried or self._no_recorder:
            if self._no_recorder and gap not in self._gaps_tried:
                self._gaps_tried.add(gap)
                self.degraded(f"{key} from {src}", f"{last - first + 1} messages (seq {first}–"
                              f"{last}) were lost on the bus; no recorder to recover them from")
            return False
        self._gaps_tried.add(gap)
        self._gap_ok[(key, src)] = last + 1   # what stays missing is reported once, not asked again
        n, got = last - first + 1, []
        for attempt in range(3):
            try:
                h = H.ask(self.session, self.name, [], 10.0, gap, retry_s=1.0)
            except H.HistoryError as e:
                log.error("%s: asking the recorder for a gap on %s: %s", self.name, key, e)
                break
            if h is None:   # no recorder in the graph: not asked again
                self._no_recorder = True
                break
            got = h.rows
            if len(got) >= n:
                break
            time.sleep(0.3)
        if len(got) < n:
            self.degraded(f"{key} from {src}", f"{n - len(got)} of {n} messages (seq {first}–"
                          f"{last}) were lost on the bus and are not in the recording either")
        else:
            log.warning("%s: %d messages (seq %d–%d) of %s on %s were lost on the bus; "
                        "recovered from the recording", self.name, n, first, last, src, key)
        if not got:
            return False
        self._front.extendleft(reversed([(k, p, item[2]) for k, p in got] + [item]))
        return True

    def reject(self, e: S.SchemaError) -> None:
        """Count a bad message and report it on ``pad/error/<actor>``; never raises. (A restart
        replaying its history counts the bad messages again but does not report them twice.)"""
        self.counters.rejected += 1
        if self.rebuild is not None and self._from_history:
            return
        try:
            self._errors.put(S.Rejection(key=e.key or "", claimed_schema=e.schema or "",
                                         field=e.field or "", problem=e.problem[:1000],
                                         count=self.counters.rejected))
        except Exception:  # reporting must not take the actor down
            log.exception("could not publish a rejection")
        if self.counters.rejected <= 10 or self.counters.rejected % 1000 == 0:
            log.warning("%s: rejected (%d so far): %s", self.name, self.counters.rejected, e)

    def degraded(self, what: str, problem: str, recovered: bool = False) -> None:
        """Say on ``pad/degraded/<actor>`` (and in the log) that the actor carries on without
        ``what``, or that it is back; never raises."""
        self.counters.degraded += 0 if recovered else 1
        try:
            if self._degraded is None:
                self._degraded = Publisher(self.session, keys.DEGRADED.format(actor=self.name),
                                           S.Degraded, self.name)
            self._degraded.put(S.Degraded(input=what, problem=problem[:1000],
                                          recovered=recovered))
        except Exception:  # reporting must not take the actor down
            log.exception("could not publish a degradation")
        log.warning("%s: %s: %s", self.name, what, problem)

    # --- publishing ----------------------------------------------------------------------------
    def publisher(self, key: str, schema: type, *, lossless: bool = True) -> Publisher:
        pub = Publisher(self.session, key, schema, self.name, lossless=lossless,
                        replaced=self._replaced, on_put=self._count_out)
        if self._own is not None:
            pub.suppress = self._own.pop(key, 0)
        self._pubs.append(pub)
        return pub

    def _on_cache(self, query) -> None:
        try:
            parts = H.cache_answer(self.name, [p for p in (self._errors, *self._pubs)
                                               if p.cache is not None],
                                   query.payload.to_bytes() if query.payload else b"")
        except H.HistoryError as e:
            query.reply_err(str(e).encode())
            return
        for part in parts:
            query.reply(query.key_expr, part)

    def _count_out(self) -> None:
        self.counters.msgs_out += 1

    # --- life cycle ----------------------------------------------------------------------------
    @property
    def sources_finished(self) -> bool:
        """The launcher's ``pad/control/finished`` is up — and this actor is not still
        replaying its history after a restart (its held-back work is not complete yet)."""
        return self._sources_finished and (self.rebuild is None or not self._holding)

    async def _ask_history(self) -> None:
        """A restart: fetch the recorded inputs and the predecessor's output counts."""
        rb = self.rebuild
        self._rebuild_t0 = time.monotonic()
        exprs = [k for k, tag in self._sub_tags if tag is not _RAW]
        try:
            h = await asyncio.get_running_loop().run_in_executor(
                None, H.ask, self.session, self.name, exprs, HISTORY_TIMEOUT_S)
        except H.HistoryError as e:
            log.error("%s: restart %d: %s; starting with empty state", self.name, self.restarts, e)
            h = None
        if h is None:
            log.warning("%s: restart %d: no recorder answered for the history; its state starts "
                        "empty and what was published while it was down is lost",
                        self.name, self.restarts)
            rb.state = "none"
            with self._hold_lock:
                self._holding = False
                held = list(self._held)
                self._held.clear()
            for item in held:   # nothing to replay: what came meanwhile is simply first
                self.inbox.push(item, "block")
            return
        tags = self._sub_tags
        for key, payload in h.rows:
            for expr, cb, schemas in self._replay_callbacks:
                if keys.glob_match(key, expr):
                    try:
                        cb(*S.decode(payload, key, schemas))
                    except S.SchemaError:
                        pass
            tag = next((t for e, t in tags if t is not _RAW and keys.glob_match(key, e)), None)
            if tag is None:
                continue
            self._replay.append((key, payload, tag))
            try:
                hdr = S.read_header(payload)
            except S.SchemaError:
                continue
            k = (key, hdr.src)
            self._replayed_seq[k] = max(hdr.seq, self._replayed_seq.get(k, -1))
        rb.outputs = sum(h.own.values())
        self._own = dict(h.own)
        for pub in self._pubs:
            pub.suppress = self._own.pop(pub.key, 0)
        rb.state = "replaying"
        if not self._sub_tags:   # a source: nothing to replay, only outputs to regenerate
            self._holding = False
            rb.state = "done"
        log.warning("%s: restart %d: rebuilding its state from %d recorded inputs (history "
                    "fetched in %.2f s); %d earlier outputs to regenerate unpublished",
                    self.name, self.restarts, len(self._replay), h.took_s, rb.outputs)

    def _rebuilt(self) -> None:
        rb = self.rebuild
        rb.state = "done"
        rb.took_s = time.monotonic() - self._rebuild_t0
        pending = sum(p.suppress for p in self._pubs) + sum((self._own or {}).values())
        log.warning("%s: restart %d: state rebuilt in %.2f s: %d recorded inputs replayed, %d "
                    "live ones held meanwhile; %d of %d earlier outputs regenerated so far",
                    self.name, self.restarts, rb.took_s, rb.replayed, rb.held,
                    rb.outputs - pending, rb.outputs)

    async def ready(self) -> None:
        """Announce that every subscription is declared (liveliness token ``pad/alive/<name>``);
        a restarted actor first fetches its history (see the module's docstring)."""
        if self.rebuild is not None and self.rebuild.state == "asking":
            await self._ask_history()
        if self._token is None:
            loop = asyncio.get_running_loop()

            def on_finished(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.PUT:
                    loop.call_soon_threadsafe(setattr, self, "_sources_finished", True)

            self._finished_sub = self.session.liveliness().declare_subscriber(
                keys.FINISHED, on_finished, history=True)
            self._token = self.session.liveliness().declare_token(keys.ALIVE.format(actor=self.name))
            self.state = "ready"

    async def started(self) -> bool:
        """Wait for the launcher's go; False if stopped first. ``--no-wait`` skips the wait."""
        await self.ready()
        if self._wait_for_start:
            await self._await_tokens(keys.STARTED)
        self.state = "running"
        return not self._stop.is_set()

    def models_ready(self) -> None:
        """Declare ``pad/models/<name>``: the models this actor learns before the task (the Lazy
        Susan templates) are in. Held until the actor stops."""
        if self._models_token is None:
            self._models_token = self.session.liveliness().declare_token(
                keys.MODELS.format(actor=self.name))

    async def wait_for_models(self, actors) -> bool:
        """Wait until each of ``actors`` has declared its models ready; False if stopped first.
        (Liveliness with history: a token declared before the wait counts.)"""
        want = {a for a in actors if a}
        if want:
            await self._await_tokens(keys.MODELS.format(actor="*"), want)
        return not self._stop.is_set()

    async def _await_tokens(self, key_expr: str, names: set[str] | None = None) -> None:
        """Until a liveliness token on ``key_expr`` is up (with ``names``: one for each name, the
        key's last segment) or the actor is stopped. History counts: tokens declared before."""
        loop = asyncio.get_running_loop()
        have: set[str] = set()
        got = asyncio.Event()

        def arrived(name: str) -> None:
            have.add(name)
            if names is None or names <= have:
                got.set()

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                loop.call_soon_threadsafe(arrived, str(sample.key_expr).rsplit("/", 1)[-1])

        sub = self.session.liveliness().declare_subscriber(key_expr, on_token, history=True)
        try:
            stop = asyncio.ensure_future(self._stop.wait())
            go = asyncio.ensure_future(got.wait())
            await asyncio.wait({stop, go}, return_when=asyncio.FIRST_COMPLETED)
            stop.cancel(), go.cancel()
        finally:
            sub.undeclare()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def request_stop(self) -> None:
        self._stop.set()

    async def sleep(self, seconds: float) -> bool:
        """Sleep unless asked to stop; True if the actor should carry on."""
        if seconds > 0:
            try:
                await asyncio.wait_for(self._stop.wait(), seconds)
            except asyncio.TimeoutError:
                pass
        else:
            await asyncio.sleep(0)
        return not self._stop.is_set()

    def status(self) -> S.Status:
        muted = sum(p.muted for p in self._pubs)
        rebuilding = self.rebuild is not None and self.rebuild.state in ("asking", "replaying")
        return S.Status(state="rebuilding" if rebuilding else self.state, actor=self.kind, pid=os.getpid(),
                        uptime_s=time.monotonic() - self._t0, msgs_in=self.counters.msgs_in,
                        msgs_out=self.counters.msgs_out, rejected=self.counters.rejected,
                        dropped=self.inbox.dropped, replaced=muted,
                        # a restart's replay and the live messages held meanwhile are queued too
                        queue_depth=len(self.inbox) + len(self._replay) + len(self._held),
                        queue_capacity=self.inbox.capacity, **self._rebuild_figures())

    def _rebuild_figures(self) -> dict:
        rb = self.rebuild
        if rb is None:
            return {}
        return {"rebuilt_s": rb.took_s if rb.state == "done" else -1.0,
                "caught_up_s": -1.0 if rb.caught_up_s is None else rb.caught_up_s}

    async def heartbeat(self) -> None:
        while not self._stop.is_set():
            self._status.put(self.status())
            rb = self.rebuild
            if (rb is not None and rb.caught_up_s is None and self._own is not None
                    and not any(p.suppress for p in self._pubs)
                    and not any(self._own.values())):
                rb.caught_up_s = time.monotonic() - self._rebuild_t0
                log.warning("%s: restart %d: caught up %.2f s after asking for its history: "
                            "all %d outputs of its predecessor regenerated, publishing on",
                            self.name, self.restarts, rb.caught_up_s, rb.outputs)
            await self.sleep(HEARTBEAT_S)

    def close(self) -> None:
        self.state = "stopped"
        try:
            self._status.put(self.status())
        except Exception:
            pass
        self.inbox.close()
        self._cache_q.undeclare()
        for s in self._subs:
            s.undeclare()
        for p in self._pubs:
            p.undeclare()
        for token in (self._token, self._models_token):
            if token is not None:
                token.undeclare()
        if self._finished_sub is not None:
            self._finished_sub.undeclare()
        self._replaced.undeclare()


async def in_sensor_time(node: Node, stream_of: dict[type, str], idle_s: float = 0.5
                         ) -> AsyncIterator[tuple[str, S.Header, Any]]:
    """``node.messages()`` with the messages of the schemas in ``stream_of`` (schema → stream
    name, ties broken in that order) released in sensor-time order (:mod:`pad.core.sync`), so
    an actor combining two streams — the body and the objects of the simulator's truth — sees
    them in the same order however the bus interleaved them. Each stream's times must be
    strictly increasing; a message whose time goes back is rejected. Other messages pass
    through as they come."""
    from pad.core.sync import SensorTimeMerge

    merge = SensorTimeMerge(tuple(stream_of.values()), inclusive=True)
    async for key, hdr, msg in node.messages(idle_s=idle_s):
        if key is None:
            if node.sources_finished:
                for item in merge.flush():
                    yield item
            continue
        stream = stream_of.get(type(msg))
        if stream is None:
            yield key, hdr, msg
            continue
        try:
            merge.push(stream, hdr.t_src, (key, hdr, msg))
        except ValueError as e:
            node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA))
            continue
        for item in merge.ready():
            yield item
    for item in merge.flush():
        yield item


RunFn = Callable[[Node, Any], Any]


async def serve(run: RunFn, cfg: Any, *, name: str, kind: str, bus: BusConfig,
                wait_for_start: bool = True, inbox_capacity: int = 4096,
                linger: bool = False) -> int:
    """Open the session, run the actor until it returns or a stop signal, then clean up.

    When ``run`` returns by itself, the session must not close at once: a Zenoh session that
    closes drops what its links still carry (measured: half of a source's last 1.2 MB never
    reached a slow recorder). With ``linger`` (the launcher passes it) the actor reports state
    'done' and keeps its session until it is told to stop, which the launcher does once the whole
    graph is quiescent — meanwhile what still arrives is decoded (bad messages rejected and
    counted) and dropped; without it, it waits :data:`LINGER_S` before closing.
    """
    session = open_session(bus)
    try:
        node = Node(session, name, kind, inbox_capacity=inbox_capacity,
                    wait_for_start=wait_for_start)
    except BaseException:
        session.close()
        raise
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, node.request_stop)
    beat = asyncio.ensure_future(node.heartbeat())
    task = asyncio.ensure_future(run(node, cfg))
    code = 0
    try:
        stop = asyncio.ensure_future(node._stop.wait())
        await asyncio.wait({task, stop}, return_when=asyncio.FIRST_COMPLETED)
        if not task.done():
            node.state = "stopping"
            done, _ = await asyncio.wait({task}, timeout=STOP_GRACE_S)
            if not done:
                log.warning("%s did not stop within %.0f s; cancelling", name, STOP_GRACE_S)
                task.cancel()
        stop.cancel()
        try:
            await task
        except asyncio.CancelledError:
            pass
        except Exception:
            log.exception("actor %s failed", name)
            code = 1
        if code == 0 and not node._stop.is_set():   # finished by itself
            node.state = "done"
            node._status.put(node.status())
            if linger:
                # done, but its session stays up until the graph stops: whatever still arrives
                # is decoded and dropped, so a bad message is rejected and counted as ever
                # (a flood outlasting the actor's work is not lost from the counts)
                while not node._stop.is_set():
                    node.pending()
                    await node.sleep(0.1)
            else:
                await node.sleep(LINGER_S)
    finally:
        node.request_stop()
        beat.cancel()
        node.close()
        session.close()
    return code
