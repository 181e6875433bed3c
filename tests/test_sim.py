"""The simulated demonstrator and its sensors (issue 3)."""
import numpy as np
import pytest

from pad.core import anthropometry as AN
from pad.core.human import ARM_LIMITS, FINGER_LIMITS, HumanModel, rotvec_of, within_limits
from pad.core.kinect import arm_angles
from pad.sims import actions as A
from pad.sims import catalog
from pad.sims import scenario as sc
from pad.sims import sensors as M
from pad.sims.layout import EDGES, layout_problems

from .conftest import run_pad


def test_subject_tables_are_the_dissertations():
    assert [(s.sex, s.height_cm, s.weight_lb) for s in AN.BREAKFAST_SUBJECTS] == [
        ("male", 177, 180), ("female", 155, 100), ("male", 185, 190), ("male", 170, 160)]
    assert [(s.height_cm, s.weight_lb) for s in AN.FINE_SUBJECTS] == [
        (177, 180), (155, 100), (185, 190), (168, 140), (177, 170)]


def test_subject_generator_is_seeded_and_in_range():
    a, b = AN.random_subjects(50, seed=4), AN.random_subjects(50, seed=4)
    assert a == b and a != AN.random_subjects(50, seed=5)
    assert all(150 <= s.height_cm <= 195 for s in a)
    assert all(17.9 <= s.bmi <= 35.1 for s in a)   # BMI 18-35, after rounding h and w


def test_segments_scale_with_height():
    short, tall = (AN.segments(AN.Subject("x", "male", h, 160)) for h in (150, 195))
    assert tall.upper_arm / short.upper_arm == pytest.approx(195 / 150)
    assert AN.segments(AN.FINE_SUBJECTS[0]).forearm == pytest.approx(0.146 * 1.77)


@pytest.mark.parametrize("make, words", [
    (lambda: AN.Subject("x", "male", -170, 160), "height -170 cm is outside"),
    (lambda: AN.Subject("x", "male", 170, 10), "weight 10 lb is outside"),
    (lambda: AN.Subject("x", "robot", 170, 160), "sex 'robot'"),
    (lambda: AN.random_subjects(-1, 0), "must be ≥ 0"),
    (lambda: AN.subject_set("fine:9"), "no subject '9'"),
    (lambda: sc.Step("juggling", "bolt"), "unknown action 'juggling'"),
    (lambda: sc.Step("hammering", "anvil", "hammer"), "object 'anvil' is not in the catalog"),
    (lambda: sc.Step("eat", "bolt"), "does not act on 'bolt'"),
    (lambda: sc.steps_for("lunch", np.random.default_rng(0)), "unknown scenario 'lunch'"),
    (lambda: sc.render([], AN.FINE_SUBJECTS[0], 0), "at least one step"),
])
def test_out_of_range_parameters_give_a_clear_error(make, words):
    with pytest.raises(ValueError, match=words):
        make()


def _smooth_reachable_path(model, rng, n=150):
    """Joint paths inside the limits, through FK: hand poses the arm can certainly reach."""
    lo, hi = ARM_LIMITS[:, 0] * 0.6, ARM_LIMITS[:, 1] * 0.6
    a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
    w = (1 - np.cos(np.linspace(0, np.pi, n)))[:, None] / 2
    q = a + w * (b - a)
    return model.arm_fk(q, -1), q[0]


def test_ik_reproduces_commanded_hand_poses_within_2_mm():
    rng = np.random.default_rng(0)
    pos_err, ang_err = [], []
    for subject in AN.FINE_SUBJECTS[:3]:
        model = HumanModel(subject)
        for _ in range(4):
            target, q0 = _smooth_reachable_path(model, rng)
            q, res = model.solve_trajectory(target.palm, target.R_hand, -1, q0=q0 + 0.05)
            got = model.arm_fk(q, -1)
            pos_err.append(np.linalg.norm(got.palm - target.palm, axis=1))
            ang_err.append(np.linalg.norm(rotvec_of(got.R_hand @ np.swapaxes(target.R_hand, 1, 2)), axis=1))
            assert within_limits(q)
    pos_err, ang_err = np.concatenate(pos_err), np.rad2deg(np.concatenate(ang_err))
    assert np.percentile(pos_err, 99) < 0.002, np.percentile(pos_err, 99)
    assert np.median(ang_err) < 1.0, np.median(ang_err)


@pytest.fixture(scope="module")
def pad_timeline():
    return sc.render(sc.pad_task(), AN.FINE_SUBJECTS[0], seed=3)


