"""Simulator and sensor actors on scripted inputs, the truth-key rule, and real skeleton files."""
import numpy as np
import pytest

from pad import actors
from pad import schemas as S
from pad.bus import keys
from pad.core.kinect import arm_angles
from pad.core.skeleton_io import SkeletonFileError, read, read_utkinect_labels
from pad.testing import run_actor

#: actors allowed to read ground truth: the simulated sensors observe it, the recorder stores it
TRUTH_READERS = {"kinect", "glove", "force", "markers", "rgbd", "mocap", "recorder", "scanner"}


def _subscriptions(kind: str, params: dict) -> list[str]:
    import asyncio

    from pad.testing import FakeNode

    a = actors.load(kind)
    node = FakeNode([])
    try:
        asyncio.run(a.run(node, actors.make_config(kind, params)))
    except ValueError:   # recognizers subscribe before they load their (absent) models
        pass
    return [k for k, _, _ in node._subs]


def test_no_actor_but_sensors_and_recorder_subscribes_to_truth(shared_data):
    params = {"demonstrator": {"speed": 0, "scenario": "four-step"}, "ticker": {"count": 1},
              "scanner": {"parts": "nut"},
              "rgbd": {"rgbd_mode": "scene"},
              "skeleton_file": {"path": str(shared_data / "utkinect" / "joints_s01_e01.txt"),
                                "speed": 0}}
    for kind in sorted(actors.ACTORS):
        subs = _subscriptions(kind, params.get(kind, {}))
        # a subscription reads truth if its key expression matches any truth key
        reads_truth = any(keys.glob_match(t.key, k) for k in subs for t in keys.KEYS
                          if t.key.startswith("pad/truth/"))
        if reads_truth:
            assert kind in TRUTH_READERS, f"actor {kind!r} subscribes to ground truth: {subs}"
    for kind in ("kinect", "glove", "force"):
        assert "pad/truth/body" in _subscriptions(kind, {})


def test_sensor_actors_turn_truth_into_their_schemas():
    from pad.actors import sensors
    from pad.actors.demonstrator import Config, run as demo_run

    demo = run_actor(demo_run, Config(scenario="four-step", speed=0), [])
    bodies = [("pad/truth/body", m, h.t_src) for h, m in demo.outputs["pad/truth/body"]]
    assert len(bodies) > 1000
    segs = demo.outputs["pad/truth/segment"]
    assert [m.action for _, m in segs] == ["inserting", "hammering", "inserting", "screwing"]

    cfg = sensors.Config(seed=1)
    kin = run_actor(sensors.run_kinect, cfg, bodies).outputs["pad/sensor/skeleton"]
    mocap = run_actor(sensors.run_mocap, cfg, bodies).outputs["pad/sensor/mocap"]
    assert len(mocap) == pytest.approx(len(bodies) / 10, abs=2)        # 10 fps
    assert mocap[0][1].names[0] == "human_wrist_left" and mocap[0][1].pos.shape == (6, 3)
    h0 = bodies[0][2]
    robot = S.ObjectPoses(names=["robot_wrist", "bolt"], pos=np.array([[0.6, 0.3, 1.0], [0, 0, 0]]),
                          quat=np.tile([0, 0, 0, 1.0], (2, 1)))
    with_robot = run_actor(sensors.run_mocap, cfg, [("pad/truth/objects", robot, h0)] + bodies[:20])
    frame = with_robot.outputs["pad/sensor/mocap"][0][1]
    assert frame.names[-1] == "robot_wrist" and "bolt" not in frame.names
    assert np.abs(frame.pos[-1] - [0.6, 0.3, 1.0]).max() < 0.005
    glove = run_actor(sensors.run_glove, cfg, bodies).outputs["pad/sensor/glove"]
    force = run_actor(sensors.run_force, cfg, bodies).outputs["pad/sensor/force"]
    assert len(glove) == len(force) == len(bodies)
    assert len(kin) == pytest.approx(len(bodies) / 5, abs=2)            # 20 Hz from 100 Hz
    t = np.array([h.t_src for h, _ in kin])
    assert np.allclose(np.diff(t), 50_000_000, atol=10_000_001)
    assert all(m.arm_angles is not None for _, m in kin)
    again = run_actor(sensors.run_force, cfg, bodies).outputs["pad/sensor/force"]
    assert all(a[1] == b[1] for a, b in zip(force, again))             # same seed, same readings


