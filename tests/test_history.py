"""The recorder's history for restarted actors (bus.history): pure functions on rows."""
from dataclasses import dataclass

import numpy as np
import pytest

from pad import schemas as S
from pad.bus import history as H


@dataclass
class Row:
    key: str
    payload: bytes


def _tick(src: str, seq: int) -> bytes:
    return S.encode(S.Tick(n=seq, values=np.zeros(16)), src=src, seq=seq, t_src=seq + 1,
                    t_pub=seq + 1)


def _src_of(payload):
    try:
        return S.read_header(payload).src
    except S.SchemaError:
        return None


def test_select_keeps_the_subscribed_keys_in_order_and_counts_the_actors_own_outputs():
    rows = [Row("pad/test/tick", _tick("ticker", 0)), Row("pad/test/echo", _tick("relay", 0)),
            Row("pad/status/relay", _tick("relay", 0)), Row("pad/test/tick", b"\x00junk"),
            Row("pad/test/tick", _tick("ticker", 1)), Row("pad/test/echo", _tick("relay", 1)),
            Row("pad/other", _tick("ticker", 2))]
    h = H.select(rows, ["pad/test/tick"], "relay", _src_of)
    assert h.rows == [(r.key, r.payload) for r in (rows[0], rows[3], rows[4])]  # junk kept
    assert h.own == {"pad/test/echo": 2}     # its heartbeat is the runtime's, not an output
    assert H.select(rows, ["pad/test/**"], "nobody", _src_of).own == {}
    assert len(H.select(rows, ["pad/test/**"], "x", _src_of).rows) == 5


def test_an_answer_splits_into_parts_and_reassembles_in_any_order(monkeypatch):
    monkeypatch.setattr(H, "PART_BYTES", 600)
    rows = [Row("pad/test/tick", _tick("ticker", i)) for i in range(30)]
    h = H.select(rows, ["pad/test/tick"], "relay", _src_of)
    h.own = {"pad/test/echo": 7}
    parts = list(H.reply_parts(h))
    assert len(parts) > 5
    back = H.parse_replies(reversed(parts))
    assert back.rows == h.rows and back.own == h.own
    with pytest.raises(H.HistoryError, match="incomplete: .* of"):
        H.parse_replies(parts[1:])
    empty = list(H.reply_parts(H.History()))
    assert len(empty) == 1 and H.parse_replies(empty).rows == []


def test_bad_requests_and_replies_say_what_is_wrong():
    assert H.parse_request(H.request(["pad/a/**"], "x")) == (["pad/a/**"], "x")
    with pytest.raises(H.HistoryError, match="not msgpack"):
        H.parse_request(b"\xc1")
    with pytest.raises(H.HistoryError, match="'src'"):
        H.parse_request(H.request(["a"], "x").replace(b"src", b"srd"))
    with pytest.raises(H.HistoryError, match="does not parse"):
        H.parse_replies([b"\x93\x01"])
    with pytest.raises(H.HistoryError, match="no history reply"):
        H.parse_replies([])


def test_a_gap_in_a_lossless_stream_is_filled_from_the_recording_before_the_next_message(
        monkeypatch):
    """Node: ticks 0, 1, 4 arrive (2 and 3 lost on the bus); the recorder has them, so the
    actor sees 0, 1, 2, 3, 4; a gap the recorder cannot fill is reported once as degraded; a
    sequence number seen already is a repeat and dropped."""
    import asyncio

    from pad.actors.runtime import Node
    from pad.bus import BusConfig, open_session

    asked = []

    def fake_ask(session, actor, exprs, timeout_s=60.0, gap=None, retry_s=0.0):
        asked.append(gap)
        key, src, first, last = gap
        have = [s for s in range(first, last + 1) if s < 10]
        return H.History(rows=[(key, _tick(src, s)) for s in have])

    monkeypatch.setattr(H, "ask", fake_ask)

    async def main():
        session = open_session(BusConfig("peer"))
        try:
            node = Node(session, "witness", "counter")
            node.subscribe("pad/test/tick", S.Tick)
            for seq in (0, 1, 4, 12, 12, 3):   # 12 and 3 again: repeats, dropped
                node.inbox.push(("pad/test/tick", _tick("ticker", seq), (S.Tick,)))
            got = [h.seq for _k, h, _m in node.drain()]
            assert node.counters.repeats == 2
            return got, node.counters.degraded
        finally:
            session.close()

    seqs, degraded = asyncio.run(main())
    assert seqs == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12]
    assert asked == [("pad/test/tick", "ticker", 2, 3), ("pad/test/tick", "ticker", 5, 11),
                     ("pad/test/tick", "ticker", 5, 11), ("pad/test/tick", "ticker", 5, 11)]
    assert degraded == 1   # 10 and 11 are nowhere


