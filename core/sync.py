"""Sensor-time alignment of several streams: a watermark merge.

The action recognizer combines the skeleton (20–30 Hz), the glove and the force sensors (100 Hz)
and the object detections (one per scene cloud, seconds late). The bus delivers each stream in
order, but interleaves the streams as it happens to: taking "the latest glove sample" when a
skeleton frame arrives would make the result depend on that interleaving, and a replayed
recording would not recompile the same script. :class:`SensorTimeMerge` instead releases every
message in sensor-time order, once every stream has reached its time — the watermark of stream
processors (Flink, Beam), or ROS ``message_filters`` with exact ordering. Written here because
none of the libraries PAD uses does it for in-process items; it is twenty lines.

An object detection of the scene at time T describes the objects for the frames since the
previous scan: it is ordered just after the previous scan's time (so the frames in (T_prev, T]
meet it), and moves its stream's watermark to T. The stream is *closed at its mark*
(``closed_at_mark``): its next item is ordered at T + 1, so nothing of it can still come at T,
and the frame at exactly T is released with its own scene (held strictly before the mark, it
waited for the next scan: a scan period and that scan's recognition later, one frame in every
scan period). Only when items come out changes, not their order.
"""
from __future__ import annotations

import heapq
from typing import Any, Sequence


class SensorTimeMerge:
    """Items of ``streams`` pushed in per-stream time order come out in global time order.

    ``push(stream, t_ns, item, order_t_ns=None, now=0.0)``: ``t_ns`` moves the stream's
    watermark; the item is ordered at ``order_t_ns`` (default ``t_ns``), ties broken by the
    stream's position in ``streams`` and then by arrival. ``ready(now)`` pops what every stream
    has passed (strictly; or reached, with ``inclusive``, and for the ``closed_at_mark``
    streams, whose next item is always ordered after their mark) — and, as a liveness
    fallback, items held longer than ``max_wait_s`` of wall time. A stream silent for
    ``silent_after_s`` of wall time while another still sends (a sensor that died) is left out
    of the watermark until it sends again; ``silent`` names those, ``changes`` lists each
    (stream, silent?) event for the caller to report. ``flush()`` pops everything (the streams
    have ended).
    """

    def __init__(self, streams: Sequence[str], max_wait_s: float = float("inf"),
                 inclusive: bool = False, silent_after_s: float = float("inf"),
                 may_fall_silent: Sequence[str] | None = None,
                 closed_at_mark: Sequence[str] = ()):
        if not streams:
            raise ValueError("streams: at least one stream to merge")
        self.streams = tuple(streams)
        unknown = sorted(set(closed_at_mark) - set(self.streams))
        if unknown:
            raise ValueError(f"closed_at_mark: {', '.join(unknown)} not among the streams")
        # streams that have passed their mark itself: each item is ordered before its own time
        # (a scene at T at the previous scene's time + 1), so the next comes after the mark
        self.closed_at_mark = frozenset(closed_at_mark)
        self._rank = {s: i for i, s in enumerate(self.streams)}
        self._mark = {s: -(1 << 62) for s in self.streams}
        self._heap: list[tuple[int, int, int, float, Any]] = []
        self._n = 0
        self.max_wait_s = max_wait_s
        # inclusive: release items *at* the watermark too — right when every stream's times
        # are strictly increasing (no second item at the same time can come), and items are
        # ordered at their own time
        self.inclusive = inclusive
        # a stream that sends nothing for silent_after_s of wall time while another does is
        # silent: left out of the watermark (the others are not held for it) until it sends
        # again; one never heard from gets three times as long (the start can be slow)
        self.silent_after_s = silent_after_s
        # the streams the rule applies to (default all): a slow upstream computation is not a
        # dead sensor, and waiting for it is what keeps the merge deterministic
        self.may_fall_silent = set(self.streams if may_fall_silent is None else may_fall_silent)
        self._last_wall: dict[str, float | None] = {s: None for s in self.streams}
        self._first_wall: float | None = None
        self.silent: set[str] = set()
        self.changes: list[tuple[str, bool]] = []   # (stream, now silent?) since last taken

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, stream: str, t_ns: int, item: Any, order_t_ns: int | None = None,
             now: float = 0.0) -> None:
        if stream not in self._rank:
            raise ValueError(f"stream {stream!r} is not one of {', '.join(self.streams)}")
        if t_ns < self._mark[stream]:
            raise ValueError(f"stream {stream!r}: time went backwards ({t_ns} after "
                             f"{self._mark[stream]} ns)")
        if self.inclusive and t_ns == self._mark[stream]:
            raise ValueError(f"stream {stream!r}: time did not advance ({t_ns} ns twice)")
        self._mark[stream] = t_ns
        self._last_wall[stream] = now
        self._first_wall = now if self._first_wall is None else self._first_wall
        if stream in self.silent:
            self.silent.discard(stream)
            self.changes.append((stream, False))
        key = t_ns if order_t_ns is None else order_t_ns
        heapq.heappush(self._heap, (key, self._rank[stream], self._n, now, item))
        self._n += 1

    def _release_before(self) -> int:
        """[ns] Items ordered before this can come out: every stream but the silent ones has
        passed it — strictly before its mark, or up to the mark itself with ``inclusive`` or
        for a ``closed_at_mark`` stream."""
        live = [m + (self.inclusive or s in self.closed_at_mark)
                for s, m in self._mark.items() if s not in self.silent]
        return min(live) if live else max(self._mark.values()) + self.inclusive

    def _find_silent(self, now: float) -> None:
        """A stream is silent when a stream already past it in sensor time sent within the
        last ``silent_after_s`` and it did not (a sensor that died while the others go on) —
        not when it is ahead and only a slower one still sends (the sources have ended and a
        recognizer is catching up)."""
        if self.silent_after_s == float("inf") or self._first_wall is None:
            return
        for s, t in self._last_wall.items():
            if s in self.silent or s not in self.may_fall_silent:
                continue
            ahead = [self._last_wall[o] for o in self.streams
                     if o != s and self._mark[o] > self._mark[s]
                     and self._last_wall[o] is not None]
            if not ahead or now - max(ahead) >= self.silent_after_s:
                continue   # nobody past it is still sending
            since = t if t is not None else self._first_wall
            limit = self.silent_after_s if t is not None else 3 * self.silent_after_s
            if max(ahead) - since > limit:
                self.silent.add(s)
                self.changes.append((s, True))

    def ready(self, now: float = 0.0) -> list[Any]:
        self._find_silent(now)
        w, out, h = self._release_before(), [], self._heap
        # strictly before the watermark: a stream may still send another item at exactly it
        while h and (h[0][0] < w or now - h[0][3] > self.max_wait_s):
            out.append(heapq.heappop(h)[4])
        return out

    def flush(self) -> list[Any]:
        h, out = self._heap, []
        while h:
            out.append(heapq.heappop(h)[4])
        return out