def test_the_six_step_task_is_performed_with_object_effects(pad_timeline):
    tl = pad_timeline
    assert [(s.action, s.target, s.tool) for s in tl.segments] == [
        ("inserting", "bolt", None), ("hammering", "bolt", "hammer"), ("wrenching", "bolt", "wrench"),
        ("aligning", "nut", None), ("inserting", "screw", None), ("screwing", "screw", "screwdriver")]
    lab = tl.label_at()
    assert (lab == -1).sum() > 0.3 * tl.n, "nothing arrives pre-segmented: reaching and idling in between"
    bolt, board = tl.objects.index("bolt"), tl.objects.index("red board")
    z = lambda i: tl.obj_pos[i, bolt, 2] - tl.obj_pos[i, board, 2]   # noqa: E731
    after = [int(s.t1 * tl.rate) + 1 for s in tl.segments]
    assert z(after[0]) - z(after[1]) == pytest.approx(0.034, abs=1e-9)      # hammered down 34 mm
    assert tl.obj_yaw[after[2], bolt] - tl.obj_yaw[after[1], bolt] == pytest.approx(np.deg2rad(30))
    # the nut is aligned to the board's other hole (Fig. 5.10 d) and the screw goes in there
    nut, screw = tl.objects.index("nut"), tl.objects.index("screw")
    def rel(i, o):   # in the board's frame
        c, s_ = np.cos(tl.obj_yaw[i, board]), np.sin(tl.obj_yaw[i, board])
        d = tl.obj_pos[i, o] - tl.obj_pos[i, board]
        return np.array([c * d[0] + s_ * d[1], -s_ * d[0] + c * d[1], d[2]])
    assert np.allclose(rel(after[3], nut), [-0.030, 0.0, 0.020], atol=1e-9)
    assert np.allclose(rel(after[4], screw)[:2], rel(after[3], nut)[:2], atol=1e-9)


def test_pad_actions_sessions_insert_both_parts_of_table_5_4():
    """P(A | P, T) is counted from the training session, so inserting must be seen with the bolt
    and with the screw (Table 5.4 does both) — else "inserting the screw" has no prior."""
    from pad.sims import scenario as sc

    steps, _ = sc.steps_for("pad-actions", np.random.default_rng(0), repeats=4)
    inserted = sorted(s.target for s in steps if s.action == "inserting")
    assert inserted == ["bolt", "bolt", "screw", "screw"]
    assert {s.target for s in steps if s.action == "aligning"} == {"nut"}


def test_breakfast_sessions_run_until_every_action_is_performed_often_enough():
    """3.4.1: routines "until enough actions were collected for each action type" — a fixed
    number of routines left shake, the rare one, with 2 of 82 test executions."""
    from collections import Counter

    steps, side = sc.steps_for("breakfast", np.random.default_rng(3), repeats=3)
    counts = Counter(s.action for s in steps)
    assert side == 1 and set(counts) == set(A.BREAKFAST_ACTIONS)
    assert min(counts.values()) == 3 == counts["shake"]    # it stops once the rarest has 3
    again, _ = sc.steps_for("breakfast", np.random.default_rng(3), repeats=3)
    assert again == steps


def test_assembly_routines_keep_the_order_of_the_work():
    """The high level's transitions are counted from these routines (pad train): a bolt is
    inserted before it is hammered, hammered before it is wrenched; a screw inserted before it
    is driven; a board sawn before it is planed; the clamp first; the nut only with the bolt.
    Table 5.4's task is one of the routines, not the only one."""
    rng = np.random.default_rng(0)
    target = [(s.action, s.target) for s in sc.pad_task()]
    routines = [[(s.action, s.target) for s in sc.assembly_routine(rng)] for _ in range(1000)]
    before = [(("inserting", "bolt"), ("hammering", "bolt")),
              (("hammering", "bolt"), ("wrenching", "bolt")),
              (("inserting", "bolt"), ("aligning", "nut")),
              (("inserting", "screw"), ("screwing", "screw")),
              (("sawing", "long board"), ("rasping", "long board"))]
    for r in routines:
        assert len(r) == len(set(r)) and (("inserting", "bolt") in r or ("inserting", "screw") in r)
        for a, b in before:
            assert b not in r or (a in r and r.index(a) < r.index(b)), (a, b, r)
        if ("fixing", "red board") in r:
            on_board = [r.index(x) for x in r if x[1] in ("bolt", "nut", "screw")]
            assert r.index(("fixing", "red board")) < min(on_board), r
    assert 0 < sum(r == target for r in routines) < 50
    assert len({tuple(r) for r in routines}) > 100
    steps, side = sc.steps_for("assembly", np.random.default_rng(4))
    assert side == -1 and {s.part2 for s in steps if s.target in ("bolt", "nut", "screw")} == {
        "red board"}
    with pytest.raises(ValueError, match="one routine"):
        sc.steps_for("assembly", rng, repeats=2)


def test_the_work_lies_in_the_front_row():
    """A long board used to land behind the tools, beyond the subjects' reach: the arm's IK then
    missed the saw strokes on it by 13-19 cm (three of the four test subjects of ch. 4)."""
    subj = AN.subject_set("fine:5")[0]
    steps, side = sc.steps_for("pad-actions", np.random.default_rng(1), 1)
    lay = sc.layout_for(steps, side, subj.style.stand_off, np.random.default_rng(1),
                        reach=subj.height_m / 1.75)
    near = {o: p[0] - catalog.get(o).size[0] / 2 for o, (p, _) in lay.items()}
    assert near["long board"] <= min(near.values()) + 0.031    # in the front row (± jitter)
    tl = sc.render(steps, subj, 1, side=side)                   # (was 0.19 m on the saw)
    for s in tl.segments:
        i0, i1 = int(np.ceil(s.t0 * tl.rate)), int(s.t1 * tl.rate)
        assert tl.ik_residual[i0:i1].max() < 0.04, s.action


