"""recorder: writes everything on the bus to one ``.rrd`` (raw payloads + visuals).

Keys in: ``key`` (default ``pad/**``), raw. Out: the file ``out``.
Flushes every ``flush_s`` seconds (≤ 0.5 s) and on stop; see :mod:`pad.recording`. Restarted by
the launcher after a crash or a kill, it first copies what its predecessor flushed into the new
file (messages published while no recorder ran are not on the bus to be had).

It answers ``pad/history/<actor>`` (:mod:`pad.bus.history`): a restarted actor's recorded inputs
and earlier output counts, read back from the file after recording everything that arrived
before the query (so nothing published before the actor subscribed again is missed). What the
killed predecessor sent last can still arrive after the answer, beside the restart's copy of it:
that actor's outputs are then recorded once (:class:`pad.bus.history.RestartRepeats`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pad import schemas as S
from pad.bus import history as H
from pad.bus import keys
from pad.bus.session import CACHE_S
from pad.recording import RecordingError, RrdWriter, read_raw

from .runtime import Node, log

SETTLE_S = 0.5   # [s] a restart's history waits this long for its predecessor's last messages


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
    node.keep_stops_graceful()   # a stop in a restart's resume must not leave the file half-done
    node.subscribe(cfg.key, raw=True)
    queries = node.queries(keys.HISTORY_ALL)
    # a restarted recorder resumes the file its killed predecessor flushed, not overwrite it
    earlier = _earlier_part(cfg.out) if node.restarts else []
    writer = RrdWriter(cfg.out, cfg.recording_id or None)
    for row in earlier:
        writer.add(row.key, row.payload, row.recv_ns)
    # what was published after the last flushed message of each source, from the actors' caches
    seen = _fetch_missed(node, earlier, writer) if node.restarts else {}
    if earlier:
        writer.flush()
        Path(cfg.out).with_suffix(".killed.rrd").unlink(missing_ok=True)
        log.warning("recorder: restart %d resumed %d messages of the killed recording %s",
                    node.restarts, len(earlier), cfg.out)
    await node.ready()
    next_flush = time.monotonic() + cfg.flush_s
    forget_at = time.monotonic() + 2 * CACHE_S   # no live copy of a cached message comes later

    repeats = H.RestartRepeats()   # the sources answered a restart's history

    def record(key: str, payload: bytes) -> None:
        hdr = _header_of(payload) if seen or repeats else None   # read once, only when needed
        if hdr is not None:
            last = seen.get((key, hdr.src))
            if last is not None and hdr.seq <= last:   # a live copy of one the caches gave
                return
            if repeats.repeat(key, hdr.src, hdr.seq):   # a restart's output recorded already
                node.counters.repeats += 1
                if node.counters.repeats <= 10:
                    log.warning("recorder: %s seq %d from %s is recorded already (its killed "
                                "predecessor's copy and its restart's): not recorded again",
                                key, hdr.seq, hdr.src)
                return
        writer.add(key, payload, node.last_arrival_ns)

    try:
        async for key, _hdr, payload in node.messages(idle_s=cfg.flush_s):
            if key is not None:
                record(key, payload)
            if seen and time.monotonic() > forget_at:
                seen.clear()
            while not queries.empty():
                _answer(queries.get_nowait(), node, record, writer, cfg.out, repeats)
                next_flush = time.monotonic() + cfg.flush_s
            if time.monotonic() >= next_flush:
                writer.flush()
                next_flush = time.monotonic() + cfg.flush_s
    finally:
        writer.close()


def _answer(query, node: Node, record, writer: RrdWriter, out: str,
            repeats: H.RestartRepeats) -> None:
    """One history query: record what has arrived, flush, read the file back, reply; after a
    restart's answer, that actor's outputs are watched for the ones recorded twice."""
    t0 = time.monotonic()
    request = query.payload.to_bytes() if query.payload else b""
    try:
        exprs, src = H.parse_request(request)
        gap = H.parse_gap(request)
    except H.HistoryError as e:
        query.reply_err(str(e).encode())
        return
    for key, _hdr, payload in node.drain():   # what came before the query is in the answer
        record(key, payload)
    if gap is None:   # a restart: what its killed predecessor sent last may still be on its way
        time.sleep(SETTLE_S)
        for key, _hdr, payload in node.drain():
            record(key, payload)
    writer.flush()
    try:
        rows = read_raw(out)
        h = H.select_gap(rows, gap, _src_of) if gap else H.select(rows, exprs, src, _src_of)
    except (RecordingError, H.HistoryError) as e:
        query.reply_err(str(e).encode())
        return
    if not gap:   # before the reply: everything recorded after it is compared
        repeats.watch(src, h.own)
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


def _fetch_missed(node: Node, earlier: list, writer: RrdWriter) -> dict:
    """A restarted recorder: ask every actor's cache (bus.history) for what it published after
    the last message of it the killed recording holds, and record those (in publication order)
    before anything live. → (key, source) → the last sequence number recovered, so that the
    same messages arriving live as well are not recorded twice."""
    after: dict[str, dict[str, int]] = {}
    for r in earlier:
        src = _src_of(r.payload)
        if src is not None and r.seq >= 0:
            after.setdefault(src, {})[r.key] = max(r.seq, after.get(src, {}).get(r.key, -1))
    t0 = time.monotonic()
    try:
        missed = H.ask_caches(node.session, after)
    except H.HistoryError as e:
        log.error("recorder: the actors' caches could not be read: %s", e)
        return {}
    rows = []
    for src, got in missed.items():
        for key, payload in got:
            hdr = S.read_header(payload)
            rows.append((hdr.t_pub, key, payload, src, hdr.seq))
    rows.sort(key=lambda r: r[0])
    seen: dict[tuple[str, str], int] = {}
    now = time.time_ns()
    for _t, key, payload, src, seq in rows:
        writer.add(key, payload, now)
        seen[(key, src)] = max(seq, seen.get((key, src), -1))
    log.warning("recorder: restart %d recovered %d messages published while no recorder ran "
                "from %d actors' caches in %.2f s", node.restarts, len(rows), len(missed),
                time.monotonic() - t0)
    return seen


def _header_of(payload: bytes) -> S.Header | None:
    try:
        return S.read_header(payload)
    except S.SchemaError:
        return None


def _src_of(payload: bytes) -> str | None:
    hdr = _header_of(payload)
    return None if hdr is None else hdr.src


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
