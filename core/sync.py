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
meet it), and moves its stream's watermark to T.
"""
from __future__ import annotations

import heapq
from typing import Any, Sequence


class SensorTimeMerge:
    """Items of ``streams`` pushed in per-stream time order come out in global time order.

    ``push(stream, t_ns, item, order_t_ns=None, now=0.0)``: ``t_ns`` moves the stream's
    watermark; the item is ordered at ``order_t_ns`` (default ``t_ns``), ties broken by the
    stream's position in ``streams`` and then by arrival. ``ready(now)`` pops what every stream
    has passed (strictly; or reached, with ``inclusive``) — and, as a liveness fallback, items held longer than ``max_wait_s`` of wall time
    (a stream that stopped). ``flush()`` pops everything (the streams have ended).
    """

    def __init__(self, streams: Sequence[str], max_wait_s: float = float("inf"),
                 inclusive: bool = False):
        if not streams:
            raise ValueError("streams: at least one stream to merge")
        self.streams = tuple(streams)
        self._rank = {s: i for i, s in enumerate(self.streams)}
        self._mark = {s: -(1 << 62) for s in self.streams}
        self._heap: list[tuple[int, int, int, float, Any]] = []
        self._n = 0
        self.max_wait_s = max_wait_s
        # inclusive: release items *at* the watermark too — right when every stream's times
        # are strictly increasing (no second item at the same time can come), and items are
        # ordered at their own time
        self.inclusive = inclusive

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
        key = t_ns if order_t_ns is None else order_t_ns
        heapq.heappush(self._heap, (key, self._rank[stream], self._n, now, item))
        self._n += 1

    def watermark(self) -> int:
        """The time every stream has reached [ns]."""
        return min(self._mark.values())

    def ready(self, now: float = 0.0) -> list[Any]:
        w, out, h = self.watermark(), [], self._heap
        # strictly before the watermark: a stream may still send another item at exactly w
        while h and (h[0][0] < w or (self.inclusive and h[0][0] == w)
                     or now - h[0][3] > self.max_wait_s):
            out.append(heapq.heappop(h)[4])
        return out

    def flush(self) -> list[Any]:
        h, out = self._heap, []
        while h:
            out.append(heapq.heappop(h)[4])
        return out