def test_polygon_gap_on_known_shapes():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert sc.polygon_gap(sq, sq + [3, 0]) == pytest.approx(2.0)
    assert sc.polygon_gap(sq, sq + [2, 2]) == pytest.approx(np.sqrt(2))     # corner to corner
    assert sc.polygon_gap(sq, sq + [0.5, 0.5]) == 0.0                       # overlapping
    assert sc.polygon_gap(sq, sq * 0.2 + 0.4) == 0.0                        # one inside
    diamond = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float) + [2.5, 0.5]
    assert sc.polygon_gap(sq, diamond) == pytest.approx(0.5)                # vertex to edge
    assert sc.polygon_gap(sq + [2, 0], np.zeros((1, 2))) == pytest.approx(2.0)   # a point
    assert sc.polygon_gap(np.zeros((1, 2)), sq + [2, 0]) == pytest.approx(2.0)
    hammer = sc.footprint_polygon("hammer", [0.4, 0.2, 0.9], np.pi / 2)
    assert np.ptp(hammer[:, 1]) == pytest.approx(0.30) and np.ptp(hammer[:, 0]) == pytest.approx(
        0.03)


@pytest.mark.parametrize("scenario", sc.SCENARIOS)
def test_no_two_objects_on_the_table_overlap(scenario):
    """Turned to face the subject, a long tool spans more of its row than its width: a wrench
    went through the screwdriver beside it in 28 of 40 six-step layouts, and the scene camera
    saw one blob (the object recognizer found neither, or only the screwdriver). Every layout
    keeps its objects' footprints LAYOUT_CLEARANCE apart, the elongated ones along the table's
    depth, every centre on the table (a tall subject's rows ran past its side, a short one's
    PAD actions' rows past its far edge), no part behind another object, on the acting side
    except where it is full (the nine PAD actions' objects, a few assembly routines', a short
    subject's fine actions'; never the six-step, four-step or breakfast tables), and the same
    seed gives the same layout — for the tables' subjects and the generator's shortest and
    the model's tallest (150 and 220 cm)."""
    sessions = [(seed, 1) for seed in range(12)]
    if scenario != "assembly":     # the evaluations' sessions: each action twice, shuffled
        sessions += [(seed, 2) for seed in range(6)]
    import dataclasses

    short = AN.subject_set("fine:2")[0]
    subjects = [AN.subject_set(who)[0] for who in ("fine:1", "fine:2", "breakfast:3")]
    subjects += [dataclasses.replace(short, id=f"{h:.0f}cm", height_cm=h) for h in (150.0, 220.0)]
    for subj in subjects:
        who = subj.id
        for seed, repeats in sessions:
            steps, side = sc.steps_for(scenario, np.random.default_rng(seed), repeats)
            lay = sc.layout_for(steps, side, subj.style.stand_off, np.random.default_rng(seed),
                                reach=subj.height_m / 1.75)
            again = sc.layout_for(steps, side, subj.style.stand_off,
                                  np.random.default_rng(seed), reach=subj.height_m / 1.75)
            assert all(np.array_equal(lay[n][0], again[n][0]) for n in lay)
            names = [n for n in lay if n in catalog.CATALOG]
            feet = {n: sc.footprint_polygon(n, *lay[n]) for n in names}
            pr = layout_problems(lay)
            assert not pr.overlaps and not pr.parts_behind, (who, seed, pr)
            assert not any(pr.past[(e, "centre")] for e in EDGES), (who, seed, pr.past)
            across = [a for a in names if (feet[a][:, 1] * side > 0.01).any()]
            assert not across or scenario in ("fine", "pad-actions", "assembly"), (who, seed,
                                                                                across)
            for a in names:
                sx, sy, _ = catalog.get(a).size
                if sx >= sc.ELONGATED * sy:      # along the table's depth, ±0.1 rad
                    assert abs(lay[a][1]) <= 0.1 + 1e-9, (who, seed, a, lay[a][1])


def test_layout_problems_finds_each_problem():
    """The checks of `pad sim layout` on hand-made layouts: each problem found, named, and a
    clear layout clean."""
    z = sc.TABLE_HEIGHT
    clear = {"red board": (np.array([0.30, 0.20, z]), 0.0), "bolt": (np.array([0.30, 0.40, z]), 0.0),
             "hammer": (np.array([0.60, 0.20, z]), 0.0)}
    pr = layout_problems(clear)
    assert not pr.overlaps and not pr.parts_behind and not any(pr.past.values())
    bad = dict(clear, bolt=(np.array([0.30, 0.21, z]), 0.0),        # on the board
               wrench=(np.array([0.50, 0.61, z]), 0.0),   # y 0.59-0.63: its centre past the side
               nut=(np.array([0.80, 0.20, z]), 0.0),      # behind the board (and the hammer)
               saw=(np.array([0.95, -0.30, z]), 0.0))     # x 0.725-1.175: its tip over the edge
    pr = layout_problems(bad)
    assert [(a, b) for a, b, _ in pr.overlaps] == [("red board", "bolt")]
    assert pr.past[("side", "partly")] == pr.past[("side", "centre")] == ["wrench"]
    assert pr.past[("side", "wholly")] == []
    assert pr.past[("far", "partly")] == ["saw"] and pr.past[("far", "centre")] == []
    assert pr.parts_behind == [("nut", "red board")]
    assert pr.overhang["side"] == pytest.approx(0.63 - 0.6) and pr.overhang["far"] == pytest.approx(
        0.95 + 0.225 - 1.0)
    assert layout_problems(clear).overhang == {"side": 0.0, "far": 0.0}
    gone = dict(clear, wrench=(np.array([0.50, -0.63, z]), 0.0))   # y from -0.61 to -0.65
    assert layout_problems(gone).past[("side", "wholly")] == ["wrench"]