def test_utkinect_files_read_and_play_as_a_skeleton_source(shared_data):
    path = shared_data / "utkinect" / "joints_s01_e01.txt"
    seq = read(path, "utkinect")
    assert seq.joints.shape[1:] == (20, 3) and len(seq.joints) > 100
    labels = read_utkinect_labels(shared_data / "utkinect" / "actionLabel.txt")
    assert labels["s01_e01"]["walk"] == (252, 390) and len(labels) == 20

    from pad.actors.skeleton_file import Config, run
    node = run_actor(run, Config(path=str(path), speed=0), [])
    out = node.outputs["pad/sensor/skeleton"]
    assert len(out) == len(seq.joints)
    _, first = out[0]
    assert np.allclose(first.arm_angles, arm_angles(seq.joints[0].astype(np.float32)), atol=1e-5)


def test_bad_skeleton_files_give_the_file_and_line(tmp_path):
    bad = tmp_path / "joints_s99_e01.txt"
    bad.write_text("1 0.1 0.2\n")
    with pytest.raises(SkeletonFileError, match=r"joints_s99_e01.txt:1: expected a frame id and 60"):
        read(bad, "utkinect")
    with pytest.raises(SkeletonFileError, match="no such file"):
        read(tmp_path / "none.txt", "utkinect")
    with pytest.raises(SkeletonFileError, match="layout 'kinect2'"):
        read(bad, "kinect2")


def test_msr_layouts(tmp_path):
    rng = np.random.default_rng(0)
    frames = rng.random((3, 20, 3))
    a3d = tmp_path / "a01_s01_e01_skeleton.txt"
    a3d.write_text("\n".join(f"{x} {y} {z} 1" for f in frames for x, y, z in f))
    assert np.allclose(read(a3d, "msr-action3d").joints, frames)
    daily = tmp_path / "a01_s01_e01_skeleton_daily.txt"
    lines = ["3 20"]
    for f in frames:
        lines.append("40")
        lines += [f"{x} {y} {z} 1" for x, y, z in f] + ["0 0 0 0"] * 20
    daily.write_text("\n".join(lines))
    assert np.allclose(read(daily, "msr-daily").joints, frames)


def test_dataset_generation_is_byte_identical_for_a_seed(tmp_path):
    from .conftest import run_pad
    for out in ("a", "b"):
        r = run_pad("dataset", "generate", "--scenario", "four-step", "--subjects", "fine:2",
                    "--seed", "5", "--out", str(tmp_path / out), "--json")
        assert r.returncode == 0, r.stderr
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == 11
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    bad = run_pad("dataset", "generate", "--scenario", "lunch", "--out", str(tmp_path / "c"))
    assert bad.returncode == 2 and "unknown scenario 'lunch'" in bad.stderr


def test_robot_xtion_markers_see_the_robot_world_but_not_under_the_gripper():
    from pad.actors import sensors
    from pad.execution import OBJECTS, layout
    from pad.sims.markers import marker_layout

    poses = layout(np.random.default_rng(0))
    names = list(OBJECTS)
    pos = np.array([poses[n][:3, 3] for n in names])
    quat = np.tile([0, 0, 0, 1.0], (len(names), 1))
    far = S.ObjectPoses(names=names + ["gripper"], pos=np.vstack([pos, [[0.0, 0, 0.5]]]),
                        quat=np.vstack([quat, [[0, 0, 0, 1.0]]]))
    over_bolt = S.ObjectPoses(names=names + ["gripper"],
                              pos=np.vstack([pos, pos[1] + [0, 0, 0.03]]),
                              quat=np.vstack([quat, [[0, 0, 0, 1.0]]]))
    cfg = sensors.Config(seed=0, markers_camera="robot")
    out = run_actor(sensors.run_markers, cfg, [("pad/truth/robot/objects", far, 1)] * 20
                    + [("pad/truth/robot/objects", over_bolt, 2)] * 20).outputs
    frames = [m for _, m in out["pad/sensor/robot_markers"]]
    assert len(frames) == 40
    bolt_ids = {m.id for m in marker_layout(tuple(OBJECTS)) if m.obj == "bolt"}
    seen_far = sum(bool(bolt_ids & set(f.ids.tolist())) for f in frames[:20])
    seen_under = sum(bool(bolt_ids & set(f.ids.tolist())) for f in frames[20:])
    assert seen_far >= 15 and seen_under == 0          # the gripper hides the bolt's marker
