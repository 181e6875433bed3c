"""The online recognizer and its actor on a simulated session: steps found, bad frames rejected."""
from __future__ import annotations

import json

import numpy as np
import pytest

from pad import schemas as S
from pad.core.anthropometry import subject_set
from pad.core.hmm import ModelFileError
from pad.core.recognizer import OnlineActionRecognizer, RecognizerModel
from pad.evals.recordings import record
from pad.sims.sensors import camera_pose


@pytest.fixture(scope="module")
def model_dir(small_pad_model):
    """`pad train --repeats 3` with a stand-in object recognizer (tests/conftest.py)."""
    return small_pad_model


def feed(rec_model, rec, T_wk, high_level=True):
    """Run a recording through the online recognizer as the actor would, objects from truth."""
    r = OnlineActionRecognizer(rec_model, T_wk, high_level=high_level)
    steps = []
    labels = [f"o{k}" for k in range(len(rec.objects))]
    for k in range(len(rec.X)):
        for i in range(max((k - 1) * 5 + 1, 0), k * 5 + 1):
            r.glove(rec.glove[i])
            r.force(rec.force[i], rec.force_valid[i])
        if k % 20 == 0:   # detections at 1 Hz
            r.objects(labels, list(rec.objects), rec.obj_pos[k])
        out = r.skeleton(rec.joints[k], rec.arm_angles[k], (k + 1) * 50_000_000)
        if out.step is not None:
            steps.append(out.step)
    last = r.flush()
    return steps + ([last] if last else [])


def test_online_recognizer_segments_and_names_the_steps(model_dir):
    model = RecognizerModel.load(model_dir)
    rec = record("pad", subject_set("fine:2")[0], 1, 5)
    steps = feed(model, rec, camera_pose())
    truth = [(s.action, s.tool or "") for s in rec.segments]
    got = [(s.action, s.tool) for s in steps]
    # every true step is matched, in order, by a recognized one (extra short detections allowed)
    it = iter(got)
    matched = sum(any(g == t for g in it) for t in truth)
    assert matched >= len(truth) - 1, (truth, got)
    for s in steps:
        assert s.t_end_ns > s.t_start_ns and 0 < s.confidence <= 1
        assert abs(sum(s.posterior) - 1) < 1e-3