def test_a_tool_in_the_hand_goes_where_the_hand_goes(monkeypatch):
    """Where the arm cannot follow the asked path, the tool stays in the hand: its offset from
    the palm the arm reached is that of the grasp (before: the saw went on along the path,
    up to 0.2 m from the hand)."""
    steps = [sc.Step("sawing", "long board", "saw"),
             sc.Step("rasping", "long board", "wood planer")]
    subj = AN.subject_set("fine:5")[0]
    # beyond the arm even with the torso bent over the table as far as it goes
    far = {"saw": (np.array([0.70, 0.30, sc.TABLE_HEIGHT]), 0.3),
           "wood planer": (np.array([0.70, 0.42, sc.TABLE_HEIGHT]), 0.3),
           "long board": (np.array([1.10, 0.20, sc.TABLE_HEIGHT]), 0.2)}
    monkeypatch.setattr(sc, "layout_for", lambda *a, **k: {k_: (p.copy(), y)
                                                          for k_, (p, y) in far.items()})
    tl = sc.render(steps, subj, 13)
    assert tl.ik_residual.max() > 0.05        # the path is out of reach: the arm misses it
    palm = HumanModel(subj).arm_fk(tl.q_acting(), tl.side, tl.lean).palm
    for s in tl.segments:
        i0, i1 = int(np.ceil(s.t0 * tl.rate)), int(s.t1 * tl.rate)
        d = np.linalg.norm(palm[i0:i1] - tl.obj_pos[i0:i1, tl.objects.index(s.tool)], axis=1)
        assert d.max() - d.min() < 0.02, (s.action, d.min(), d.max())


def test_clutter_copies_never_swallow_a_part():
    """Look-alike red boards are placed only where their footprint overlaps nothing (a nut
    inside a board is never seen)."""
    from pad.sims import rgbd

    board = np.array([0.32, 0.094, 0.9])
    others = [("red board", board), ("bolt", [0.251, 0.205, 0.9]), ("nut", [0.277, 0.252, 0.9]),
              ("screw", [0.252, 0.347, 0.9]), ("wrench", [0.359, 0.49, 0.9])]
    places = rgbd.clear_places("red board", board, others, 2)
    assert len(places) == 2
    half = np.array([0.06, 0.04])
    for p in places:
        for name, q in others:
            gap = np.abs(np.asarray(q)[:2] - p[:2]) - half - rgbd.footprint_radius(name)
            assert gap.max() > 0, (name, p)
    assert np.abs(places[0][:2] - places[1][:2]).max() >= 0.12


def test_breakfasts_hard_actions_happen_at_their_receptacle_without_jumps():
    """pour, fill and stir share the arm motion (3.4.2): the hand at the cup or the bowl the
    container is emptied into; and a lifted object does not move the frame its action is
    performed in (that made the palm jump 6 cm in one frame at every pour)."""
    steps = sc.breakfast_session(np.random.default_rng(2), 1)   # each of the three at least once
    tl = sc.render(steps, AN.BREAKFAST_SUBJECTS[2], 2, side=1)
    hand = sc.kinect_joints(tl)[:, 11]
    per_frame = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    assert per_frame.max() < 3.0 / tl.rate      # [m]: under 3 m/s, faster than a reach
    seen = set()
    for s in tl.segments:
        if s.action not in ("pour", "fill", "stir"):
            continue
        into = sc.receptacle(s) or s.target        # stir works in its own container
        k0, k1 = int(s.t0 * tl.rate), int(s.t1 * tl.rate)
        at = tl.obj_pos[k0, tl.objects.index(into), :2]
        assert np.linalg.norm(hand[k0:k1, :2].mean(0) - at) < 0.15, (s.action, s.target)
        seen.add(s.action)
    assert seen == {"pour", "fill", "stir"}


def test_joint_angles_stay_inside_human_limits(pad_timeline):
    tl = pad_timeline
    assert within_limits(tl.q_left) and within_limits(tl.q_right)
    assert within_limits(tl.fingers, FINGER_LIMITS)
    bf = sc.render(sc.breakfast_routine(np.random.default_rng(1)), AN.BREAKFAST_SUBJECTS[1], 1, side=1)
    assert within_limits(bf.q_right) and within_limits(bf.fingers, FINGER_LIMITS)


