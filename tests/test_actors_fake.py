"""Actors on scripted inputs (FakeNode), no bus: relay and counter behave, bad input is rejected."""
import asyncio

import numpy as np

from pad import schemas as S
from pad.actors import counter, relay
from pad.testing import FakeNode, run_actor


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


def _red_board_views_and_scene():
    """The red board's Lazy Susan views (as the templates actor publishes them) and one scene
    cloud with the board on the table."""
    from pad.actors import sensors
    from pad.sims import rgbd

    views = run_actor(sensors.run_rgbd, sensors.Config(rgbd_mode="template",
                                                       objects="red board"), [])
    cam = rgbd.RGBDCamera(320, 240)
    T_wc = rgbd.scene_camera()
    try:
        cam.add_object("red board")
        cam.place("red board", [0.52, 0.06, rgbd.TABLE_HEIGHT], [0, 0, 0.34, 0.94])
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(1))
    finally:
        cam.close()
    scene = S.PointCloud(xyz=xyz, rgb=rgb, T_world_camera=T_wc, mode="scene", view=0)
    return [m for _, m in views.outputs["pad/sensor/cloud"]], scene


def test_object_recognizer_works_off_scenes_held_for_the_templates_in_order():
    """Scene clouds that come before the Lazy Susan views are held; once the views are in they
    are recognized oldest first, and what arrives meanwhile — taken from the inbox between held
    scenes, as a busy actor must (Zenoh's thread blocks on a full inbox) — waits behind them;
    a bad payload among it is rejected and counted."""
    from pad.actors import recognizers

    views, scene = _red_board_views_and_scene()
    templates = [("pad/sensor/templates", m) for m in views]
    s = int(3e9)        # 3 s of sensor time apart: every scene is a scan of its own
    inputs = ([("pad/sensor/cloud", scene, 1 * s), ("pad/sensor/cloud", scene, 2 * s)]
              + [(k, m, 2 * s + i + 1) for i, (k, m) in enumerate(templates)]
              + [("pad/sensor/cloud", scene, 3 * s), ("pad/sensor/cloud", b"\x00junk", 3 * s + 1),
                 ("pad/sensor/cloud", scene, 4 * s)])
    node = FakeNode(inputs, drain_takes_all=True)
    out = node.outputs["pad/recog/objects"]
    rejected_after, reject = [], node.reject
    node.reject = lambda e: (rejected_after.append(len(out)), reject(e))
    asyncio.run(recognizers.run_objects(node, recognizers.ObjectsConfig(templates="red board")))
    assert [h.t_src for h, _ in out] == [1 * s, 2 * s, 3 * s, 4 * s]
    assert [(m.fresh, m.classes) for _, m in out] == [(True, ["red board"])] * 4
    # the junk was taken from the inbox right after the first held scene, not after the backlog
    assert rejected_after == [1] and node.counters.rejected == 1


def test_object_recognizer_stops_mid_scene_and_leaves_the_queued_scenes():
    """A stop is heard inside a scene's search (it asks ``stopping`` between templates) and the
    scenes still queued are not worked off: each costs seconds, and a Ctrl-C'd demo waited for
    them (6.7–12.4 s, the launcher killing the actor at 10 s)."""
    from pad.actors import recognizers
    from pad.testing import StopsAtRead as StopsAt

    views, scene = _red_board_views_and_scene()
    templates = [("pad/sensor/templates", m, i) for i, m in enumerate(views)]
    scenes = [("pad/sensor/cloud", scene, k * int(3e9)) for k in (1, 2, 3)]
    cfg = recognizers.ObjectsConfig(templates="red board")
    # never stopped: every scene recognized; the first scene alone says how often it asks
    whole = StopsAt(templates + scenes, at=10**9)
    asyncio.run(recognizers.run_objects(whole, cfg))
    assert [m.classes for _, m in whole.outputs["pad/recog/objects"]] == [["red board"]] * 3
    first = StopsAt(templates + scenes[:1], at=10**9)
    asyncio.run(recognizers.run_objects(first, cfg))
    assert first.reads >= 2                # one before the search, at least one inside it
    # stopped at the first scene's second read, inside its search: nothing published, the two
    # queued scenes left
    mid = StopsAt(templates + scenes, at=2)
    asyncio.run(recognizers.run_objects(mid, cfg))
    assert mid.outputs["pad/recog/objects"] == [] and mid.reads == 2
    # stopped once the first scene is out: the queue's other two are not recognized
    after = StopsAt(templates + scenes, at=first.reads + 1)
    asyncio.run(recognizers.run_objects(after, cfg))
    assert len(after.outputs["pad/recog/objects"]) == 1


def test_scanner_answers_a_request_that_came_during_the_part_scans():
    """The scanner takes its inbox between the part models' scans (seconds of work must not
    block Zenoh's thread on a full inbox); a scan request taken then is answered after the
    models, with the assembly as it was at the request's time."""
    from pad.actors import assembly

    def poses(z):
        return S.ObjectPoses(names=["red board", "bolt"],
                             pos=np.array([[0.5, 0.0, 0.8], [0.543, 0.0, 0.8 + z]]),
                             quat=np.array([[0, 0, 0, 1.0]] * 2))
    inputs = [("pad/truth/objects", poses(0.054), 10), ("pad/truth/objects", poses(0.054), 20),
              ("pad/control/scan", S.ScanRequest(step=0, reference="red board"), 20),
              ("pad/truth/objects", poses(0.5), 30)]      # the bolt taken away later
    node = run_actor(assembly.run_scanner, assembly.ScannerConfig(parts="red board,bolt"),
                     inputs, drain_takes_all=True)
    out = node.outputs["pad/sensor/model"]
    assert [(m.kind, m.name, m.step) for _, m in out] == [
        ("part", "red board", -1), ("part", "bolt", -1), ("assembly", "red board", 0)]
    assert out[2][0].t_src == 20
    top = out[2][1].xyz[:, 2].max() - out[2][1].xyz[:, 2].min()
    assert top > 0.05          # the bolt is on the board in the scan: as at t = 20, not t = 30


def test_registrar_asks_for_the_scan_when_the_step_was_recognized_finished():
    """The scan request's source time is the step message's (the frame that closed the step),
    not the step's last detected frame ``t_end``: a live scanner asked then sees the action done
    (a hammered bolt sinks at its last stroke, which ``t_end`` can fall on)."""
    from pad.actors import assembly

    step = S.RecognizedStep(index=0, action="hammering", part="bolt", tool="hammer",
                            t_start=2_000_000_000, t_end=5_000_000_000, windows=60,
                            low_level="hammering", confidence=1.0, actions=["hammering"],
                            posterior=np.array([1.0]))
    node = run_actor(assembly.run_registrar, assembly.RegistrarConfig(),
                     [("pad/recog/step", step, 5_500_000_000)])
    (hdr, req), = node.outputs["pad/control/scan"]
    assert (req.step, req.reference, hdr.t_src) == (0, "red board", 5_500_000_000)
