"""Actors on scripted inputs (FakeNode), no bus: relay and counter behave, bad input is rejected."""
import numpy as np

from pad import schemas as S
from pad.actors import counter, relay
from pad.testing import run_actor


def ticks(n):
    return [("pad/test/tick", S.Tick(n=i, values=np.full(16, float(i)))) for i in range(n)]


def test_relay_republishes_valid_messages_and_rejects_bad_ones():
    inputs = ticks(3) + [("pad/test/tick", b"\x00garbage")] + ticks(2)
    node = run_actor(relay.run, relay.Config(), inputs)
    out = node.outputs["pad/test/echo"]
    assert [m.n for _, m in out] == [0, 1, 2, 0, 1]
    assert [h.seq for h, _ in out] == [0, 1, 2, 3, 4]
    assert out[0][0].t_src == 0  # the source's sensor time is kept
    assert len(node.rejections) == 1 and node.rejections[0].key == "pad/test/tick"


def test_counter_finds_gaps(tmp_path):
    inputs = [("pad/test/tick", S.encode(m, src="src", seq=seq, t_src=0, t_pub=0))
              for seq, (_, m) in zip([0, 1, 3, 4], ticks(4))]
    out = tmp_path / "c.json"
    run_actor(counter.run, counter.Config(key="pad/test/**", out=str(out)), inputs)
    import json
    stats = json.loads(out.read_text())["streams"]["pad/test/tick src"]
    assert stats["received"] == 4 and stats["gaps"] == 1