def test_same_seed_same_streams_and_another_seed_differs(pad_timeline):
    again = sc.render(sc.pad_task(), AN.FINE_SUBJECTS[0], seed=3)
    assert np.array_equal(again.q_left, pad_timeline.q_left)
    assert np.array_equal(again.force, pad_timeline.force)
    other = sc.render(sc.pad_task(), AN.FINE_SUBJECTS[0], seed=4)
    assert other.n != again.n or not np.array_equal(other.q_left, again.q_left)
    j = sc.kinect_joints(again)[::5]
    a = M.KinectModel().observe(j, M.camera_pose(), np.random.default_rng(9))
    b = M.KinectModel().observe(j, M.camera_pose(), np.random.default_rng(9))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_sensor_noise_matches_the_stated_figures(pad_timeline):
    rng = np.random.default_rng(0)
    tl = pad_timeline
    kin = M.KinectModel(lost_frame_p=0.0)
    joints_w = sc.kinect_joints(tl)[::5]
    cam_true = M.world_to_camera(joints_w, M.camera_pose())
    noisy, _, _ = kin.observe(joints_w, M.camera_pose(), rng)
    assert np.std(noisy - cam_true) == pytest.approx(kin.jitter_m, rel=0.1)

    glove = M.GloveModel()
    g = glove.observe(tl.fingers, tl.q_left, rng)
    g_true = glove.observe(tl.fingers, tl.q_left, _ZeroNoise())
    assert np.std(g - g_true) == pytest.approx(0.7 / 20, rel=0.1)

    force = M.ForceModel()
    f = np.full((20000, 4), 0.5)
    got, valid = force.observe(f, rng)
    assert np.std(got[valid] - 0.5) == pytest.approx(force.noise_lbf, rel=0.1)
    assert (~valid[:, 0]).mean() == pytest.approx(force.drop_p, rel=0.15)
    assert np.all(got[~valid] == 0)
    sat, _ = force.observe(np.full((100, 4), 3.0), rng)
    assert sat.max() == pytest.approx(1.0)

    lossy = M.KinectModel()
    _, tracked, _ = lossy.observe(np.repeat(joints_w[:1], 20000, 0), M.camera_pose(), rng)
    assert (~tracked[:, 0]).mean() == pytest.approx(lossy.lost_frame_p, rel=0.2)


class _ZeroNoise:
    def normal(self, loc, scale, size):
        return np.zeros(size)


def test_kinect_angles_from_positions_on_known_poses():
    model = HumanModel(AN.FINE_SUBJECTS[0])
    hang = np.zeros(8)
    forward = np.array([np.pi / 2, 0, 0, 0, 0, 0, 0, 0])
    bent = np.array([0, 0, 0, np.pi / 2, 0, 0, 0, 0])
    side = np.array([0, np.pi / 2, 0, 0, 0, 0, 0, 0])
    ang = np.rad2deg(arm_angles(model.kinect_joints(np.stack([hang, forward, bent, side]),
                                                    np.stack([hang] * 4))))
    right = ang[:, 4:]     # right shoulder roll, pitch, elbow roll, yaw
    assert right[0, :3] == pytest.approx([0, 0, 0], abs=6)      # the torso leans slightly
    assert right[1, 1] == pytest.approx(90, abs=6)
    assert right[2, 2] == pytest.approx(90, abs=1)
    assert right[3, 0] == pytest.approx(90, abs=6)
    with pytest.raises(ValueError, match="shape"):
        arm_angles(np.zeros((19, 3)))
    with pytest.raises(ValueError, match="NaN"):
        arm_angles(np.full((20, 3), np.nan))


def test_confusions_hold_by_construction():
    """The hard pairs share their motion primitive exactly, before any noise."""
    style = AN.FINE_SUBJECTS[0].style
    m = {a: A.execute(a, style, np.random.default_rng(5), 100.0) for a in
         ("pour", "stir", "fill", "sawing", "rasping", "screwing", "fixing", "drilling")}
    assert np.array_equal(m["pour"].palm, m["stir"].palm) and np.array_equal(m["pour"].palm, m["fill"].palm)
    assert np.array_equal(m["sawing"].palm, m["rasping"].palm)
    assert np.array_equal(m["screwing"].fingers, m["fixing"].fingers)
    assert m["screwing"].force.mean() > 2.5 * m["fixing"].force.mean()
    assert np.ptp(m["drilling"].palm, axis=0).max() < 0.02          # the arm stays still
    drill = m["drilling"].force
    assert drill[:, 1].max() > 0.5 and np.delete(drill, 1, axis=1).max() < 0.05


def test_hard_groups_are_hard_and_distinct_actions_easy():
    from pad.sims.separability import HARD, separability

    distinct = "distinct: hammering/wrenching/drilling/inserting (arm)"
    res = separability((AN.FINE_SUBJECTS[0], AN.FINE_SUBJECTS[2]), n_train=5, n_test=5, seed=0,
                       groups=HARD + (distinct,))
    assert set(res) == set(HARD) | {distinct}
    for name in HARD:
        assert res[name]["hard"] and res[name]["accuracy"] <= 0.75, (name, res[name])
    assert res[distinct]["accuracy"] >= 0.85
    with pytest.raises(ValueError, match="unknown group"):
        separability((AN.FINE_SUBJECTS[0], AN.FINE_SUBJECTS[2]), 1, 1, 0, groups=("walking",))


