"""Ch. 2 on the simulated scene: calibration, the size bias, reach demonstrations, the learned
reach, and lifting runs — the steps `pad eval table-lift`, `pad demo table-lift` and the actors
share. Everything the robot learns or does goes through what the Vicon sees (a
:class:`Vicon` frame: 0.7 mm noise, occlusions), never through the scene's truth; the truth is
read only to score (reach error against the true handle, the true inclination).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from pad.core import table_lift as TL
from pad.core.calibration import homogeneous_calibration
from pad.core.gmr import TrajectoryGMR
from pad.sims import table_lift as scene_mod
from pad.sims.sensors import MocapModel
from pad.sims.table_lift import LiftScene

REACH_STEPS = 100          # 2.3.3: each demonstration normalised to 100 time steps
REACH_COMPONENTS = 6       # GMM components of the reach (3–5 leave the end 3–5 mm short of the
                           # demonstrations' mean end, 6–10 within 2–3 mm: measured)


@dataclass
class Vicon:
    """The Vicon on the scene: each ``frame()`` is one 10 fps sample of every marker."""

    rng: np.random.Generator
    model: MocapModel = field(default_factory=MocapModel)
    last: np.ndarray | None = None

    def frame(self, scene: LiftScene) -> tuple[list[str], np.ndarray, np.ndarray]:
        names, pos = scene.markers()
        if self.last is not None and len(self.last) != len(pos):
            self.last = None
        obs, visible = self.model.observe(pos, self.rng, self.last)
        self.last = obs
        return names, obs.astype(float), visible


# --- 2.3.2 calibration ---------------------------------------------------------------------------
def calibration_pairs(scene: LiftScene, vicon: Vicon, rng: np.random.Generator, n: int = 40
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The robot waves its left arm through ``n`` random configurations; for each, the wrist as
    the Vicon sees it in the torso's frame RE (A, Eq. 2.12) and as forward kinematics of the joint
    encoders gives it in RI (B). Frames with an occluded marker are left out."""
    frames, fk = [], []
    for _q in scene.wave_arm(rng, n):
        frames.append(vicon.frame(scene))
        fk.append(scene.gripper_RI("left"))
    return calibration_points(frames, fk)


def calibration_points(frames, fk) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of Eq. 2.1 from the waving's Vicon frames and forward-kinematics positions: the
    torso does not move, so its frame is taken from all the frames' mean markers."""
    torso = TL.rigid_body_frame(TL.named_markers(*TL.mean_frame(frames), TL.TORSO_MARKERS))
    A, B = [], []
    for (names, pos, vis), b in zip(frames, fk):
        try:
            A.append(torso.to_local(TL.named_markers(names, pos, vis, ("robot_wrist_left",))[0]))
        except TL.BadMocapFrame:
            continue
        B.append(b)
    return np.array(A), np.array(B)


def calibrate(scene: LiftScene, vicon: Vicon, rng: np.random.Generator, n: int = 40
              ) -> tuple[np.ndarray, float]:
    """Eq. 2.1's H (RE → RI) and its RMS residual [m]."""
    return homogeneous_calibration(*calibration_pairs(scene, vicon, rng, n))


