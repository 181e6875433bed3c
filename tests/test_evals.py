"""The action evaluations end to end, small: ``pad eval breakfast | fine`` as a user runs them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from .conftest import run_pad


def _last_json(r) -> dict:
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_eval_breakfast_small_gives_every_level_with_its_pictures(tmp_path):
    res = _last_json(run_pad("eval", "breakfast", "--train-repeats", "2", "--test-repeats", "1",
                             "--test-subjects", "breakfast:3", "--out", str(tmp_path), "--json",
                             timeout=600))
    levels = res["levels"]
    assert res["object_misses_drawn"] is True     # the stored confusion has "not detected"
    lag1 = "high-level HMM, one step late (fixed-lag)"
    assert set(levels) == {"low-level HMMs (Table 3.3)", "Bayesian model (Table 3.4)",
                           "high-level HMM (Table 3.5)", lag1,
                           "high-level HMM, Viterbi over the finished session"}
    for name, t in levels.items():
        conf = np.asarray(t["confusion"])
        assert conf.shape == (6, 7), name                 # six actions + "not detected"
        assert 0.0 <= t["mean_accuracy"] <= 1.0
    # the high level says "not detected" only where the level below did: a detected pair the
    # training never saw is an observation for it to correct, not a "not detected"
    not_detected = {k: np.asarray(t["confusion"])[:, -1] for k, t in levels.items()}
    mid = not_detected["Bayesian model (Table 3.4)"]
    assert (not_detected["high-level HMM (Table 3.5)"] <= mid).all()
    assert (not_detected["high-level HMM, Viterbi over the finished session"] <= mid).all()
    assert (not_detected[lag1] <= mid).all()
    # "until each action is performed this often": every action is in the test session
    assert (np.asarray(levels["low-level HMMs (Table 3.3)"]["confusion"]).sum(1) >= 1).all()
    assert set(res["per_subject (Fig. 3.14)"]["3"]) == {
        "low-level HMMs", "Bayesian model", "high-level HMM", lag1, "high-level HMM, Viterbi"}
    hard = res["hard_classes"]                            # the bar is read here
    assert set(hard) == {"low-level HMMs", "Bayesian model", "high-level HMM", lag1}
    assert set(hard["low-level HMMs"]["per_class"]) == {"pour", "stir", "fill"}
    assert len(res["png"]) == 2 and all(p.endswith(".png") for p in res["png"])
    assert all((tmp_path / p.split("/")[-1]).is_file() for p in res["png"])
    assert res["high_level_evidence"] == "soft"        # the window shares, by default
    assert res["high_level_votes_from"] == "low"       # of the low-level HMMs' decisions
    assert res["low_level_temperature"] > 0
    # where the online level's errors are: every one of them counted, none twice
    err = res["online_errors"]
    online = np.asarray(levels["high-level HMM (Table 3.5)"]["confusion"])
    assert err["n"] == online.sum() - np.trace(online[:, :6])
    assert all(0 <= v <= err["n"] for v in err.values())
    # the high level with the lower levels right but pour/stir/fill alike: the routine alone
    alone = res["routine_alone"]
    assert alone["alike"] == ["pour", "stir", "fill"]
    assert 0.5 <= alone["online"] <= 1.0 and 0.5 <= alone["one step late"] <= 1.0
    pooled = res["alike_votes_pooled"]
    assert 0.5 <= pooled["online"] <= 1.0 and 0.5 <= pooled["one step late"] <= 1.0
    adapted = res["adapted_to_subject"]
    assert 0.5 <= adapted["online"] <= 1.0 and 0.5 <= adapted["one step late"] <= 1.0
    # ... and `pad eval breakfast-routine` finds the same level on the same seed's routines,
    # drawn without rendering them
    from pad.evals.actions import evaluate_breakfast_routine
    again = evaluate_breakfast_routine(range(res["seed"], res["seed"] + 1), 2, 1, 1)
    assert again["per_seed"] == [[res["seed"], alone["online"], alone["one step late"]]]
    # the figures say which stack produced them (floating point moves with numpy/BLAS builds)
    env = res["environment"]
    assert env["packages"]["numpy"] == np.__version__ and env["packages"]["hmmlearn"]
    assert env["python"].startswith("3.") and env["cpus"] >= 1


def test_routine_alone_is_perfect_on_a_fixed_routine_and_a_coin_at_an_even_branch():
    """Pour and stir at the bowl carry no motion evidence: a routine that always pours after
    filling is read right online; one that pours or stirs half and half after filling (pour is
    followed by stir, stir by eat) leaves online a coin at the branch, and one step late, what
    follows tells it."""
    from pad.evals.actions import routine_alone
    from pad.sims.actions import BREAKFAST_ACTIONS

    objects = ["bowl", "cereal box"]
    fixed = [("fill", "cereal box"), ("pour", "bowl"), ("eat", "bowl")]
    alone = routine_alone(fixed * 4, [fixed, fixed], BREAKFAST_ACTIONS, objects)
    assert alone == {"online": 1.0, "one step late": 1.0}
    a = [("fill", "cereal box"), ("pour", "bowl"), ("stir", "bowl"), ("eat", "bowl")]
    b = [("fill", "cereal box"), ("stir", "bowl"), ("eat", "bowl")]
    alone = routine_alone((a + b) * 4, [a, b], BREAKFAST_ACTIONS, objects)
    assert alone["one step late"] == 1.0
    assert alone["online"] < 1.0           # one of the two branch executions is guessed wrong


def test_pool_alike_shares_the_alike_votes_at_one_object_and_keeps_the_rest():
    from pad.evals.actions import pool_alike

    votes = {("pour", "bowl"): 0.6, ("stir", "bowl"): 0.2, ("eat", "bowl"): 0.1,
             ("pour", "cup"): 0.1}
    out = pool_alike(votes, ("pour", "stir", "fill"))
    assert out[("eat", "bowl")] == 0.1
    assert all(np.isclose(out[(a, "bowl")], 0.8 / 3) for a in ("pour", "stir", "fill"))
    assert all(np.isclose(out[(a, "cup")], 0.1 / 3) for a in ("pour", "stir", "fill"))
    assert np.isclose(sum(out.values()), sum(votes.values()))


def test_eval_breakfast_routine_prints_its_spread_over_seeds_and_a_picture(tmp_path):
    r = run_pad("eval", "breakfast-routine", "--seeds", "4", "--first-seed", "2", "--out",
                str(tmp_path), "--json", timeout=120)
    res = _last_json(r)
    assert [row[0] for row in res["per_seed"]] == [2, 3, 4, 5] and res["seeds"] == [2, 5]
    for how, col in (("online", 1), ("one step late", 2)):
        v = [row[col] for row in res["per_seed"]]
        assert res[how]["min"] == min(v) and res[how]["max"] == max(v)
        assert res[how]["seeds_at_or_above_0.95"] == sum(x >= 0.95 for x in v)
    assert (tmp_path / "breakfast-routine.png").is_file()
    bad = run_pad("eval", "breakfast-routine", "--seeds", "0", "--out", str(tmp_path))
    assert bad.returncode == 2 and "argument --seeds: 0 must be ≥ 1" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_online_error_sources_count_each_error_by_the_object_it_and_its_predecessor_saw():
    from pad.evals.actions import online_error_sources

    truth = [0, 1, 2, 3, 4]
    online = [0, 2, 2, 1, -1]          # errors at 1, 3 and 4 (4 not detected)
    lag1 = [0, 1, 2, 1, 4]             # one step late fixes 1 and 4
    wrong = [True, False, False, True, False]
    assert online_error_sources(truth, online, lag1, wrong) == {
        "n": 3, "own object wrong or missing": 1,
        "after an execution whose object was wrong or missing": 2, "right one step late": 2}
    assert online_error_sources([], [], [], [])["n"] == 0


def test_eval_fine_small_reports_the_fusion_tables_and_rejects_bad_options(tmp_path):
    res = _last_json(run_pad("eval", "fine", "--train-repeats", "2", "--test-repeats", "1",
                             "--test-subjects", "fine:3", "--out", str(tmp_path), "--json",
                             timeout=600))
    assert "Type 6: feature-level fusion + Bayesian model" in res["levels"]
    assert res["feature_selection (Table 4.3)"]["union"]
    t = res["levels"]["Type 6: feature-level fusion + Bayesian model"]
    assert np.asarray(t["confusion"]).shape == (7, 8) and t["n"] == 7
    assert set(res["hard_classes"]) == set(res["levels"])
    assert set(res["hard_classes"]["Type 1: arm motion HMMs"]["per_class"]) == {
        "sawing", "rasping"}
    # where the final level's errors are: each wrong execution counted once, the fine actions
    # all with a tool in use
    e, conf = res["final_level_errors"], np.asarray(t["confusion"])
    assert e["level"] == "Type 6: feature-level fusion + Bayesian model"
    assert e["n"] == conf.sum() - np.trace(conf[:, :conf.shape[0]])
    assert e["not detected"] == conf[:, -1].sum()
    assert e["n"] == sum(e[k] for k in (
        "not detected", "no tool by the hand", "another tool by the hand",
        "tool in use not seen", "another tool seen", "no part by the hand",
        "another part by the hand", "part not seen or taken for another",
        "objects seen right"))
    assert e["executions with a tool in use"] == t["n"]
    bad = run_pad("eval", "fine", "--train-repeats", "0")
    assert bad.returncode == 2 and "argument --train-repeats: 0 must be ≥ 1" in bad.stderr
    assert "Traceback" not in bad.stderr
    missing = run_pad("eval", "breakfast", "--objects", str(tmp_path / "none.json"))
    assert missing.returncode == 2 and "none.json: no object confusion file" in missing.stderr


def test_assembly_error_sources_count_each_error_once_under_the_first_reason_that_applies():
    from pad.evals.actions import assembly_error_sources

    # (action, decided, part, part by the hand, part seen, tool, tool by the hand, tool seen)
    bb, rb, d, g = "blue board", "red board", "drill", "G clamp"
    rows = [("drilling", "drilling", bb, bb, bb, d, d, None),                    # right
            ("drilling", None, bb, bb, bb, d, d, d),                             # not detected
            ("drilling", "inserting", bb, bb, bb, d, None, None),                # no tool near
            ("drilling", "screwing", bb, bb, bb, d, "screwdriver", "screwdriver"),
            ("inserting", "drilling", "screw", "screw", "screw", None, d, d),    # a tool near
            ("drilling", "inserting", bb, bb, bb, d, d, None),                   # tool missed
            ("fixing", "screwing", rb, rb, rb, g, g, "screwdriver"),             # another seen
            ("inserting", "aligning", "screw", "screw", "screw", None, None, "saw"),
            ("aligning", "inserting", "nut", None, None, None, None, None),      # no part near
            ("aligning", "inserting", "nut", bb, bb, None, None, None),          # another part
            ("aligning", "inserting", "nut", "nut", bb, None, None, None),       # part seen
            ("sawing", "rasping", "long board", "long board", "long board", "saw", "saw",
             "saw")]                                                             # the motion
    assert assembly_error_sources(rows) == {
        "n": 11, "not detected": 1, "no tool by the hand": 1, "another tool by the hand": 2,
        "tool in use not seen": 1, "another tool seen": 2, "no part by the hand": 1,
        "another part by the hand": 1, "part not seen or taken for another": 1,
        "objects seen right": 1, "executions with a tool in use": 7,
        "their tool not by the hand": 2, "their tool not seen": 2,
        "their tool taken for another": 1}
    assert assembly_error_sources([])["n"] == 0


def test_execution_object_is_the_mode_over_the_executions_windows_none_a_vote_too():
    from pad.evals.actions import _by_hand, execution_object, nearest

    class Seg:            # frames 2..19; its windows (15 frames) are those starting at 2..5
        f0, f1 = 2, 20
    a = np.arange(20)
    assert execution_object(a, Seg, 15) == 2              # the first window: 2, not 1
    assert execution_object(a[::-1].copy(), Seg, 15) == 14    # the last window, 5: not 13
    tie = np.array([0, 0, 3, 3, -1, -1] + [7] * 14)
    assert execution_object(tie, Seg, 15) == -1           # none wins a tie with a class
    only = np.zeros(20, bool)
    only[2:4] = True
    assert execution_object(tie, Seg, 15, only=only) == 3       # over the windows asked for
    assert execution_object(tie, Seg, 15, only=np.zeros(20, bool)) == -1
    Seg.f1 = 10                                           # shorter than a window: none
    assert execution_object(a, Seg, 15) == -1

    # by the hand, at each window's last frame: a drill moved off its place into the hand
    # from frame 17 on is the tool of windows 3, 4, 5 (ending at frames 17, 18, 19)
    from types import SimpleNamespace
    T = 20
    pos = np.zeros((T, 2, 3))
    pos[:, 1] = [0.5, 0.5, 0.0]                           # a saw that never moves
    pos[17:, 0] = [0.1, 0.0, 0.0]
    hand = np.tile([0.1, 0.0, 0.05], (T, 1))
    rec = SimpleNamespace(objects=["drill", "saw"], hand=hand, obj_pos=pos, X=np.zeros((T, 1)))
    tools = ["saw", "drill"]
    near = _by_hand(rec, nearest(rec, "tool", reach=0.15, moved=0.05), tools, 15)
    assert near.tolist() == [-1, -1, -1, 1, 1, 1]


def test_execution_pairs_are_the_observed_levels_window_shares_with_the_object_under_the_hand():
    """What breakfast's high level observes of an execution: the share of its detected windows
    deciding each action, paired with the class most often decided for the object under the
    hand, or with '' when none was (the live recognizer's step without a part); "not detected"
    when fewer than half its windows are."""
    from types import SimpleNamespace as Seg

    from pad.evals.actions import NO_PAIR, execution_pairs

    W, acts, names = 3, ("pour", "stir"), ("bowl", "cup")
    # 12 frames → 10 windows; execution 1: frames 0-6 (windows 0-4), execution 2: 6-12 (6-9)
    decided = np.array([0, 0, 1, 0, 1, 1, 1, 1, 1, 1])
    detected = np.array([1, 1, 1, 1, 1, 0, 0, 0, 1, 0], bool)
    obj_dec = np.array([1, 0, 0, 0, -1, -1, 1, 1, 1, 1])
    segs = [Seg(f0=0, f1=7), Seg(f0=6, f1=12)]
    (hard, shares), (none, n_shares) = execution_pairs(decided, detected, obj_dec, segs, names,
                                                       acts, W)
    assert hard == ("pour", "bowl")                   # bowl under the hand in 3 of 4 windows
    assert shares == pytest.approx({("pour", "bowl"): 0.6, ("stir", "bowl"): 0.4})
    assert none is None and n_shares == {NO_PAIR: 1.0}   # 1 of its 4 windows detected
    (unseen, u_shares), = execution_pairs(decided, detected, np.full(10, -1), segs[:1], names,
                                          acts, W)
    assert unseen == ("pour", "")                     # the object missed: an action, no object
    assert u_shares == pytest.approx({("pour", ""): 0.6, ("stir", ""): 0.4})


def test_object_context_draws_misses_at_the_measured_rate_and_reads_them_as_the_live_recognizer():
    """The evaluations' object recognizer: "not detected" drawn from the confusion's last column
    (a missed part is a uniform P(O | ψ_o), a missed tool no tool, as the live recognizer reads
    what it does not see); without misses, the very draws of the evaluations before them."""
    from types import SimpleNamespace

    from pad.evals.actions import ObjectContext, _context_per_window

    classes = ["bolt", "wrench", "hammer"]
    conf = np.array([[24, 0, 0, 0], [0, 12, 0, 12], [0, 0, 24, 0]], float)   # wrench: half missed
    ctx = ObjectContext(classes, conf)
    rng = np.random.default_rng(0)
    draws = np.array([ctx.decide("wrench", rng) for _ in range(4000)])
    assert np.mean(draws == ctx.MISSED) == pytest.approx(0.5, abs=0.03)
    assert np.mean((draws == 1) | (draws == ctx.MISSED)) > 0.97   # the rest: smoothing
    assert np.mean([ctx.decide("bolt", rng) == ctx.MISSED for _ in range(4000)]) < 0.01
    assert ctx.posterior(ctx.MISSED, ["bolt", "wrench"]) == pytest.approx([0.5, 0.5])
    assert ctx.decided_among(ctx.MISSED, classes) == -1
    assert ctx.decided_among(1, ["bolt"]) == -1 and ctx.decided_among(1, ["hammer", "wrench"]) == 1
    old_p = ctx.p_decided[1]   # before: rng.choice over the decided classes only
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    never = ObjectContext(classes, conf, misses=False)
    assert [never.decide("wrench", a) for _ in range(200)] == [
        int(b.choice(3, p=old_p)) for _ in range(200)]
    with pytest.raises(ValueError, match="'spoon' is not in"):
        ctx.decide("spoon", rng)
    # a wrench in the hand through a 30-frame execution: in use, or missed and so no tool
    T, W = 30, 5
    hand = np.zeros((T, 3))
    pos = np.zeros((T, 1, 3))
    pos[:, 0] = [0.3, 0, 0]                      # it lay 30 cm away, then is in the hand
    pos[5:, 0] = 0.0
    rec = SimpleNamespace(X=np.zeros((T, 1)), hand=hand, obj_pos=pos, objects=["wrench"],
                          segments=[SimpleNamespace(f0=5, f1=T)])
    seen = {"in use": 0, "missed": 0}
    for seed in range(40):
        p, dec = _context_per_window(rec, "tool", ctx, ["wrench", "hammer"],
                                     np.random.default_rng(seed), W, reach=0.15, moved=0.05)
        assert p.shape == (T - W + 1, 3) and np.allclose(p.sum(1), 1)
        assert np.all(p[0] == [0, 0, 1]) and dec[0] == -1           # not yet in the hand
        if dec[-1] == 0:
            seen["in use"] += 1
            assert p[-1].argmax() == 0
        elif dec[-1] == -1:
            seen["missed"] += 1
            assert np.all(p[1:] == [0, 0, 1]) and np.all(dec[1:] == -1)
    assert seen["in use"] > 5 and seen["missed"] > 5


def test_eval_routines_small_scores_every_level_on_assembly_routines(tmp_path, small_pad_model):
    model = small_pad_model               # `pad train --repeats 3`
    assert (model / "high_level.npz").is_file()
    res = _last_json(run_pad("eval", "routines", "--model", str(model), "--routines", "2",
                             "--test-subjects", "fine:3", "--out", str(tmp_path), "--json",
                             timeout=600))
    levels = res["levels"]
    assert set(levels) == {"Bayesian model", "high-level HMM (online filter)",
                           "high-level HMM, one step late (fixed-lag)", "high-level HMM, Viterbi"}
    n = res["steps"]
    assert n >= 4 and all(t["n"] == n for t in levels.values())   # the same steps, each level
    for t in levels.values():
        assert np.asarray(t["confusion"]).shape == (9, 10) and 0 <= t["mean_accuracy"] <= 1
    assert set(res["steps_right_action_part_tool"]) == set(levels)
    assert set(res["per_subject"]["3"]) == set(levels)
    assert all((tmp_path / p.split("/")[-1]).is_file() for p in res["png"])
    bad = run_pad("eval", "routines", "--model", str(model), "--routines", "0")
    assert bad.returncode == 2 and "argument --routines: 0 must be ≥ 1" in bad.stderr
    bad = run_pad("eval", "routines", "--model", str(model), "--routines", "1000")
    assert bad.returncode == 2 and "--routines must be in 1..999" in bad.stderr
    missing = run_pad("eval", "routines", "--model", str(tmp_path / "none"))
    assert missing.returncode == 2 and "no such model file" in missing.stderr
    # the script evaluation with the stage off: the steps are the Bayesian model's
    off = _last_json(run_pad("eval", "script", "--model", str(model), "--repeats", "1",
                             "--no-high-level", "--out", str(tmp_path), "--json", timeout=600))
    assert off["high_level"] is False and off["steps"] == 6
    assert off["recognized_right"]["final"] == off["recognized_right"]["mid"]
    from pad.core.recognizer import RecognizerModel

    plain = RecognizerModel.load(model)
    plain.high_level = None
    plain.save(tmp_path / "plain")
    none = run_pad("eval", "routines", "--model", str(tmp_path / "plain"))
    assert none.returncode == 2 and "has no high-level HMM" in none.stderr
    assert "Traceback" not in bad.stderr + missing.stderr + none.stderr


def test_hard_classes_pool_the_groups_executions():
    """A hard class decided as its partner is wrong, and so is "not detected"; the group's
    accuracy is pooled over its executions, not averaged over classes."""
    from pad.evals import report

    acts = ("drink", "pour", "stir", "fill")
    truth = [0] * 5 + [1] * 4 + [2] * 2 + [3] * 4
    decided = [0] * 5 + [1, 1, 2, -1] + [2, 1] + [3, 3, 3, 3]
    table = report.summary(report.confusion(truth, decided, len(acts)), acts)
    h = report.hard_classes({"low": table}, ("pour", "stir", "fill"))["low"]
    assert h["per_class"] == {"pour": 0.5, "stir": 0.5, "fill": 1.0}
    assert h["group"] == round(7 / 10, 3) and h["n"] == 10
