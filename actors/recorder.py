"""recorder: writes everything on the bus to one ``.rrd`` (raw payloads + visuals).

Keys in: ``key`` (default ``pad/**``), raw. Out: the file ``out``.
Flushes every ``flush_s`` seconds (≤ 0.5 s) and on stop; see :mod:`pad.recording`. Restarted by
the launcher after a crash or a kill, it first copies what its predecessor flushed into the new
file (messages published while no recorder ran are not on the bus to be had).

It answers ``pad/history/<actor>`` (:mod:`pad.bus.history`): a restarted actor's recorded inputs
and earlier output counts, read back from the file after recording everything that arrived
before the query (so nothing published before the actor subscribed again is missed).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pad import schemas as S
from pad.bus import history as H
from pad.bus import keys
from pad.recording import RecordingError, RrdWriter, read_raw

from .runtime import Node, log


@dataclass(frozen=True)
class Config:
    out: str = "pad-out/recording.rrd"
    key: str = "pad/**"
    flush_s: float = 0.25   # [s] flush interval
    recording_id: str = ""  # Rerun recording id ("" = random)

    def __post_init__(self):
        if not 0 < self.flush_s <= 0.5:
            raise ValueError(f"flush_s must be in (0, 0.5] s, got {self.flush_s}")


async def run(node: Node, cfg: Config) -> None:
    node.subscribe(cfg.key, raw=True)
    queries = node.queries(keys.HISTORY_ALL)
    # a restarted recorder resumes the file its killed predecessor flushed, not overwrite it
    earlier = _earlier_part(cfg.out) if node.restarts else []
    writer = RrdWriter(cfg.out, cfg.recording_id or None)
    for row in earlier:
        writer.add(row.key, row.payload, row.recv_ns)
    if earlier:
        writer.flush()
        Path(cfg.out).with_suffix(".killed.rrd").unlink(missing_ok=True)
        log.warning("recorder: restart %d resumed %d messages of the killed recording %s",
                    node.restarts, len(earlier), cfg.out)
    await node.ready()
    next_flush = time.monotonic() + cfg.flush_s
    try:
        async for key, _hdr, payload in node.messages(idle_s=cfg.flush_s):
            if key is not None:
                writer.add(key, payload, node.last_arrival_ns)
            while not queries.empty():
                _answer(queries.get_nowait(), node, writer, cfg.out)
                next_flush = time.monotonic() + cfg.flush_s
            if time.monotonic() >= next_flush:
                writer.flush()
                next_flush = time.monotonic() + cfg.flush_s
    finally:
        writer.close()


def _answer(query, node: Node, writer: RrdWriter, out: str) -> None:
    """One history query: record what has arrived, flush, read the file back, reply."""
    t0 = time.monotonic()
    try:
        exprs, src = H.parse_request(query.payload.to_bytes() if query.payload else b"")
    except H.HistoryError as e:
        query.reply_err(str(e).encode())
        return
    for key, _hdr, payload in node.drain():   # what came before the query is in the answer
        writer.add(key, payload, node.last_arrival_ns)
    writer.flush()
    try:
        gap = H.parse_gap(query.payload.to_bytes() if query.payload else b"")
        rows = read_raw(out)
        h = H.select_gap(rows, gap, _src_of) if gap else H.select(rows, exprs, src, _src_of)
    except (RecordingError, H.HistoryError) as e:
        query.reply_err(str(e).encode())
        return
    size = 0
    for part in H.reply_parts(h):
        query.reply(query.key_expr, part)
        size += len(part)
    if gap:
        log.warning("recorder: sent %s %d of the messages %d-%d of %s on %s it lost, in %.2f s",
                    src, len(h.rows), gap[2], gap[3], gap[1], gap[0], time.monotonic() - t0)
        return
    log.warning("recorder: sent %s its history: %d messages (%.1f MB) on %s, %d of its own "
                "outputs, in %.2f s", src, len(h.rows), size / 1e6, ", ".join(exprs) or "no key",
                sum(h.own.values()), time.monotonic() - t0)


def _src_of(payload: bytes) -> str | None:
    try:
        return S.read_header(payload).src
    except S.SchemaError:
        return None


def _earlier_part(out: str) -> list:
    """The rows a killed recorder left in ``out`` (readable up to its last flush); the file is
    moved to ``*.killed.rrd`` while they are copied and kept there if it cannot be read."""
    path = Path(out)
    if not path.is_file():
        return []
    aside = path.with_suffix(".killed.rrd")
    path.replace(aside)
    try:
        return read_raw(aside)
    except RecordingError as e:
        log.warning("recorder: the killed recording is kept as %s: %s", aside, e)
        return []