# --- 2.3.3 the size bias -------------------------------------------------------------------------
def touch_frames(rng: np.random.Generator, vicon: Vicon, n: int = 5
                 ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The touch experiment as the Vicon sees it: (who, box markers (3, 3), wrist (3,)) per
    touch with every marker seen."""
    out = []
    for who, box, wrist in scene_mod.touch_points(rng, n):
        obs, vis = vicon.model.observe(np.vstack([box, wrist]), vicon.rng)
        if vis.all():
            out.append((who, obs[:3].astype(float), obs[3].astype(float)))
    return out


def size_bias_from(frames) -> np.ndarray:
    """2.3.3: robot − human wrist, both in the box's rigid-body frame."""
    local = {"human": [], "robot": []}
    for who, box, wrist in frames:
        if who not in local:
            raise ValueError(f"a touch by {who!r}: only 'human' and 'robot' touch")
        local[who].append(TL.rigid_body_frame(box, "box").to_local(wrist))
    if not local["human"] or not local["robot"]:
        raise ValueError("no complete touch of both the human and the robot")
    return TL.size_bias(np.array(local["human"]), np.array(local["robot"]))


# --- 2.3.3 demonstrations and the learned reach --------------------------------------------------
def wrist_in_table(names, pos, vis) -> np.ndarray:
    """Eq. 2.2: the human's left wrist in the table frame of the same Vicon frame."""
    corners = TL.named_markers(names, pos, vis, TL.TABLE_CORNER_MARKERS)
    wrist = TL.named_markers(names, pos, vis, ("human_wrist_left",))[0]
    return TL.table_frame(corners).to_local(wrist)


def demonstrate(scene: LiftScene, vicon: Vicon, rng: np.random.Generator, n: int = 10
                ) -> list[np.ndarray]:
    """``n`` demonstrations, each (T_i, 3) in the table frame (frames with an occluded marker
    dropped)."""
    demos = []
    for _ in range(n):
        rows = []
        for _ in scene.demonstrate_reach(rng):
            try:
                rows.append(wrist_in_table(*vicon.frame(scene)))
            except TL.BadMocapFrame:
                continue
        demos.append(np.array(rows))
    scene.human_away()
    return demos


@dataclass(frozen=True)
class ReachSkill:
    """The learned reach: the GMR mean and covariance of the human's left wrist in T (100 steps,
    Eq. 2.9), the size bias, and the calibration H (RE → RI)."""

    mean_T: np.ndarray
    cov_T: np.ndarray
    bias: np.ndarray
    H: np.ndarray

    def hand(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, cov) of the robot's ``arm`` in T: the human's + bias, mirrored for the right."""
        mean = self.mean_T + self.bias
        if arm == "left":
            return mean, self.cov_T
        return TL.mirror_left_to_right(mean), TL.mirror_covariance(self.cov_T)


def learn_reach(demos, bias: np.ndarray, H: np.ndarray, seed: int = 0) -> ReachSkill:
    gm = TrajectoryGMR(REACH_COMPONENTS, steps=REACH_STEPS, seed=seed).fit(demos)
    mean, cov = gm.predict()
    return ReachSkill(mean, cov, np.asarray(bias, float), np.asarray(H, float))


REACH_LOOK_FRAMES = 10    # 1 s of the resting table and the still robot before a reach


def reach_plan(skill: ReachSkill, frames) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """From Vicon frames of the resting table and the still robot (averaged,
    :func:`~pad.core.table_lift.mean_frame`): each arm's path in RI (100, 3) from where its wrist
    is now, and the table's x axis in RI. :class:`BadMocapFrame` if a marker was never seen."""
    names, pos, vis = TL.mean_frame(frames)
    table = TL.table_frame(TL.named_markers(names, pos, vis, TL.TABLE_CORNER_MARKERS))
    torso = TL.rigid_body_frame(TL.named_markers(names, pos, vis, TL.TORSO_MARKERS))
    x_RI = TL.direction_in_internal(table.R[:, 0], torso, skill.H)
    plan = {}
    for arm in ("left", "right"):
        wrist = TL.named_markers(names, pos, vis, (f"robot_wrist_{arm}",))[0]
        mean, cov = skill.hand(arm)
        plan[arm] = (TL.reach_targets(mean, cov, table.to_local(wrist), table, torso, skill.H),
                     x_RI)
    return plan


def grip_rotation(x_table_RI: np.ndarray):
    R = np.eye(3)
    R[:, 0] = x_table_RI
    return scene_mod.grip_orientation(R)


def execute_reach(scene: LiftScene, plan) -> dict[str, float]:
    """Follow both arms' paths point by point (IK); → each hand's final distance [m] from the true
    handle."""
    for k in range(REACH_STEPS):
        for arm, (path, x_RI) in plan.items():
            scene.move_hand(arm, path[k], grip_rotation(x_RI))
    return {arm: float(np.linalg.norm(scene.gripper_RI(arm) - scene.handle_RI(arm)))
            for arm in plan}


# --- 2.3.4 lifting -------------------------------------------------------------------------------
@dataclass
class LiftLog:
    tilt_true: list = field(default_factory=list)    # [m] Z2_z − Z1_z of the true table
    hand_z: list = field(default_factory=list)       # [m] the left gripper's true height, RI
    human_z: list = field(default_factory=list)      # [m] the human's end above rest


HOLD_TOLERANCE_M = 5e-4   # the holding hands' IK goal: 0.5 mm (the Vicon's own noise is 0.7 mm)


class Lifter:
    """The robot holding the table in ``scene``: each ``step(move)`` moves both hands by ``move``
    in height (clamped to the arms' comfortable range), the human's end to its next height, and
    returns the next Vicon frame."""

    def __init__(self, scene: LiftScene, vicon: Vicon):
        self.scene, self.vicon = scene, vicon
        scene.grasp()
        self.q0 = {}
        for arm in ("left", "right"):
            scene.world.select_arm(arm)
            self.q0[arm] = scene.world.q()
        # the hands keep the orientation the reach left them in (the robot's own encoders)
        self.R = {}
        for arm in ("left", "right"):
            scene.world.select_arm(arm)
            self.R[arm] = Rotation.from_matrix(scene.world.gripper_pose()[:3, :3])

    def reset(self, human_height: float = 0.0):
        for arm, q in self.q0.items():
            self.scene.world.select_arm(arm)
            self.scene.world.set_q(q)
        self.targets = {arm: self.scene.gripper_RI(arm).copy() for arm in self.q0}
        self.scene.human_height = human_height
        self.scene.sync_table()
        return self.vicon.frame(self.scene)

    def step(self, move: float, human_height: float):
        lo, hi = scene_mod.HAND_RANGE_Z
        for arm, p in self.targets.items():
            p[2] = float(np.clip(p[2] + move, lo, hi))
            self.scene.move_hand(arm, p, self.R[arm], tol_m=HOLD_TOLERANCE_M)
        self.scene.human_height = human_height
        self.scene.sync_table()
        return self.vicon.frame(self.scene)

    def true_tilt(self) -> float:
        F = self.scene.table_frame_W()
        return TL.table_inclination(F.to_world(scene_mod.CORNERS_T))


def table_corners(frame) -> np.ndarray:
    """The four table corners of a Vicon frame (:class:`BadMocapFrame` if one is bad)."""
    return TL.named_markers(*frame, TL.TABLE_CORNER_MARKERS)


def observed_tilt(frame) -> float:
    """Z2_z − Z1_z as the Vicon sees it."""
    return TL.table_inclination(table_corners(frame))


def lift_run(lifter: Lifter, heights: np.ndarray, policy) -> LiftLog:
    """The human lifts and lowers through ``heights`` (one per Vicon frame) while ``policy``
    (:class:`~pad.core.table_lift.TabularLiftPolicy` or ``ContinuousLiftPolicy``) moves the
    robot's hands at every frame; a frame it cannot use: the hands hold still."""
    log = LiftLog()
    frame = lifter.reset(float(heights[0]))
    policy.reset()
    for h in heights[1:]:
        try:
            move = policy.move(table_corners(frame))
        except TL.BadMocapFrame:
            move = 0.0
            policy.reset()
        frame = lifter.step(move, float(h))
        log.tilt_true.append(lifter.true_tilt())
        log.hand_z.append(float(lifter.scene.gripper_RI("left")[2]))
        log.human_z.append(float(h))
    return log


def learning_trials(lifter: Lifter, learner, heights: np.ndarray, moves=TL.HAND_MOVES_M,
                    after: Callable[[], None] | None = None) -> list:
    """Learning by trials (our reading of 2.4.2's "trials"): in each, the robot's hands start at
    the holding height and the human holds their end where their lift-and-lower motion has taken
    it (``heights[t]``); the robot sees the inclination, takes one action (``learner.select``),
    and the next Vicon frame gives the reward of Eq. 2.13 and the next state for the update of
    Eq. 2.14. → transitions (s, a, r, s'); a trial with a bad Vicon frame teaches nothing."""
    transitions, edges = [], TL.tilt_edges(moves)
    for t in range(len(heights)):
        frame = lifter.reset(float(heights[t]))
        try:
            tilt = observed_tilt(frame)
            s = TL.inclination_state(tilt, edges)
            a = learner.select(s)
            tilt_next = observed_tilt(lifter.step(moves[a], float(heights[t])))
        except TL.BadMocapFrame:
            if after is not None:
                after()
            continue
        s1, r = TL.inclination_state(tilt_next, edges), TL.lift_reward(tilt, tilt_next)
        learner.update(s, a, r, s1)
        transitions.append((s, a, r, s1))
        if after is not None:
            after()
    return transitions


# --- the chapter's phases, for the evaluation and the demo ---------------------------------------
LEARN_TRIAL_S = 0.5     # [s] the human's motion between two learning trials
GAMMA = 0.2             # Eq. 2.14's discount (see QLearner / the README: Eq. 2.13 telescopes)


@dataclass
class Imitation:
    """What the imitation phase produced on a scene: calibration, size bias, demonstrations and
    the learned reach."""

    scene: LiftScene
    vicon: Vicon
    H: np.ndarray
    calibration_rms_m: float
    bias: np.ndarray
    demos: list
    skill: ReachSkill


def imitation_phase(seed: int, n_demos: int = 10, n_wave: int = 40) -> Imitation:
    rng = np.random.default_rng([seed, 21])
    scene, vicon = LiftScene(), Vicon(np.random.default_rng([seed, 22]))
    H, rms = calibrate(scene, vicon, rng, n_wave)
    bias = size_bias_from(touch_frames(rng, vicon))
    demos = demonstrate(scene, vicon, rng, n_demos)
    return Imitation(scene, vicon, H, rms, bias, demos, learn_reach(demos, bias, H, seed))


def reach_from_rest(im: Imitation, table_RI: np.ndarray, plans: list | None = None
                    ) -> dict[str, float]:
    """The table placed at ``table_RI``, the arms at rest: plan from 1 s of Vicon frames, reach;
    → each hand's final distance [m] from its true handle (``plans`` collects (plan, the true
    handles) for pictures)."""
    im.scene.place_table(table_RI)
    for arm in ("left", "right"):
        im.scene.world.select_arm(arm)
        im.scene.world.set_q(np.array(scene_mod.NEUTRAL))
    plan = reach_plan(im.skill, [im.vicon.frame(im.scene) for _ in range(REACH_LOOK_FRAMES)])
    if plans is not None:
        plans.append((plan, {arm: im.scene.handle_RI(arm) for arm in plan}))
    return execute_reach(im.scene, plan)


def learning_heights(rng: np.random.Generator, trials: int) -> np.ndarray:
    """The human's end at each learning trial [m] against the robot's holding height: their
    lift-and-lower motion (within 20 cm, centred on the robot's end) every
    :data:`LEARN_TRIAL_S`."""
    step = int(round(LEARN_TRIAL_S / scene_mod.DT))
    h = scene_mod.lift_trajectory(rng, trials * LEARN_TRIAL_S + 1.0)[::step][:trials]
    return h - scene_mod.LIFT_RANGE_M / 2


def _learner_seed(seed: int, run: int) -> int:
    """A learner's exploration seed: its run within the evaluation's ``seed`` (seed 0 keeps the
    learners' seeds, and so the figures, of before the evaluation's seed reached them)."""
    return run + 1_000_003 * seed


def estimate_optimal_policy(lifter: Lifter, seed: int, runs: int = 30, trials: int = 100,
                            gamma: float = GAMMA):
    """The reference policy: value iteration on the MDP estimated from ``runs`` × ``trials``
    uniformly random trials (their own seeds, never a learner's) → (policy, Q*, counts)."""
    rows = []
    for r in range(runs):
        learner = TL.QLearner(exploration="random", seed=_learner_seed(seed, 10_000 + r),
                              gamma=gamma)
        rows += learning_trials(lifter, learner, learning_heights(
            np.random.default_rng([seed, 23, r]), trials))
    s, a, rw, s1 = map(np.array, zip(*rows))
    P, R, counts = TL.transition_model(s, a, rw, s1)
    policy, Q = TL.optimal_policy(P, R, gamma, counts=counts)
    return policy, Q, counts


def learning_run(lifter: Lifter, exploration: str, seed: int, run: int, trials: int = 100,
                 gamma: float = GAMMA) -> tuple[TL.QLearner, np.ndarray]:
    """One learning experiment of ``trials`` trials: (the learner, its greedy policy after each
    trial (trials, S))."""
    learner = TL.QLearner(exploration=exploration, seed=_learner_seed(seed, run), gamma=gamma)
    policies = []
    learning_trials(lifter, learner, learning_heights(np.random.default_rng([seed, 24, run]),
                                                      trials),
                    after=lambda: policies.append(learner.policy()))
    return learner, np.array(policies)


CONTINUOUS_MOVES_M = tuple(float(m) for m in np.round(np.linspace(-0.05, 0.05, 11), 3))
#: the finer state space: 11 inclination bins (edges where the best of 11 moves changes)
FINE_MOVES_M = CONTINUOUS_MOVES_M


def train_fine(lifter: Lifter, seed: int, runs: int = 10, trials: int = 100,
               gamma: float = GAMMA) -> TL.QLearner:
    """The finer-state variant: Q-learning with guided exploration (Algorithm 1) on 11
    inclination bins and 11 hand moves of 1 cm, by the same trials as the 5-state learner."""
    moves = FINE_MOVES_M
    learner = TL.QLearner(n_states=len(moves), n_actions=len(moves), exploration="guided",
                          seed=seed, gamma=gamma)
    for r in range(runs):
        learning_trials(lifter, learner, learning_heights(np.random.default_rng([seed, 30, r]),
                                                          trials), moves=moves)
    return learner
CONTINUOUS_CENTRES = (tuple(np.linspace(-0.10, 0.10, 21)), tuple(np.linspace(-0.03, 0.03, 7)))
CONTINUOUS_WIDTHS = (0.01, 0.01)


def continuous_trials(lifter: Lifter, learner: TL.LinearQLearner, heights: np.ndarray) -> int:
    """Trials for the continuous variant, which must see the human move: the hands start at the
    holding height with the human's end at ``heights[t−1]``; one frame later (the human now at
    ``heights[t]``) the robot sees x = (inclination, rise), acts while the human moves on to
    ``heights[t+1]``, and that frame gives the reward (Eq. 2.13) and x'. → trials learned."""
    tracker, done = TL.ContinuousLiftPolicy(learner), 0
    for t in range(1, len(heights) - 1):
        tracker.reset()
        try:
            tracker.state(table_corners(lifter.reset(float(heights[t - 1]))))
            corners = table_corners(lifter.step(0.0, float(heights[t])))
            x = tracker.state(corners)
            a = learner.select(x)
            after = table_corners(lifter.step(learner.moves[a], float(heights[t + 1])))
        except TL.BadMocapFrame:
            continue
        x1 = tracker.state(after)
        learner.update(x, a, TL.lift_reward(x[0], x1[0]), x1)
        done += 1
    return done


def train_continuous(lifter: Lifter, seed: int, runs: int = 20, trials: int = 100,
                     gamma: float = GAMMA) -> TL.LinearQLearner:
    """The continuous-state variant, trained by ``runs`` × ``trials`` trials of the human's
    lift-and-lower motion at 10 fps (ε-greedy, decaying to 0.05)."""
    learner = TL.LinearQLearner(moves=CONTINUOUS_MOVES_M, centres=CONTINUOUS_CENTRES,
                                widths=CONTINUOUS_WIDTHS, gamma=gamma, seed=seed,
                                epsilon_decay=float(0.05 ** (1 / (runs * trials))))
    for r in range(runs):
        heights = scene_mod.lift_trajectory(np.random.default_rng([seed, 25, r]),
                                            (trials + 2) * scene_mod.DT)
        continuous_trials(lifter, learner, heights - scene_mod.LIFT_RANGE_M / 2)
    return learner