def test_the_high_level_stage_filters_the_steps_and_can_be_switched_off(model_dir):
    model = RecognizerModel.load(model_dir)
    hh = model.high_level
    assert hh is not None and len(hh.states) == 10      # the assembly steps' triples
    assert model.high_level_evidence == "soft"          # B_h from the held-out window votes
    assert np.allclose(hh.transmat.sum(1), 1) and np.allclose(hh.emissionprob.sum(1), 1)
    assert len(hh.observations) == len(model.observation_alphabet())
    rec = record("pad", subject_set("fine:3")[0], 1, 6)
    on = feed(model, rec, camera_pose())
    off = feed(model, rec, camera_pose(), high_level=False)
    assert [s.mid_level for s in on] == [s.mid_level for s in off]   # the same levels below
    for s in off:
        assert s.high_level_p == -1.0 and (s.action, s.part, s.tool) == s.mid_level
    for s in on:
        assert 0.0 < s.high_level_p <= 1.0 and (s.action, s.part, s.tool) in hh.states
    # one filtering step is π_h / A_h times B_h: a transition the routines make nearly
    # certain outweighs weak evidence against it, strong evidence outweighs it
    from pad.core.sequence import SequenceHMM

    ins, ham, wre = ("inserting", "bolt", ""), ("hammering", "bolt", "hammer"), (
        "wrenching", "bolt", "wrench")
    obs = model.observation_alphabet()
    for alpha, expect in ((1.0, ham), (0.001, wre)):
        strict = SequenceHMM([ins, ham, wre], obs)
        strict.startprob = np.array([1.0, 0.0, 0.0])
        strict.transmat = np.array([[0.0, 0.99, 0.01], [0.0, 0.0, 1.0], [1 / 3] * 3])
        strict.fit_factored_emissions([(ins, ins), (ham, ham), (wre, wre)], alpha=alpha)
        model.high_level = strict
        r = OnlineActionRecognizer(model, camera_pose())
        B = strict.emissionprob
        p1 = strict.startprob * B[:, obs.index(ins)]
        p2 = (p1 / p1.sum()) @ strict.transmat * B[:, obs.index(wre)]
        p2 /= p2.sum()
        assert r._high_level(ins) == (ins, 1.0)
        # a finished step: its windows voted for wrenching the bolt
        post = np.eye(len(model.actions))[model.actions.index("wrenching")]
        r._current = [(k, post, "bolt", "wrench", k + 1, "wrenching") for k in range(20)]
        step = r._close()
        assert (step.action, step.part, step.tool) == expect == strict.states[int(p2.argmax())]
        assert step.high_level_p == round(float(p2.max()), 4)
        assert step.mid_level == wre and step.confidence == 1.0   # the windows' own vote
        assert step.votes == tuple(float(a == "wrenching") for a in model.actions)
        # a split vote is soft evidence: Σ_o B_h[:, o] q(o) over the windows' decisions
        r.flush()
        r._high_level(ins)
        ham_post = np.eye(len(model.actions))[model.actions.index("hammering")]
        r._current = [(k, post if k < 11 else ham_post, "bolt", "wrench", k + 1, "wrenching")
                      for k in range(20)]
        split = r._close()
        q = strict.soft({wre: 0.55, ("hammering", "bolt", "wrench"): 0.45})
        assert np.allclose(model.observation(wre, split.votes), q)
        p_soft = (p1 / p1.sum()) @ strict.transmat * (B @ q)
        assert split.high_level_p == round(float(p_soft.max() / p_soft.sum()), 4)
        assert (split.action, split.part, split.tool) == strict.states[int(p_soft.argmax())]
        assert split.low_votes == step.votes      # every window's HMMs said "wrenching"
        # a model whose high level observes the action HMMs' votes: the same split, seen by
        # the HMMs alone (the Bayesian model's votes are not what it is given)
        model.high_level_votes_from = "low"
        r.flush()
        r._high_level(ins)
        r._current = [(k, post, "bolt", "wrench", k + 1, "wrenching" if k < 11 else "hammering")
                      for k in range(20)]
        low_split = r._close()
        assert low_split.votes == step.votes and low_split.low_level == "wrenching"
        assert model.observed(wre, low_split.votes, low_split.low_votes) == (
            wre, low_split.low_votes)
        assert np.allclose(model.observation(wre, low_split.votes, low_split.low_votes), q)
        assert low_split.high_level_p == split.high_level_p
        hammer = tuple(float(a == "hammering") for a in model.actions)
        assert model.observed(wre, step.votes, hammer) == (   # the HMMs' majority, the step's
            ("hammering", "bolt", "wrench"), hammer)          # part and tool
        assert model.observed(wre, step.votes) == (wre, step.votes)   # no HMM votes given
        model.high_level_votes_from = "mid"
        r._current = [(k, post, "bolt", "wrench", k + 1, "wrenching") for k in range(14)]
        assert r._close() is None    # shorter than one HMM window: a spurious detection
        r.flush()
        assert r._p_high is None     # the next demonstration starts from π_h
    off = OnlineActionRecognizer(model, camera_pose(), high_level=False)
    assert off._high_level(ins) == (ins, -1.0)


def test_bad_frames_are_errors_not_crashes(model_dir):
    r = OnlineActionRecognizer(RecognizerModel.load(model_dir), camera_pose())
    j = np.zeros((20, 3))
    r.skeleton(j + 1.0, np.zeros(8), 100)
    with pytest.raises(ValueError, match="not after the previous one"):
        r.skeleton(j + 1.0, np.zeros(8), 50)
    bad = j.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        r.skeleton(bad, np.zeros(8), 200)
    with pytest.raises(ValueError, match=r"\(20, 3\)"):
        r.skeleton(np.zeros((19, 3)), np.zeros(8), 300)