def test_catalog_has_the_parts_and_tools():
    for name in ("bolt", "nut", "screw", "red board", "hammer", "wrench", "screwdriver", "saw",
                 "drill", "wood planer", "G clamp", "cup", "bowl", "milk box", "coffee can",
                 "cereal box"):
        assert catalog.get(name).size[2] > 0
    with pytest.raises(ValueError, match="not in the catalog"):
        catalog.get("anvil")


def test_marker_tracker_error_and_dropouts_match_the_stated_figures():
    from scipy.spatial.transform import Rotation
    from pad.sims import markers as MK

    model, rng, T_wc = MK.MarkerModel(), np.random.default_rng(2), MK.xtion_pose()
    names = ["red board", "bolt"]
    pos = np.array([[0.45, 0.1, 0.9], [0.49, 0.1, 0.92]])
    quat = np.tile([0, 0, 0, 1.0], (2, 1))
    layout = MK.marker_layout(tuple(names))
    assert [m.id for m in layout] == [0, 10, 11]          # two markers on the bolt, which turns
    truth_ids, truth_p, truth_q = MK.MarkerModel(mean_pos_error_m=1e-12, mean_rot_error_deg=1e-9,
                                                 dropout_p=0.0).observe(
        layout, names, pos, quat, np.zeros((0, 3)), T_wc, rng)
    assert 0 in truth_ids and len(truth_ids) == 2          # the bolt's far-side marker faces away
    p_err, r_err, seen = [], [], 0
    for _ in range(4000):
        ids, p, q = model.observe(layout, names, pos, quat, np.zeros((0, 3)), T_wc, rng)
        seen += len(ids)
        for k, i in enumerate(ids):
            j = list(truth_ids).index(i)
            p_err.append(np.linalg.norm(p[k] - truth_p[j]))
            r_err.append((Rotation.from_quat(q[k]) * Rotation.from_quat(truth_q[j]).inv()).magnitude())
    assert np.mean(p_err) == pytest.approx(model.mean_pos_error_m, rel=0.1)
    assert np.rad2deg(np.mean(r_err)) == pytest.approx(model.mean_rot_error_deg, rel=0.1)
    assert 1 - seen / (4000 * 2) == pytest.approx(model.dropout_p, rel=0.25)
    hand_on_board = pos[:1] + [0, 0, 0.03]
    ids, _, _ = model.observe(layout, names, pos, quat, hand_on_board, T_wc, rng)
    assert 0 not in ids                                    # the hand covers the board's marker


def test_rgbd_geometry_noise_views_and_occlusion():
    from pad.sims import rgbd

    cam = rgbd.RGBDCamera()
    try:
        rng = np.random.default_rng(0)
        # a flat table seen straight down from 1.0 m: the depth spread is the stated noise
        T_down = rgbd.look_at([0.55, 0.0, 1.9], [0.55, 0.0, 0.9], up=(1.0, 0.0, 0.0))
        xyz, _ = cam.capture(T_down, rng)
        centre = np.abs(xyz[:, 0]) < 0.1
        assert np.std(xyz[centre, 2]) == pytest.approx(cam.noise.sigma(1.0), rel=0.1)
        # a red board on the table: its top where it should be, in the world frame
        cam.add_object("red board")
        cam.place("red board", [0.45, 0.0, sc.TABLE_HEIGHT])
        T = rgbd.scene_camera()
        xyz, rgb = cam.capture(T, rng)
        world = xyz @ T[:3, :3].T + T[:3, 3]
        red = (rgb[:, 0] > 150) & (rgb[:, 1] < 80)
        assert np.median(world[red, 2]) == pytest.approx(sc.TABLE_HEIGHT + 0.02, abs=0.003)
        assert world[red, :2].mean(0) == pytest.approx([0.45, 0.0], abs=0.01)
        # the hand above the board hides part of it
        cam.place_hand([0.45, 0.0, sc.TABLE_HEIGHT + 0.08])
        _, rgb2 = cam.capture(T, rng)
        assert ((rgb2[:, 0] > 150) & (rgb2[:, 1] < 80)).sum() < 0.8 * red.sum()
    finally:
        cam.close()
    assert rgbd.template_views("bolt") == 2 and rgbd.template_views("hammer") == 4


def test_every_objects_primitives_fit_its_stated_size():
    for name, o in catalog.CATALOG.items():
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for p in catalog.shapes(name):
            if p.kind == "box":
                half = np.array(p.dims) / 2
            else:
                r, length, axis = p.dims
                half = np.array([length / 2, r, r]) if axis == "x" else np.array([r, r, length / 2])
            lo, hi = np.minimum(lo, np.array(p.at) - half), np.maximum(hi, np.array(p.at) + half)
        assert lo[2] == pytest.approx(0.0, abs=1e-3), name           # it stands on its base
        extent = hi - lo
        assert np.all(extent <= np.array(o.size) + 0.011), (name, extent, o.size)
        assert extent.max() >= 0.8 * max(o.size), name