def test_a_restarts_outputs_recorded_once_when_its_predecessors_last_come_after_the_answer():
    """RestartRepeats: the relay was told it had published 10 echoes; its predecessor's echoes
    10–12 reach the recorder after the answer, and so do its own 10–15: each once. Another
    source, heartbeats and an actor that counted from 0 again (no answer in time) are kept."""
    r = H.RestartRepeats()
    assert not r
    r.watch("relay", {"pad/test/echo": 10})
    assert r
    late = [r.repeat("pad/test/echo", "relay", s) for s in (10, 11, 12)]
    restart = [r.repeat("pad/test/echo", "relay", s) for s in range(10, 16)]
    assert late == [False] * 3
    assert restart == [True, True, True, False, False, False]
    # the other order: the restart's copies first, then the predecessor's late ones
    r.watch("relay", {"pad/test/echo": 20})
    assert [r.repeat("pad/test/echo", "relay", s) for s in (20, 21, 20, 21, 22)] == [
        False, False, True, True, False]
    assert not r.repeat("pad/test/echo", "ticker", 3)            # not a restarted source
    assert not r.repeat("pad/test/echo", None, 3)                # no readable header
    assert not any(r.repeat("pad/status/relay", "relay", 0) for _ in range(3))   # runtime key
    # a key it had not published on before: numbered from 0, repeats still caught
    assert [r.repeat("pad/test/other", "relay", s) for s in (0, 1, 0)] == [False, False, True]
    # the predecessor's late copies with a hole (11 lost): the restart's 11 fills it
    r.watch("relay", {"pad/test/echo": 10})
    assert [r.repeat("pad/test/echo", "relay", s) for s in (10, 12, 10, 11, 12, 13, 11)] == [
        False, False, True, False, True, False, True]
    # counted from 0 again (it started empty): new data, never dropped
    r.watch("relay", {"pad/test/echo": 10})
    assert [r.repeat("pad/test/echo", "relay", s) for s in (10, 11, 0, 1, 10, 11, 12)] == [
        False] * 7


def test_with_no_recorder_a_live_source_that_restarted_and_counts_from_0_again_is_taken(
        monkeypatch):
    """Node in a graph with no recorder (PAD_HISTORY=0): nothing regenerates a restart's
    outputs. Ticks 0–4, then 0–2 again later in sensor time, are a live source restarted empty:
    all eight are taken. Sent again at their first times (a seeded source started over), the
    second 0–2 are dropped, and so they are with a recorder (the default) whatever the time."""
    import asyncio

    from pad.actors.runtime import Node
    from pad.bus import BusConfig, open_session

    def tick(seq, t):
        return S.encode(S.Tick(n=seq, values=np.zeros(16)), src="ticker", seq=seq, t_src=t,
                        t_pub=t)

    async def main(again_at):
        session = open_session(BusConfig("peer"))
        try:
            node = Node(session, "witness", "counter")
            node.subscribe("pad/test/tick", S.Tick)
            sent = [tick(i, 1 + i) for i in range(5)] + [tick(i, again_at + i) for i in range(3)]
            for payload in sent:
                node.inbox.push(("pad/test/tick", payload, (S.Tick,)))
            return [h.seq for _k, h, _m in node.drain()], node.counters.repeats
        finally:
            session.close()

    monkeypatch.delenv("PAD_HISTORY", raising=False)
    assert asyncio.run(main(100)) == ([0, 1, 2, 3, 4], 3)
    monkeypatch.setenv("PAD_HISTORY", "0")
    assert asyncio.run(main(100)) == ([0, 1, 2, 3, 4, 0, 1, 2], 0)
    assert asyncio.run(main(1)) == ([0, 1, 2, 3, 4], 3)