def test_model_folder_errors(model_dir, tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        RecognizerModel.load(tmp_path)
    import shutil

    broken = tmp_path / "m"
    shutil.copytree(model_dir, broken)
    h = json.loads((broken / "model.json").read_text())
    h["features"] = h["features"][:-1]
    (broken / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="trained on features"):
        RecognizerModel.load(broken)
    h["features"] = json.loads((model_dir / "model.json").read_text())["features"]
    del h["feature_version"]     # a model from before the wrist's motion (features version 2)
    (broken / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError,
                       match="model.json: trained on features version 1 .* retrain"):
        RecognizerModel.load(broken)
    h["feature_version"] = 2
    h["parts"] = h["parts"][:-1]
    (broken / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="P\\(A \\| P, T\\) has shape"):
        RecognizerModel.load(broken)
    # the high level: saved and loaded as it was, a wrong shape named with the file
    model = RecognizerModel.load(model_dir)
    again = RecognizerModel.load(model.save(tmp_path / "again"))
    for key in ("startprob", "transmat", "emissionprob"):
        assert np.array_equal(getattr(again.high_level, key), getattr(model.high_level, key))
    assert again.high_level.states == model.high_level.states
    assert again.high_level_evidence == model.high_level_evidence == "soft"
    assert again.high_level_votes_from == model.high_level_votes_from
    model.high_level_votes_from = "low"
    assert RecognizerModel.load(model.save(tmp_path / "low")).high_level_votes_from == "low"
    model.high_level_votes_from = again.high_level_votes_from
    z = dict(np.load(tmp_path / "again" / "high_level.npz"))
    np.savez(tmp_path / "again" / "high_level.npz", **{**z, "transmat": z["transmat"][:-1]})
    with pytest.raises(ModelFileError, match="high_level.npz: transmat has shape"):
        RecognizerModel.load(tmp_path / "again")
    model.high_level = None    # a model without the stage loads without it, no stale file left
    assert RecognizerModel.load(model.save(tmp_path / "again")).high_level is None
    assert not (tmp_path / "again" / "high_level.npz").exists()
    good = json.loads((model_dir / "model.json").read_text())
    for bad, says in ((True, "must be null or an object"),
                      ({"states": [["inserting", "bolt"]]}, "must be \\(action, part, tool\\)"),
                      ({"states": [["inserting", "bolt", ""]] * 2}, "lists a triple twice"),
                      ({**good["high_level"], "evidence": "fuzzy"},
                       "evidence must be 'soft' or 'hard'"),
                      ({**good["high_level"], "votes_from": "high"},
                       "votes_from must be 'low' or 'mid'")):
        (broken / "model.json").write_text(json.dumps({**good, "high_level": bad}))
        shutil.copy(model_dir / "high_level.npz", broken / "high_level.npz")
        with pytest.raises(ModelFileError, match=says):
            RecognizerModel.load(broken)
    # a model file from before the key: its B_h was counted from decided triples
    older = {**good, "high_level": {k: v for k, v in good["high_level"].items()
                                    if k not in ("evidence", "votes_from")}}
    (broken / "model.json").write_text(json.dumps(older))
    assert RecognizerModel.load(broken).high_level_evidence == "hard"
    assert RecognizerModel.load(broken).high_level_votes_from == "mid"   # as models before it
    (broken / "model.json").write_text(json.dumps(good))
    z = dict(np.load(model_dir / "high_level.npz"))
    z["startprob"] = np.zeros_like(z["startprob"])
    z["startprob"][:2] = 1.5, -0.5         # sums to 1, but a probability below 0
    np.savez(broken / "high_level.npz", **z)
    with pytest.raises(ModelFileError, match="non-negative finite probabilities"):
        RecognizerModel.load(broken)
    (broken / "high_level.npz").unlink()
    with pytest.raises(ModelFileError, match="high_level.npz"):
        RecognizerModel.load(broken)


def test_actions_actor_rejects_bad_frames_and_publishes_levels(model_dir):
    from pad.actors.recognizers import ActionsConfig, run_actions
    from pad.testing import run_actor

    rec = record("pad", subject_set("fine:1")[0], 1, 3)
    inputs = []
    for k in range(200):
        for i in range(max((k - 1) * 5 + 1, 0), k * 5 + 1):
            # glove and force at 100 Hz with their sensor times, just before the skeleton frame
            # they belong to: the actor merges the streams in sensor time, and untimed samples
            # (the script's sequence numbers) would all come before the first frame
            t_i = (i + 5) * 10_000_000 - 1
            inputs.append(("pad/sensor/glove", S.GloveFrame(angles=rec.glove[i]), t_i))
            inputs.append(("pad/sensor/force", S.ForceFrame(
                force=rec.force[i].astype(np.float32), valid=rec.force_valid[i]), t_i))
        joints = rec.joints[k].astype(np.float32)
        inputs.append(("pad/sensor/skeleton",
                       S.SkeletonFrame(joints=joints, tracked=np.ones(20, bool),
                                       arm_angles=rec.arm_angles[k].astype(np.float32)),
                       (k + 1) * 50_000_000))
    # time going backwards: rejected, with the reason
    inputs.append(("pad/sensor/skeleton", S.SkeletonFrame(
        joints=rec.joints[0].astype(np.float32), tracked=np.ones(20, bool), arm_angles=None),
        1_000))
    node = run_actor(run_actions, ActionsConfig(model=str(model_dir), sync="glove,force,skeleton"), inputs)
    low = [m for _, m in node.outputs["pad/recog/low"]]
    mid = [m for _, m in node.outputs["pad/recog/mid"]]
    assert len(low) == 200 - 14 and len(mid) == len(low)
    assert all(m.actions == low[0].actions for m in low)
    assert node.rejections and "time went backwards" in node.rejections[0].problem
    # the steps come decided by the high level, the Bayesian model's decision beside (without
    # the objects stream there is no part or tool: the decisions themselves mean little here)
    steps = [m for _, m in node.outputs["pad/recog/step"]]
    states = RecognizerModel.load(model_dir).high_level.states
    assert steps and all(0.0 < m.high_level_p <= 1.0 and m.mid_action in m.actions
                         and (m.action, m.part, m.tool) in states for m in steps)


def test_context_picks_a_part_taken_right_after_the_first_scan_and_the_top_of_a_stack():
    """A part seen only in the session's first scan and gone from the next was picked up (scans
    are seconds apart); the hand over a stack (a screw through a nut) works on the top one."""
    from pad.core.context import DwellTracker

    tr = DwellTracker()
    objs = np.array([[0.3, 0.0, 0.92], [0.3, 0.004, 0.95], [0.5, 0.0, 0.9]])   # nut, screw, other
    for _ in range(10):
        k = tr.update(np.array([0.3, 0.0, 1.0]), objs)
    assert k == 1


def test_a_part_seen_once_in_the_first_scan_counts_as_picked_up(model_dir):
    model = RecognizerModel.load(model_dir)
    r = OnlineActionRecognizer(model, camera_pose(), reference="red board")
    r.objects(["bolt#1", "nut#1"], ["bolt", "nut"], np.array([[0.25, 0.2, 0.9], [0.28, 0.25, 0.9]]))
    r.objects(["nut#1"], ["nut"], np.array([[0.28, 0.25, 0.9]]))
    assert r._vanished(list(r._objects)) == {"bolt#1": 1}
    r.objects(["nut#1", "screw#3"], ["nut", "screw"], np.array([[0.28, 0.25, 0.9], [0.2, 0.3, 0.9]]))
    r.objects(["nut#1"], ["nut"], np.array([[0.28, 0.25, 0.9]]))
    assert "screw#3" not in r._vanished(list(r._objects))   # seen once, later: not enough


def test_actions_actor_survives_faulty_sensors_and_counts_what_it_refuses(model_dir):
    """Issue 8's sensor faults, fast: 20 % of frames dropped, NaN bursts, duplicated and swapped
    (out-of-order) frames on the glove and the Kinect — every NaN, repeated or backwards frame
    is rejected with its reason, the rest is recognized, nothing raises."""
    from pad.actors.faults import FaultyPublisher, SensorFaults
    from pad.actors.recognizers import ActionsConfig, run_actions
    from pad.testing import run_actor

    inputs = []

    class Collect:
        def __init__(self, key):
            self.key = key

        def put(self, msg, t_src):
            inputs.append((self.key, S.encode(msg, src="sensor", seq=len(inputs), t_src=t_src,
                                              t_pub=t_src), t_src))

    faults = SensorFaults.parse("drop=0.2,nan=0.02,dup=0.03,swap=0.03")
    glove = FaultyPublisher(Collect("pad/sensor/glove"), faults, np.random.default_rng(1))
    kinect = FaultyPublisher(Collect("pad/sensor/skeleton"), faults, np.random.default_rng(2))
    rec = record("pad", subject_set("fine:1")[0], 1, 3)
    for k in range(300):
        for i in range(max((k - 1) * 5 + 1, 0), k * 5 + 1):
            glove.put(S.GloveFrame(angles=rec.glove[i]), (i + 1) * 10_000_000)
        kinect.put(S.SkeletonFrame(joints=rec.joints[k].astype(np.float32),
                                   tracked=np.ones(20, bool),
                                   arm_angles=rec.arm_angles[k].astype(np.float32)),
                   (k + 1) * 50_000_000 + 1)
    node = run_actor(run_actions, ActionsConfig(model=str(model_dir), sync="glove,skeleton"),
                     inputs)
    why = [e.problem for e in node.rejections]
    nan = glove.counts["nan"] + kinect.counts["nan"]
    assert sum("NaN" in w for w in why) >= nan > 0
    assert any("time went backwards" in w for w in why)
    assert any("not after the previous one" in w or "did not advance" in w for w in why)
    assert len(node.outputs["pad/recog/low"]) > 100


def test_actions_actor_releases_the_frame_at_a_scenes_time_with_that_scene(model_dir,
                                                                            monkeypatch):
    """The sensor-time merge with the objects stream: the scene at T covers the frames in
    (T_prev, T]. When its detections come (late, as they do), the frame at exactly T is
    recognized at once; the frames after T wait for the next scene (here: the end)."""
    from pad.actors.recognizers import ActionsConfig, run_actions
    from pad.testing import _FakePublisher, run_actor

    rec = record("pad", subject_set("fine:1")[0], 1, 3)
    vocabulary = list(RecognizerModel.load(model_dir).parts)

    def scene(t):
        return ("pad/recog/objects", S.ObjectDetections(
            labels=[], classes=[], T_world_object=np.zeros((0, 4, 4)), fitness=np.zeros(0),
            rmse=np.zeros(0), vocabulary=vocabulary, posterior=np.zeros((0, len(vocabulary)))),
            t)

    ms = 1_000_000
    inputs = [scene(0)]
    for k in range(1, 31):                     # frames at 50 ms … 1.5 s
        for i in range((k - 1) * 5 + 1, k * 5 + 1):
            t_i = i * 10 * ms                  # glove and force at 100 Hz
            inputs.append(("pad/sensor/glove", S.GloveFrame(angles=rec.glove[i]), t_i))
            inputs.append(("pad/sensor/force", S.ForceFrame(
                force=rec.force[i].astype(np.float32), valid=rec.force_valid[i]), t_i))
        inputs.append(("pad/sensor/skeleton", S.SkeletonFrame(
            joints=rec.joints[k].astype(np.float32), tracked=np.ones(20, bool),
            arm_angles=rec.arm_angles[k].astype(np.float32)), k * 50 * ms))
    inputs.append(scene(1000 * ms))            # the scene at 1 s, after the frames to 1.5 s
    with_scene = len(inputs)                   # inputs taken once it is in
    inputs += [("pad/sensor/glove", S.GloveFrame(angles=rec.glove[200]), 1600 * ms),
               ("pad/sensor/force", S.ForceFrame(force=rec.force[200].astype(np.float32),
                                                 valid=rec.force_valid[200]), 1600 * ms)]
    seen_at: dict[int, int] = {}               # frame time → inputs taken when published
    put = _FakePublisher.put

    def spy(self, msg, t_src=None):
        if self.key == "pad/recog/low":
            seen_at[t_src] = self.node.counters.msgs_in
        return put(self, msg, t_src)

    monkeypatch.setattr(_FakePublisher, "put", spy)
    node = run_actor(run_actions, ActionsConfig(model=str(model_dir),
                                                sync="objects,glove,force,skeleton"), inputs)
    assert not node.rejections
    # the frames at 0.75 … 1.0 s (a window needs 15 frames) come out with the scene at 1 s —
    # the one at 1.0 s too — and those after it only at the end (no scene covers them)
    assert [seen_at[k * 50 * ms] for k in range(15, 22)] == [with_scene] * 6 + [len(inputs)]
    assert all(seen_at[k * 50 * ms] == len(inputs) for k in range(21, 31))
