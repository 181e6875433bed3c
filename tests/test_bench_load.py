"""``pad bench load``'s measure: each stage's latency from a recording's rows."""
from types import SimpleNamespace as R

import numpy as np

from pad.bench.load import stage_latencies


def test_stage_latency_pairs_each_result_with_its_sensor_message():
    s = 1_000_000_000
    rows = [R(key="pad/sensor/skeleton", t_src=1, t_pub=10 * s, recv_ns=10 * s + 5),
            R(key="pad/sensor/skeleton", t_src=2, t_pub=11 * s, recv_ns=11 * s + 5),
            R(key="pad/recog/low", t_src=1, t_pub=10 * s + s // 10, recv_ns=10 * s + s // 5),
            R(key="pad/recog/low", t_src=2, t_pub=13 * s, recv_ns=13 * s),
            R(key="pad/recog/low", t_src=9, t_pub=14 * s, recv_ns=14 * s)]   # no sensor frame
    lat = stage_latencies(rows)
    assert np.allclose(lat["actions (Kinect frame → pad/recog/low)"], [0.1, 2.0])
    assert len(lat["objects (scene cloud → pad/recog/objects)"]) == 0
    assert np.allclose(lat["recorder (publication → recorded)"], [5e-9, 5e-9, 0.1, 0, 0])


def test_steady_state_keeps_the_second_half_of_the_demonstration():
    s = 1_000_000_000
    rows = [R(key="pad/sensor/skeleton", t_src=k, t_pub=k * s, recv_ns=k * s) for k in range(10)]
    rows += [R(key="pad/recog/low", t_src=k, t_pub=k * s + (10 - k) * s, recv_ns=k * s + 1)
             for k in range(10)]
    lat = stage_latencies(rows, steady=True)["actions (Kinect frame → pad/recog/low)"]
    assert np.allclose(lat, [5, 4, 3, 2, 1])     # t_src ≥ 4.5 s: the backlog of the start is out


def test_steady_state_leaves_out_the_frames_after_the_last_scene():
    """Frames after the last scene wait for the end of the stream, not for a recognizer."""
    s = 1_000_000_000
    rows = [R(key="pad/sensor/skeleton", t_src=k, t_pub=k * s, recv_ns=k * s) for k in range(10)]
    rows += [R(key="pad/sensor/cloud", t_src=k, t_pub=k * s, recv_ns=k * s) for k in (0, 4, 8)]
    rows += [R(key="pad/recog/objects", t_src=k, t_pub=k * s + s, recv_ns=k * s + s)
             for k in (0, 4, 8)]
    rows += [R(key="pad/recog/low", t_src=k, t_pub=k * s + (10 - k) * s, recv_ns=k * s + 1)
             for k in range(10)]
    lat = stage_latencies(rows, steady=True)
    assert np.allclose(lat["actions (Kinect frame → pad/recog/low)"], [5, 4, 3, 2])   # 5 … 8
    assert np.allclose(lat["objects (scene cloud → pad/recog/objects)"], [1, 1])     # 4, 8
    whole = stage_latencies(rows)["actions (Kinect frame → pad/recog/low)"]
    assert len(whole) == 10


def test_the_bottleneck_is_the_first_stage_upstream_over_its_limit():
    from pad.bench.load import bottleneck

    assert bottleneck({"objects (scene cloud → pad/recog/objects)": 20.0,
                       "actions (Kinect frame → pad/recog/low)": 21.0}).startswith("objects")
    assert bottleneck({"objects (scene cloud → pad/recog/objects)": 1.0,
                       "actions (Kinect frame → pad/recog/low)": 0.2}) is None
    # the action stage waits for the scan at or after a frame: the object stage's limit plus
    # one scan period is its own
    assert bottleneck({"objects (scene cloud → pad/recog/objects)": 2.7,
                       "actions (Kinect frame → pad/recog/low)": 4.6}) is None
    assert bottleneck({"objects (scene cloud → pad/recog/objects)": 2.7,
                       "actions (Kinect frame → pad/recog/low)": 5.2}).startswith("actions")


def test_the_busiest_actor_is_summed_over_the_demonstrations():
    from pad.bench.load import busiest_actor

    demos = [{"actor_cpu_s": {"objects": 40.0, "scanner": 30.0, "remote": None}},
             {"actor_cpu_s": {"objects": 10.0, "scanner": 25.0}}]
    assert busiest_actor(demos) == ("scanner", 55.0)
    assert busiest_actor([{"actor_cpu_s": {}}]) is None