def test_mocap_noise_matches_the_vicon_tolerance():
    model, rng = M.MocapModel(), np.random.default_rng(3)
    points = np.tile(sc.TABLE_CORNERS, (2000, 1))
    pos, visible = model.observe(points, rng)
    assert np.std(pos[visible] - points[visible]) == pytest.approx(0.0007, rel=0.1)
    assert (~visible).mean() == pytest.approx(model.occlusion_p, rel=0.3)
    last = np.zeros_like(points, dtype=np.float32)
    pos2, vis2 = model.observe(points, rng, last)
    assert np.all(pos2[~vis2] == 0)            # an occluded marker keeps its last position


def test_confusion_matrices_come_as_a_picture(tmp_path):
    from pad.plots import confusion_grid

    png = confusion_grid(tmp_path / "c.png", [("a/b", ["a", "b"], np.array([[3, 1], [0, 4]]))])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 2000


def test_reach_report_sees_the_six_step_task_within_reach_and_a_far_layout_out_of_it(
        monkeypatch):
    """``pad sim reach``: the six-step task's hand path is reached to a few mm; hammering on a
    board moved beyond the arm, even bent over the table, shows a miss of decimetres during the
    action."""
    from pad.sims.reach import reach_report, session_misses

    subj = AN.subject_set("fine:1")
    res = reach_report("pad", subj, 1, 0)["1"]
    assert set(res["actions"]) == {"inserting", "hammering", "wrenching", "aligning", "screwing"}
    assert res["worst_mm"] < 5
    steps = [sc.Step("hammering", "long board", "hammer")]
    real = sc.layout_for
    monkeypatch.setattr(sc, "layout_for", lambda *a, **k: {
        n: ((np.array([1.25, 0.3, sc.TABLE_HEIGHT]), y) if n == "long board" else (p, y))
        for n, (p, y) in real(*a, **k).items()})
    far = session_misses(sc.render(steps, subj[0], 3))["hammering"]
    assert min(far["action"]) > 0.1
    assert [sc.session_seed(2, r) for r in ("train", "held")] == [2001, 2002]
    assert sc.session_seed(2, "test", 3) == 2013
    with pytest.raises(ValueError, match="role must be one of"):
        sc.session_seed(0, "calibration")


