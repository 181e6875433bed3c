"""Chapter 2, table lifting: frames and transforms (Eq. 2.2, 2.10–2.12), the reach's
correspondence and reproduction, Q-learning (Eq. 2.13, 2.14, Algorithm 1) on arrays; then the
simulated scene (calibration by Eq. 2.1, the reach on table poses never seen, a learning run)
and the controller actor on bad Vicon frames."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pad import schemas as S
from pad.core import table_lift as TL
from pad.testing import run_actor


def _frame(R=None, origin=(0.3, -0.2, 1.0)):
    R = Rotation.from_euler("xyz", [10, -20, 35], degrees=True).as_matrix() if R is None else R
    return TL.Frame(np.array(origin, float), R)


# --- frames --------------------------------------------------------------------------------------
def test_frame_equations_invert_each_other_and_match_the_pose_matrix():
    F = _frame()
    p = np.random.default_rng(0).normal(size=(7, 3))
    local = F.to_local(p)                                  # Eq. 2.2 / 2.10 / 2.12
    assert np.allclose(F.to_world(local), p)               # Eq. 2.11
    G = F.matrix()
    assert np.allclose(np.hstack([local, np.ones((7, 1))]) @ G.T, np.hstack([p, np.ones((7, 1))]))
    # ^{X}R_W of the dissertation is Rᵀ: a world vector along the frame's x axis is local x
    assert np.allclose(F.to_local(F.origin + F.R[:, 0]), [1, 0, 0])


def test_rigid_body_and_table_frames_from_markers():
    F = _frame()
    corners_T = np.array([[-0.5, -0.3, 0], [-0.5, 0.3, 0], [0.5, 0.3, 0], [0.5, -0.3, 0]])
    corners = F.to_world(corners_T)
    T = TL.table_frame(corners)
    assert np.allclose(T.R, F.R) and np.allclose(T.origin, F.origin)
    z1, z2 = TL.table_ends(corners)
    assert np.allclose(z1, F.to_world([-0.5, 0, 0])) and np.allclose(z2, F.to_world([0.5, 0, 0]))
    assert TL.table_inclination(corners) == pytest.approx(z2[2] - z1[2])
    body = TL.rigid_body_frame(F.to_world([[0, 0, 0], [0.2, 0, 0], [0, 0.1, 0]]))
    assert np.allclose(body.R, F.R)
    with pytest.raises(ValueError, match="collinear"):
        TL.rigid_body_frame(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]))
    with pytest.raises(ValueError, match=r"marker\(s\) \[1\] are not finite"):
        TL.table_frame(np.array([[0, 0, 0], [np.nan, 0, 0], [1, 1, 0], [1, 0, 0.0]]))


def test_named_markers_says_which_marker_is_bad_and_mean_frame_averages():
    names = ["a", "b", "c"]
    pos = np.array([[0, 0, 0], [1, 1, 1], [np.nan, 0, 0]], float)
    vis = np.array([True, False, True])
    assert np.allclose(TL.named_markers(names, pos, vis, ("a",)), [[0, 0, 0]])
    for wanted, msg in ((("b",), "'b' is occluded"), (("c",), "'c' is not finite"),
                        (("d",), "'d' is not in the frame")):
        with pytest.raises(TL.BadMocapFrame, match=msg):
            TL.named_markers(names, pos, vis, wanted)
    with pytest.raises(TL.BadMocapFrame, match="3 names, 2 positions"):
        TL.named_markers(names, pos[:2], vis[:2], ("a",))      # decodes, but does not add up
    f2 = (names, pos + 0.2, np.array([True, True, False]))
    n, mean, seen = TL.mean_frame([(names, pos, vis), f2])
    assert np.allclose(mean[0], 0.1) and np.allclose(mean[1], 1.2)   # b: only where seen
    assert seen.tolist() == [True, True, False] and np.isnan(mean[2]).all()


# --- the correspondence and the reproduction -----------------------------------------------------
def test_size_bias_mirroring_and_reproduction():
    human = np.array([[0.09, 0.0, 0.03], [0.091, 0.001, 0.029]])
    assert np.allclose(TL.size_bias(human, np.zeros((3, 3))), -human.mean(0))   # all touches
    traj = np.random.default_rng(1).normal(size=(50, 3))
    m = TL.mirror_left_to_right(traj)
    assert np.allclose(m[:, [0, 2]], traj[:, [0, 2]]) and np.allclose(m[:, 1], -traj[:, 1])
    C = np.cov(traj.T)
    assert np.allclose(TL.mirror_covariance(C), np.cov(m.T))
    # loose at the start, tight at the end: the reach leaves from the hand and ends on the mean
    T = 100
    mean = np.linspace([0.4, 0.1, -0.3], [0.0, 0.0, 0.0], T)
    sd = np.linspace(0.1, 0.002, T)
    cov = sd[:, None, None] ** 2 * np.eye(3)[None]
    start = mean[0] + [0.05, -0.08, 0.02]
    path = TL.reproduce(mean, cov, start)
    assert np.allclose(path[0], start) and np.allclose(path[-1], mean[-1])
    assert (np.linalg.norm(np.diff(path, axis=0), axis=1) < 0.02).all()   # smooth


# --- reinforcement -------------------------------------------------------------------------------
def test_bins_are_where_the_best_move_changes_and_the_reward_is_eq_2_13():
    assert TL.TILT_EDGES_M == (-0.035, -0.01, 0.01, 0.035)
    assert [TL.inclination_state(x) for x in (-0.08, -0.02, 0.0, 0.02, 0.08)] == [0, 1, 2, 3, 4]
    moves = np.array(TL.HAND_MOVES_M)
    for d in np.linspace(-0.1, 0.1, 81):      # the bin's move is the best one for every d in it
        best = np.argmin(np.abs(d + moves))
        assert abs(d + moves[best]) == pytest.approx(abs(d + moves[4 - TL.inclination_state(d)]))
    assert TL.lift_reward(0.03, 0.01) == pytest.approx(0.02)
    assert TL.lift_reward(-0.01, 0.03) == pytest.approx(-0.02)
    with pytest.raises(ValueError, match="finite"):
        TL.inclination_state(float("nan"))


def test_q_learning_update_and_guided_exploration_follow_algorithm_1():
    q = TL.QLearner(alpha=0.5, gamma=0.5)
    assert [q.select(2) for _ in range(1)] == [0]          # argmin of equal visits: the first
    q.update(2, 0, 1.0, 3)
    assert q.Q[2, 0] == pytest.approx(0.5)                 # α[r + γ max Q(s') − Q]
    q.Q[3] = [0, 2.0, 0, 0, 0]
    q.update(2, 0, 1.0, 3)
    assert q.Q[2, 0] == pytest.approx(0.5 + 0.5 * (1 + 0.5 * 2 - 0.5))
    assert q.select(2) == 1                                # the least-visited action next
    for a in range(1, 5):
        q.update(2, a, -1.0, 2)
    assert q.visits[2].tolist() == [2, 1, 1, 1, 1]
    avg = TL.QLearner(alpha=0.0, gamma=0.0)                # α = 1/Visit: the sample mean
    for r in (1.0, 2.0, 6.0):
        avg.update(0, 0, r, 1)
    assert avg.Q[0, 0] == pytest.approx(3.0)
    assert TL.greedy_policy(np.array([[1, 1, 0], [0, 2, 1]])).tolist() == [-1, 1]
    a = [TL.QLearner(exploration="random", seed=4).select(0) for _ in range(3)]
    assert a == [TL.QLearner(exploration="random", seed=4).select(0) for _ in range(3)]
    with pytest.raises(ValueError, match="exploration"):
        TL.QLearner(exploration="greedy")


def test_value_iteration_model_and_trials_to_optimal():
    # two states, two actions: action 1 always moves to the rewarding state 1
    s = [0, 0, 1, 1] * 5
    a = [0, 1, 0, 1] * 5
    s1 = [0, 1, 0, 1] * 5
    r = [0.0, 1.0, 0.0, 1.0] * 5
    P, R, n = TL.transition_model(s, a, r, s1, 2, 2)
    assert n.tolist() == [[5, 5], [5, 5]] and P[0, 1, 1] == 1.0 and R[1, 1] == 1.0
    policy, Q = TL.optimal_policy(P, R, 0.5)
    assert policy.tolist() == [1, 1] and Q[0, 1] == pytest.approx(2.0)
    # a pair never tried is never the optimum, however bad the tried ones are
    P2, R2, n2 = TL.transition_model([0, 1], [0, 0], [-1.0, -1.0], [0, 1], 2, 2)
    assert TL.optimal_policy(P2, R2, 0.5, counts=n2)[0].tolist() == [0, 0]
    opt = np.array([1, 1])
    hist = np.array([[0, 1], [1, 1], [1, 0], [1, 1], [1, 1]])
    assert TL.trials_to_optimal(hist, opt) == 4
    assert TL.trials_to_optimal(hist[:3], opt) is None
    assert TL.trials_to_optimal(hist[3:], opt) == 1


def test_linear_q_and_the_controllers():
    rng = np.random.default_rng(0)
    lq = TL.LinearQLearner(moves=(-0.02, 0.0, 0.02), alpha=0.5, gamma=0.0, epsilon=1.0,
                           epsilon_decay=0.999, seed=0)
    for _ in range(3000):                      # a bandit: the move that levels the table best
        x = rng.uniform(-0.05, 0.05)
        a = lq.select(x)
        lq.update(x, a, abs(x) - abs(x + lq.moves[a]), x)
    assert [lq.moves[lq.greedy(x)] for x in (-0.04, 0.0, 0.04)] == [0.02, 0.0, -0.02]
    assert lq.features(0.0).shape == (len(lq.c) + 1,)
    F = _frame(np.eye(3), (0, 0, 0))
    tilted = F.to_world([[-0.5, -0.3, 0], [-0.5, 0.3, 0], [0.5, 0.3, 0], [0.5, -0.3, 0]])
    tilted[2:, 2] -= 0.06                      # the robot's end 6 cm low
    five = TL.TabularLiftPolicy([4, 3, 2, 1, 0])
    assert five.state(tilted) == 0 and five.move(tilted) == 0.05
    assert TL.TabularLiftPolicy([-1, 3, 2, 1, 0]).move(tilted) == 0.0   # undecided: hold
    cont = TL.ContinuousLiftPolicy(lq)
    assert cont.state(tilted)[1] == 0.0        # no rise known yet
    up = tilted.copy()
    up[:, 2] += 0.01
    assert cont.state(up)[1] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="inclination bins"):
        TL.TabularLiftPolicy([0, 1, 2])


# --- the simulated scene -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def imitation():
    from pad import table_lift as P

    im = P.imitation_phase(0)
    yield im
    im.scene.close()


def test_calibration_recovers_the_torso_to_base_map(imitation):
    from pad.core.calibration import apply_affine
    from pad.core.table_lift import rigid_body_frame
    from pad.sims import table_lift as SM

    assert imitation.calibration_rms_m < 0.002          # the Vicon's 0.7 mm, through two frames
    torso = rigid_body_frame(SM.LiftScene.to_W(SM.TORSO_MARKERS_RI))
    p_RI = np.array([[0.6, 0.2, 0.0], [0.7, -0.3, 0.2], [0.4, 0.5, -0.1]])   # not used to fit
    seen = apply_affine(imitation.H, torso.to_local(SM.LiftScene.to_W(p_RI)))
    assert np.abs(seen - p_RI).max() < 0.003
    assert np.linalg.norm(imitation.bias + SM.HUMAN_WRIST_OFFSET) < 0.004


def test_reach_ends_within_a_centimetre_on_table_poses_never_seen(imitation):
    from pad import table_lift as P
    from pad.sims import table_lift as SM

    var = np.trace(imitation.skill.cov_T, axis1=1, axis2=2)
    assert var[0] > 100 * var[-1]                          # loose start, tight end (Fig. 2.5)
    rng = np.random.default_rng(99)
    for _ in range(2):
        err = P.reach_from_rest(imitation, SM.table_pose(rng))
        assert max(err.values()) < 0.01, err


def test_a_guided_learning_run_finds_the_reference_policy(imitation):
    from pad import table_lift as P
    from pad.sims import table_lift as SM

    P.reach_from_rest(imitation, SM.table_pose())
    lifter = P.Lifter(imitation.scene, imitation.vicon)
    learner, policies = P.learning_run(lifter, "guided", 0, 0, 100)
    assert policies.shape == (100, 5)
    assert learner.visits.sum() <= 100 and (learner.visits > 0).sum() >= 20
    assert learner.policy().tolist() == [4, 3, 2, 1, 0]    # up big … down big
    log = P.lift_run(lifter, SM.lift_trajectory(np.random.default_rng(3), 6.0),
                     TL.TabularLiftPolicy(learner.policy()))
    still = P.lift_run(lifter, SM.lift_trajectory(np.random.default_rng(3), 6.0),
                       TL.TabularLiftPolicy([2] * 5))
    assert TL.tilt_rms(log.tilt_true) < 0.3 * TL.tilt_rms(still.tilt_true)


# --- the controller actor on bad frames ----------------------------------------------------------
def test_the_controller_holds_still_on_bad_vicon_frames_and_says_why():
    from pad.actors.table_lift import ControllerConfig, run_controller
    from pad.sims import table_lift as SM

    names = list(SM.MARKERS)
    F = TL.Frame(np.array([0.0, 0, 1.0]), np.eye(3))
    pos = np.vstack([np.zeros((6, 3)), F.to_world(SM.CORNERS_T)]).astype(np.float32)
    pos[8:, 2] -= 0.05                                    # the robot's end 5 cm low
    good = S.MocapFrame(names=names, pos=pos, visible=np.ones(len(names), bool))
    nan = pos.copy()
    nan[7] = np.nan
    occluded = np.ones(len(names), bool)
    occluded[9] = False
    frames = [good, S.MocapFrame(names=names, pos=nan, visible=np.ones(len(names), bool)),
              S.MocapFrame(names=names, pos=pos, visible=occluded),
              S.MocapFrame(names=names[:-1], pos=pos[:-1], visible=np.ones(9, bool)), good]
    policy = S.LiftPolicy(Q=np.zeros((5, 5)), visits=np.ones((5, 5), np.int64),
                          policy=np.array([4, 3, 2, 1, 0], np.int64),
                          moves_m=np.array(TL.HAND_MOVES_M), edges_m=np.array(TL.TILT_EDGES_M),
                          exploration="guided", trials=100)
    inputs = [("pad/sim/lift/phase", S.LiftPhase(phase="lifting", index=0, count=5, detail="",
                                                 awaits_command=True), 0),
              ("pad/sensor/mocap", frames[0], 0)]          # no policy yet: answered when it comes
    inputs.append(("pad/skill/lift/policy", policy, 1))
    for i, f in enumerate(frames, start=1):
        t = i * 100_000_000
        inputs += [("pad/sim/lift/phase", S.LiftPhase(phase="lifting", index=i, count=5,
                                                      detail="", awaits_command=True), t),
                   ("pad/sensor/mocap", f, t)]
    node = run_actor(run_controller, ControllerConfig(), inputs)
    cmds = [m for _, m in node.outputs["pad/robot/lift/command"]]
    status = [m for _, m in node.outputs["pad/robot/lift/status"]]
    assert [c.mode for c in cmds] == ["move", "move", "hold", "hold", "hold", "move"]
    assert cmds[1].move_m == 0.05 and cmds[-1].move_m == 0.05
    reasons = [s.reason for s in status]
    assert "table_corner_2" in reasons[2] and "not finite" in reasons[2]
    assert "table_corner_4" in reasons[3] and "occluded" in reasons[3]
    assert "table_corner_4" in reasons[4] and "not in the frame" in reasons[4]
    assert all(s.held for s in status[2:5]) and not node.rejections
    # a policy that never comes: the frame is answered at the end, hold, and why
    # a policy that decodes but does not add up is rejected, and the controller carries on
    bad = S.LiftPolicy(Q=np.zeros((5, 5)), visits=np.ones((5, 5), np.int64),
                       policy=np.array([9, 3, 2, 1, 0], np.int64),
                       moves_m=np.array(TL.HAND_MOVES_M), edges_m=np.array(TL.TILT_EDGES_M),
                       exploration="guided", trials=1)
    odd = run_actor(run_controller, ControllerConfig(),
                    [("pad/skill/lift/policy", bad, 0)] + inputs[3:5])
    assert odd.rejections and "policy entries" in str(odd.rejections[0])
    assert odd.outputs["pad/robot/lift/status"][0][1].reason == "no lift policy from the learner"
    alone = run_actor(run_controller, ControllerConfig(), inputs[:2])
    (_, last), = alone.outputs["pad/robot/lift/status"]
    assert last.held and last.reason == "no lift policy from the learner"
