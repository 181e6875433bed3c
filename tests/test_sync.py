"""core.sync: the sensor-time merge gives one order, however the bus interleaves the streams."""
import numpy as np
import pytest

from pad.core.sync import SensorTimeMerge


def _streams():
    skel = [("skeleton", t) for t in range(0, 3000, 50)]
    glove = [("glove", t) for t in range(0, 3000, 10)]
    det = [("objects", t) for t in range(0, 3000, 700)]
    return {"skeleton": skel, "glove": glove, "objects": det}


def _run(order, streams):
    m = SensorTimeMerge(("objects", "glove", "skeleton"))
    pos = {k: 0 for k in streams}
    out, last_det = [], -1
    for k in order:
        s, t = streams[k][pos[k]]
        pos[k] += 1
        if s == "objects":
            m.push(s, t, (s, t), order_t_ns=last_det + 1)
            last_det = t
        else:
            m.push(s, t, (s, t))
        out += m.ready()
    return out, out + m.flush()


def test_every_interleaving_gives_the_same_sequence():
    streams = _streams()
    labels = [k for k, v in streams.items() for _ in v]
    ref = None
    for seed in range(5):
        order = list(np.random.default_rng(seed).permutation(labels))
        _, everything = _run(order, streams)
        assert len(everything) == sum(map(len, streams.values()))
        if ref is None:
            ref = everything
        assert everything == ref
    # in time order; a frame comes after the scene that covers it (scene at T is applied
    # before the frames in (T_prev, T]) and after the glove sample of its own time
    i_frame = ref.index(("skeleton", 750))
    assert ref.index(("objects", 1400)) < i_frame < ref.index(("objects", 2100))
    assert ref.index(("glove", 750)) < i_frame


def test_held_until_every_stream_has_passed_and_fallback_after_max_wait():
    m = SensorTimeMerge(("glove", "skeleton"), max_wait_s=5.0)
    m.push("skeleton", 100, "s100", now=0.0)
    assert m.ready(now=1.0) == [] and len(m) == 1       # the glove has not reached t=100 yet
    m.push("glove", 90, "g90", now=1.0)
    assert m.ready(now=1.0) == []                        # another glove sample at 90 may come
    m.push("glove", 100, "g100", now=1.0)
    assert m.ready(now=1.0) == ["g90"]
    m.push("glove", 110, "g110", now=1.0)
    assert m.ready(now=1.0) == []                        # another frame at 100 may come
    m.push("skeleton", 150, "s150", now=1.0)
    assert m.ready(now=1.0) == ["g100", "s100"]          # same time: the glove sample first
    assert m.ready(now=6.5) == ["g110", "s150"]          # the glove went silent: released
    with pytest.raises(ValueError, match="backwards"):
        m.push("glove", 80, "g80")
    with pytest.raises(ValueError, match="not one of"):
        m.push("force", 200, "f")