def test_pad_sim_reach_takes_each_scenarios_own_repeats():
    """An assembly routine is performed once: ``pad sim reach --scenario assembly`` without
    ``--repeats`` renders it (the default of 2 was an error), and asking for 2 says why not."""
    import json

    p = run_pad("sim", "reach", "--scenario", "assembly", "--subjects", "random:1:0", "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["repeats"] == 1 and res["subjects"]["r0-0"]["actions"]
    assert {"lean_max_deg", "lean_share"} <= set(res["subjects"]["r0-0"])   # the torso's bend
    p = run_pad("sim", "reach", "--scenario", "assembly", "--subjects", "random:1:0",
                "--repeats", "2")
    assert p.returncode != 0 and "one routine (repeats 1), got 2" in p.stderr
    assert "Traceback" not in p.stderr


def test_pad_sim_layout_reports_the_evaluations_layouts_clean(tmp_path):
    """``pad sim layout --json``: the PAD actions' layouts as the evaluation lays them (subject
    1's training and held-out sessions, each test subject's), counted per problem, none of the
    ones the layout rules out, the picture written; breakfast's by default with its own subjects
    and repeats; a bad scenario is a one-line error."""
    import json

    png = tmp_path / "lay.png"
    p = run_pad("sim", "layout", "--scenario", "pad-actions", "--seeds", "2", "--png", str(png),
                "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["layouts"] == 2 * 6 and res["subjects"]["1"]["layouts"] == 4
    for k in ("overlap", "past side, centre", "past far, centre", "part behind another object"):
        assert res["counts"][k] == 0, (k, res["examples"][k])
    assert png.stat().st_size > 10_000 and res["png"] == str(png)
    # breakfast's default is what `pad eval breakfast` lays: its four subjects, 6 / 3 repeats
    p = run_pad("sim", "layout", "--scenario", "breakfast", "--seeds", "1", "--png", str(png),
                "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert sorted(res["subjects"]) == ["1", "2", "3", "4"], res["subjects"]
    assert (res["train_repeats"], res["test_repeats"]) == (6, 3)
    for bad, said in ((("--scenario", "kitchen"), "unknown scenario 'kitchen'"),
                      (("--png", str(tmp_path / "lay.xyz")), "give a .png file name"),
                      (("--png", str(tmp_path)), "a folder")):
        p = run_pad("sim", "layout", "--seeds", "1", *(("--png", str(png)) if "--png" not in bad
                                                       else ()), *bad)
        assert p.returncode != 0 and said in p.stderr, p.stderr
        assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_arm_fk_builds_its_rotations_in_one_pass_with_the_same_numbers():
    """arm_fk's one-pass rotations (core.human._arm_rotations) are the chain of elementary
    rotations it replaced, bit for bit, for both arms and a batch (the renders must not move)."""
    from pad.core.human import _arm_rotations, _rx, _ry, _rz

    q = np.random.default_rng(3).uniform(-2, 2, (4, 5, 8))
    q[0, 0] = [0.0, -0.0, 1e-300, -1e-300, np.pi, -np.pi, 0.0, 2.0]   # signed zeros, tiny, π
    for side in (1, -1):
        r = _arm_rotations(q, side)
        a = q.transpose(2, 0, 1)   # joint first
        want = [_ry(-a[0]), _rx(-side * a[1]), _rz(side * a[2]), _ry(-a[3]), _rz(side * a[4]),
                _ry(-a[5]), _rx(side * a[6]), _rz(side * a[7])]
        for j, w in enumerate(want):
            assert r[..., j, :, :].tobytes() == w.tobytes(), (side, j)
        assert _arm_rotations(q[1, 2], side).tobytes() == r[1, 2].tobytes()


def test_the_torso_bends_over_the_table_only_for_what_lies_beyond_the_arm():
    """``HumanModel.lean_to_reach``: no bend for a target within reach; for a far one the bent
    shoulder is ``REACH_FRACTION`` of the straight arm from it, and the IK then reaches what it
    missed by centimetres; the cap where not even that is enough. ``anticipated_lean``: the bend
    starts before it is needed, meets the need, has no jump, and no need gives no bend."""
    from pad.core.human import MAX_EXTRA_LEAN, REACH_FRACTION, anticipated_lean

    m = HumanModel(AN.FINE_SUBJECTS[0])
    sh = m.shoulders[1]
    near, far, beyond = (sh + np.array(v) for v in ([0.3, 0, -0.3], [0.75, 0, -0.35],
                                                    [2.0, 0, -0.4]))
    lean = m.lean_to_reach(np.stack([near, far, beyond]), 1)
    assert lean[0] == 0.0 and 0 < lean[1] < MAX_EXTRA_LEAN and lean[2] == MAX_EXTRA_LEAN
    bent = m.arm_fk(m.rest, 1, lean[1]).shoulder
    assert abs(np.linalg.norm(far - bent) - REACH_FRACTION * m.arm_reach) < 1e-6
    assert m.arm_ik(far, None, m.rest, 1)[1] > 0.05
    assert m.arm_ik(far, None, m.rest, 1, lean=float(lean[1]))[1] < 0.002
    rate, need = 30.0, np.zeros(300)
    need[150:180] = 0.3
    done = anticipated_lean(need, rate)
    assert np.all(done[150:180] >= 0.997 * 0.3)
    assert done[150 - int(0.4 * rate)] > 0.05 and done[:100].max() < 1e-6
    assert np.abs(np.diff(done)).max() < 0.3 / 8
    assert not anticipated_lean(np.zeros(10), rate).any()
    q = np.tile(m.rest, (3, 1))      # no bend is the fixed lean, whichever way it is asked for
    np.testing.assert_allclose(m.kinect_joints(q, q, np.zeros(3)), m.kinect_joints(q, q),
                               atol=1e-12)


def test_the_far_tools_are_reached_bent_over_the_table_and_the_skeleton_shows_the_bend():
    """The PAD actions' long tools lie in the back row, beyond the standing arm (the way to them
    missed by up to 0.27 m for subject 1 with a fixed lean): the torso bends and the hand gets
    there; the Kinect skeleton's spine tilts by the bend."""
    from pad.sims.reach import session_misses

    subj = AN.subject_set("fine:1")[0]
    tl = sc.session("pad-actions", subj, 1, sc.session_seed(0, "train"))
    assert tl.lean is not None and np.rad2deg(tl.lean.max()) > 5
    worst_way = max(max(r["approach"]) for r in session_misses(tl).values())
    assert worst_way < 0.03, worst_way
    j = sc.kinect_joints(tl)
    spine = j[:, 2] - j[:, 0]                        # hip centre → shoulder centre
    tilt = np.arctan2(spine[:, 0], spine[:, 2])
    own = HumanModel(subj).lean
    np.testing.assert_allclose(tilt, own + tl.lean, atol=1e-9)
    neck = j[:, 3] - j[:, 2]                         # shoulder centre → head: bends with it
    np.testing.assert_allclose(np.arctan2(neck[:, 0], neck[:, 2]), own + tl.lean, atol=1e-9)
    upright = HumanModel(subj).kinect_joints(tl.q_right, tl.q_left)
    t = int(np.argmax(tl.lean))
    assert j[t, 2, 0] - upright[t, 2, 0] > 0.04     # the shoulders came forward over the table
    # the other hand stays where it hung (a little sway), above the table, not carried into it
    idle = j[:, 7] if tl.side == 1 else j[:, 11]
    assert np.abs(idle - idle[0]).max() < 0.03 and idle[:, 2].min() > sc.TABLE_HEIGHT


def test_a_session_within_reach_does_not_bend(pad_timeline):
    """The six-step task for subject 1 (the demo's) lies within the arm: no bend, the session
    is what it was before the bend existed."""
    assert pad_timeline.lean is None
