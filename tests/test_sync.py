"""core.sync: the sensor-time merge gives one order, however the bus interleaves the streams."""
import numpy as np
import pytest

from pad.core.sync import SensorTimeMerge


def _streams():
    skel = [("skeleton", t) for t in range(0, 3000, 50)]
    glove = [("glove", t) for t in range(0, 3000, 10)]
    det = [("objects", t) for t in range(0, 3000, 700)]
    return {"skeleton": skel, "glove": glove, "objects": det}


def _run(order, streams, closed: bool = True, inclusive: bool = False):
    """The action recognizer's use: a scene at T is ordered at T_prev + 1, its stream closed at
    its mark (``closed``; before session 27 it was not, and the frame at T waited)."""
    m = SensorTimeMerge(("objects", "glove", "skeleton"), inclusive=inclusive,
                        closed_at_mark=("objects",) if closed else ())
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
    # a stream closed at its mark releases sooner, in the same order; with ``inclusive`` too
    assert _run(order, streams, closed=False)[1] == ref
    assert _run(order, streams, inclusive=True)[1] == ref


def test_the_frame_at_a_scenes_own_time_comes_out_with_that_scene():
    """A frame at exactly T is covered by the scene at T: once that scene and the glove past T
    are in, it is out — not held for the next scan, a scan period and a recognition later."""
    streams = {"skeleton": [("skeleton", 650), ("skeleton", 700), ("skeleton", 750)],
               "glove": [("glove", t) for t in range(0, 760, 10)],
               "objects": [("objects", 0), ("objects", 700)]}
    order = ["glove"] * 76 + ["skeleton"] * 3 + ["objects"] * 2
    released, _ = _run(order, streams)
    assert ("skeleton", 700) in released and ("skeleton", 750) not in released
    held, _ = _run(order, streams, closed=False)  # strictly before T: held for the next scan
    assert ("skeleton", 650) in held and ("skeleton", 700) not in held


def test_a_closed_stream_is_not_ahead_of_a_stream_at_its_mark():
    """A scene at T that comes late, at the end of the sources, is not a stream past the last
    frame at T: the frames' stream has not gone silent (a recognizer catching up)."""
    m = SensorTimeMerge(("objects", "skeleton"), silent_after_s=2.0,
                        may_fall_silent=("skeleton",), closed_at_mark=("objects",))
    m.push("objects", 0, "o0", order_t_ns=-1, now=0.0)
    m.push("skeleton", 1000, "s1000", now=0.1)
    assert m.ready(now=0.1) == ["o0"]
    m.push("objects", 1000, "o1000", order_t_ns=1, now=20.0)     # 20 s late
    assert m.ready(now=20.0) == ["o1000"] and m.silent == set() and m.changes == []
    assert m.flush() == ["s1000"]
    with pytest.raises(ValueError, match="closed_at_mark: glove not among the streams"):
        SensorTimeMerge(("objects",), closed_at_mark=("glove",))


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


def test_a_silent_stream_is_not_waited_for_and_is_reported_and_rejoins():
    """A sensor that dies: after ``silent_after_s`` of wall time without it while the others
    send, the merge stops holding them for it (and says so once); when it sends again it is
    waited for again."""
    m = SensorTimeMerge(("glove", "skeleton"), silent_after_s=2.0)
    m.push("glove", 0, "g0", now=0.0)
    m.push("skeleton", 5, "s0", now=0.0)
    assert m.ready(now=0.5) == []       # the glove may still send another at t = 0
    out = []
    for k in range(1, 40):          # skeleton goes on at 10 Hz; the glove is gone
        m.push("skeleton", 5 + k * 100, f"s{k}", now=0.1 * k)
        out += m.ready(now=0.1 * k)
        if k == 20:                 # within 2 s: still held for the glove
            assert out == [] and not m.silent
    assert m.silent == {"glove"} and m.changes == [("glove", True)]
    assert out == ["g0"] + [f"s{k}" for k in range(39)]   # all but the newest (it may have a twin)
    m.changes.clear()
    m.push("glove", 10_000, "g1", now=4.0)      # back: waited for again
    assert m.silent == set() and m.changes == [("glove", False)]
    m.push("skeleton", 4005, "s40", now=4.0)
    assert m.ready(now=4.0) == ["s39"]


def test_no_stream_turns_silent_when_all_have_stopped():
    m = SensorTimeMerge(("glove", "skeleton"), silent_after_s=2.0)
    m.push("glove", 0, "g0", now=0.0)
    m.push("skeleton", 5, "s0", now=0.0)
    m.ready(now=100.0)
    assert not m.silent and m.changes == []


def test_streams_that_ended_ahead_are_not_silent_while_a_slow_one_catches_up():
    """At full speed the sensors finish long before the object recognizer: its late detections
    are not evidence that the body streams died."""
    m = SensorTimeMerge(("objects", "skeleton"), silent_after_s=2.0)
    for k in range(50):
        m.push("skeleton", k * 100, f"s{k}", now=0.01 * k)
    for k in range(10):                       # objects, behind in sensor time, for 20 s more
        m.push("objects", k * 500, f"o{k}", now=1.0 + 2.0 * k)
        m.ready(now=1.0 + 2.0 * k)
    assert not m.silent and m.changes == []


def test_a_slow_upstream_stream_can_be_exempt_from_the_silence_rule():
    m = SensorTimeMerge(("objects", "skeleton"), silent_after_s=2.0, may_fall_silent=("skeleton",))
    m.push("objects", 0, "o0", now=0.0)
    for k in range(50):
        m.push("skeleton", 100 + k * 100, f"s{k}", now=0.1 * k)
        assert m.ready(now=0.1 * k) == []     # held for the objects, however long they take
    assert not m.silent
